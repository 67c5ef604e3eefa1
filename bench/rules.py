"""Cost of the FBFN controller against its number of rules (9, 25, 49, 81).

The C library is rendered for each rule count by the same backend as `make derive`
(``derive.codegen.c.backend.render_all``), then measured as ``bench.step_cost`` does (x86-64,
callgrind) and on the Cortex-M4F (``bench.embedded.instruction_counts``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from . import step_cost


def run(rules: tuple[int, ...] = (9, 25, 49, 81)) -> list[dict[str, Any]]:
    from sbtwr.derive.codegen.c import backend as c_backend
    from sbtwr.derive.codegen.c.config import CConfig, CUnit
    from sbtwr.derive.control.adaptive import fbfn_program
    from sbtwr.derive.control.kinematic import derive_kinematic
    from sbtwr.derive.control.sliding import derive_sliding
    from sbtwr.derive.functions import model_programs
    from sbtwr.derive.model.actuators import derive_motor_model, rotor_mechanics
    from sbtwr.derive.model.forms import build_model
    from sbtwr.derive.model.mechanics import derive_lagrange

    from . import embedded

    # the model the generated controllers are derived from (derive.pipeline.run): with rotors
    model = build_model(rotor_mechanics(derive_motor_model(derive_lagrange())), groupings=False)
    config = CConfig(units=(CUnit("sbtwr_controller", "controller", ("fbfn",), "controllers"),
                            *(u for u in CConfig().unit("functions") if u.key == "model")))
    kin, sl = derive_kinematic(), derive_sliding(model)
    rows = []
    for n in rules:
        ad = fbfn_program(model, kin, sl, n, "fbfn")
        files, manifest = c_backend.render_all([*model_programs(model), ad.program],
                                               config=config)
        with tempfile.TemporaryDirectory() as td:
            d = Path(td)
            for rel, text in files.items():
                (d / rel).parent.mkdir(parents=True, exist_ok=True)
                (d / rel).write_text(text)
            import json

            (d / "sbtwr_c.json").write_text(json.dumps({"data": manifest}))
            host = step_cost.ours_in(d, "fbfn", "float", ad.theta0)
        m4 = embedded.instruction_counts(files, manifest)
        spec = manifest["controllers"]["fbfn"]
        rows.append({"rules": n, "n_theta": int(ad.theta0.size), "ops_after_cse": spec["ops"],
                     "host_float_instructions": host,
                     "m4_float_instructions": m4["float"][spec["prefix"]],
                     "m4_double_instructions": m4["double"][spec["prefix"]]})
    return rows

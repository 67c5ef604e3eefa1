"""Cost of the FBFN controller against its number of rules (9, 25, 49, 81).

The C library is rendered for each rule count by the same backend as `make derive`
(``derive.codegen.c_backend.render_all``), then measured as ``bench.step_cost`` does (x86-64,
callgrind) and on the Cortex-M4F (``derive.codegen.c_report.instruction_counts``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from bench import step_cost


def run(rules: tuple[int, ...] = (9, 25, 49, 81)) -> list[dict[str, Any]]:
    from derive.codegen import c_backend, c_report
    from derive.control.adaptive import fbfn_program
    from derive.control.kinematic import derive_kinematic
    from derive.control.sliding import derive_sliding
    from derive.functions import model_programs
    from derive.mechanics import derive_lagrange
    from derive.model import build_model

    model = build_model(derive_lagrange())
    kin, sl = derive_kinematic(), derive_sliding(model)
    rows = []
    for n in rules:
        ad = fbfn_program(model, kin, sl, n, "fbfn_controller")
        files, manifest = c_backend.render_all(model_programs(model), [ad.program],
                                               theta0={"fbfn_controller": ad.theta0})
        with tempfile.TemporaryDirectory() as td:
            d = Path(td)
            for rel, text in files.items():
                (d / rel).parent.mkdir(parents=True, exist_ok=True)
                (d / rel).write_text(text)
            import json

            (d / "sbtwr_c.json").write_text(json.dumps({"data": manifest}))
            host = step_cost.ours_in(d, "fbfn_controller", "float", ad.theta0)
        m4 = c_report.instruction_counts(files, manifest)
        spec = manifest["controllers"]["fbfn_controller"]
        rows.append({"rules": n, "n_theta": int(ad.theta0.size), "ops_after_cse": spec["ops"],
                     "host_float_instructions": host,
                     "m4_float_instructions": m4["float"][spec["prefix"]],
                     "m4_double_instructions": m4["double"][spec["prefix"]]})
    return rows

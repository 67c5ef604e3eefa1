"""The stages of `make derive`, in order, writing into one output directory."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from derive import symbols as s
from derive.audit_model import audit_model, consistency
from derive.codegen import casadi_backend
from derive.functions import model_programs
from derive.mechanics import derive_lagrange
from derive.model import build_model
from derive.output import Writer, hash_inputs
from derive.report import equations_markdown, model_check_markdown

ROOT = Path(__file__).resolve().parent.parent

MODEL_INTRO = (
    "Section II, eq. (2), its groupings and the decoupled form (6). Terms of f2 are paired by "
    "their velocity monomial with the derived terms; a printed term whose monomial is wrong is "
    "paired with the derived term it stands for."
)


GENERATED_README = """\
# generated/

Everything here is written by `make derive` (`python -m derive`) and committed; never edit it by
hand. CI fails if `make derive` would change a byte. `MANIFEST.json` records the hash of every
input read and every file written; `make demo` regenerates only when they differ.

* `casadi/`: CasADi functions (`casadi.Function.load`), the contract between derivation and
  runtime.
* `model_check.md` / `.json`: the audit of the printed equations.
* `equations.md`: the derived equations in LaTeX.
* `parameters.json`: layouts of p, x, u (and of the controllers' arguments).
"""


def parameters_payload() -> dict[str, Any]:
    return {
        "parameters": [
            {"index": i, "name": p.name, "symbol": str(p.symbol), "unit": p.unit,
             "value": p.value, "description": p.description, "source": "Table I"
             if p.name != "g" else "standard gravity (not in Table I)"}
            for i, p in enumerate(s.PARAMS)
        ],
        "state": [{"index": i, "name": n, "unit": u}
                  for i, (n, u) in enumerate(zip(s.STATE_NAMES, s.STATE_UNITS, strict=True))],
        "input": [{"index": 0, "name": "tau_r", "unit": "N m"},
                  {"index": 1, "name": "tau_l", "unit": "N m"}],
    }


def run(out: Path, stage: Callable[[str, Callable[[], Any]], Any]) -> str:
    """Run every stage, write everything under ``out``; returns a printable summary."""
    mech = stage("mechanics", derive_lagrange)
    model = stage("model", lambda: build_model(mech))
    records = stage("audit", lambda: audit_model(model))
    checks = consistency(model)

    writer = Writer(out)

    def codegen() -> None:
        for prog in model_programs(model):
            writer.binary(casadi_backend.save(prog, out / "casadi"))

    stage("codegen", codegen)

    def reports() -> None:
        sections = [("Model (Section II)", MODEL_INTRO, records)]
        writer.markdown("model_check.md", model_check_markdown(sections, checks),
                        "derive/audit_model.py")
        writer.json("model_check.json", {
            "records": [r.as_json() for r in records],
            "consistency": checks,
        }, "derive/audit_model.py")
        writer.markdown("equations.md", equations_markdown(model), "derive/model.py")
        writer.json("parameters.json", parameters_payload(), "derive/symbols.py")
        writer.markdown("README.md", GENERATED_README, "derive/pipeline.py")
        writer.manifest(hash_inputs(ROOT))

    stage("reports", reports)
    counts = Counter(r.verdict for r in records)
    lines = ["audit of the printed model: " + ", ".join(f"{n} {v}" for v, n in counts.items())]
    for r in records:
        if r.verdict != "matches":
            lines.append(f"  {r.equation:>5} {r.quantity:<18} {r.verdict:<15} {r.repair}")
    return "\n".join(lines)

"""What the commands print: human output (stdout, or stderr when ``--json`` owns stdout), JSON,
the audit summary, and paths as the user sees them.
"""

from __future__ import annotations

import json
import os
import sys
from collections import Counter
from typing import Any

_out = sys.stdout  # human-readable output: stderr when --json owns stdout


def set_stream(stream: Any) -> None:
    """Where ``say`` prints (stderr when ``--json`` owns stdout)."""
    global _out
    _out = stream


def say(*parts: object) -> None:
    print(*parts, file=_out)


def audit_records() -> list[dict[str, Any]]:
    from ..core.artifacts import load_json

    return list(load_json("model_check.json")["records"])


def audit_summary() -> str:
    """One line per printed quantity that does not match the derivation."""
    recs = audit_records()
    counts = Counter(r["verdict"] for r in recs)
    lines = ["Audit of the printed equations (generated/model_check.md): "
             + ", ".join(f"{n} {v}" for v, n in counts.items())]
    for r in recs:
        if r["verdict"] != "matches":
            lines.append(f"  {r['equation']:>6} {r['quantity']:<22} {r['verdict']:<15} "
                         f"{r['repair'][:80]}")
    return "\n".join(lines)


def shown_paths(text: str) -> str:
    """``text`` with the paths of sbtwr's own files as a user sees them: a bundled scenario,
    robot or study by its name (``bundled scenario circle.toml``), never the path inside the
    installed package (a pip user has no ``runtime/...``)."""
    from ..core.artifacts import PACKAGE_DIR
    from ..robot.motors import ROBOT_DIR
    from ..scenario.scenarios import SCENARIO_DIR
    from ..studies.study import STUDY_DIR

    for folder, what in ((SCENARIO_DIR, "bundled scenario "), (ROBOT_DIR, "bundled robot "),
                         (STUDY_DIR, "bundled study "), (PACKAGE_DIR, "sbtwr's ")):
        text = text.replace(f"{folder}{os.sep}", what)
    return text


def print_json(payload: Any) -> None:
    json.dump(payload, sys.stdout, indent=2)
    sys.stdout.write("\n")


def run_row(res: Any) -> dict[str, Any]:
    return dict(res.summary())

"""Derivation time: `make derive` (python -m derive) wall time and its stages."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def run(repeats: int = 3) -> dict[str, Any]:
    """Median stage and total times of ``repeats`` full derivations into a scratch directory
    (the same work as `make derive`, without touching generated/)."""
    runs: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeats):
            timings = Path(tmp) / f"t{k}.json"
            subprocess.run([sys.executable, "-m", "derive", "--out", str(Path(tmp) / "gen"),
                            "--timings", str(timings)], cwd=ROOT, check=True,
                           capture_output=True)
            runs.append(json.loads(timings.read_text()))
    stages = list(runs[0])
    med = {st: sorted(r[st] for r in runs)[len(runs) // 2] for st in stages}
    return {"repeats": repeats, "median_s": med,
            "command": "python -m derive --out <tmp> --timings <file> (what `make derive` runs)"}

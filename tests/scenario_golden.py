"""The golden metrics of every bundled scenario (``tests/golden/scenario_metrics.json``).

Each bundled scenario with its own controller, with ``fbfn`` and with ``lqr``, through the
compiled closed loop: refactors of the loop must reproduce these metrics bit for bit (and
CasADi's virtual machine within 1e-12, ``tests/test_scenario_golden.py``). A change that alters
results on purpose regenerates the file and says why in its commit::

    .venv/bin/python tests/scenario_golden.py --write
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

GOLDEN = Path(__file__).parent / "golden" / "scenario_metrics.json"
VARIANTS = ("", "fbfn", "lqr")


def key(scenario: str, variant: str) -> str:
    """The file's key of a run: ``"circle"`` (its own controller) or ``"circle|fbfn"``."""
    return f"{scenario}|{variant}" if variant else scenario


def metrics(scenario: str, variant: str = "", *, compiled: bool = True) -> dict:
    """The metrics of one run, floats as Python floats (``json`` writes them exactly)."""
    from sbtwr import load_scenario, run_scenario

    sc = load_scenario(scenario)
    if not compiled:
        sc = replace(sc, sim=replace(sc.sim, compiled=False))
    res = run_scenario(sc, variant or None)
    return {k: (float(v) if isinstance(v, int | float) else v)
            for k, v in sorted(res.metrics.items())}


def compute() -> dict[str, dict]:
    """Every bundled scenario with every variant of ``VARIANTS``."""
    from sbtwr.scenario.scenarios import available

    return {key(s, v): metrics(s, v) for s in sorted(available()) for v in VARIANTS}


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit("usage: python tests/scenario_golden.py --write")
    GOLDEN.write_text(json.dumps(compute(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN}")

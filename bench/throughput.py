"""Monte Carlo throughput: closed-loop runs per second on both cores (issue #4's study)."""

from __future__ import annotations

import os
import time
from typing import Any

from sbtwr.studies import montecarlo


def run(n: int = 40, duration: float = 40.0) -> list[dict[str, Any]]:
    """Runs/s for the sliding-mode and the FBFN controller, 1 worker and all cores."""
    rows = []
    montecarlo.run(n=2, seed=99, duration=2.0, workers=1,
                   variants=("smc", "fbfn"))  # compile caches warm
    for ctl in ("smc", "fbfn"):
        for workers in (1, os.cpu_count() or 1):
            t0 = time.perf_counter()
            montecarlo.run(n=n, seed=1, duration=duration, workers=workers, variants=(ctl,))
            wall = time.perf_counter() - t0
            rows.append({"controller": ctl, "workers": workers, "runs": n,
                         "duration_s": duration, "wall_s": wall, "runs_per_s": n / wall,
                         "command": f"runtime.montecarlo.run(n={n}, duration={duration}, "
                                    f"workers={workers}, variants=('{ctl}',))"})
    return rows

"""Scaling: simulation cost against duration (linear, no per-step allocation) and the FBFN
controller's cost against its number of rules."""

from __future__ import annotations

import tracemalloc
from typing import Any

import numpy as np
from sbtwr.control import controllers
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop, SimConfig

from .timing import measure


def duration_scaling(durations: tuple[float, ...] = (5.0, 10.0, 20.0, 40.0, 80.0)
                     ) -> list[dict[str, Any]]:
    """Wall time and Python-side allocations of the compiled circle loop per simulated time.

    The C loop allocates its work arrays once per run; the Python side allocates the result
    arrays, whose size is linear in the number of steps: bytes per step stays constant.
    """
    ctl = controllers.load("smc")
    loop = ClosedLoop(ctl, SimConfig())
    rows = []
    for d in durations:
        sc = scenarios.load("circle").with_changes(duration=d)
        p, ref, g = sc.plant.vector(), sc.reference_samples(), ctl.gains()
        t = measure(lambda sc=sc, p=p, ref=ref, g=g: loop.run(sc.x0, ref, p, p, g), repeats=7)
        tracemalloc.start()
        loop.run(sc.x0, ref, p, p, g)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rows.append({"duration_s": d, "steps": sc.steps, "wall_s": t.median,
                     "us_per_step": t.median / sc.steps * 1e6,
                     "peak_alloc_bytes_per_step": peak / sc.steps})
    return rows


def rule_scaling(rules: tuple[int, ...] = (9, 25, 49, 81)) -> list[dict[str, Any]]:
    """Closed-loop wall time of a 20 s circle with the FBFN controller per rule count."""
    rows = []
    sc = scenarios.load("circle").with_changes(duration=20.0)
    p, ref = sc.plant.vector(), sc.reference_samples()
    for n in rules:
        name = "fbfn" if n == 25 else f"fbfn_r{n}"
        ctl = controllers.load(name)
        loop = ClosedLoop(ctl, SimConfig())
        th0, g = controllers.initial_theta(ctl), ctl.gains()
        t = measure(lambda loop=loop, g=g, th0=th0: loop.run(sc.x0, ref, p, p, g, th0),
                    repeats=5)
        rows.append({"rules": n, "n_theta": ctl.n_theta,
                     "casadi_instructions": int(ctl.function.n_instructions()),
                     "wall_s": t.median, "us_per_step": t.median / sc.steps * 1e6})
    return rows


def linear_fit(rows: list[dict[str, Any]], x: str, y: str) -> tuple[float, float]:
    """(slope, R^2) of y against x."""
    xs = np.array([r[x] for r in rows], dtype=float)
    ys = np.array([r[y] for r in rows], dtype=float)
    A = np.vstack([xs, np.ones_like(xs)]).T
    coef, *_ = np.linalg.lstsq(A, ys, rcond=None)
    pred = A @ coef
    r2 = 1 - np.sum((ys - pred) ** 2) / np.sum((ys - ys.mean()) ** 2)
    return float(coef[0]), float(r2)

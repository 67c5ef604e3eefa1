"""Closed-loop simulation speed: a 20 s circle run at 1 kHz with the sliding-mode controller."""

from __future__ import annotations

from typing import Any

from sbtwr.control import controllers
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop, SimConfig

from .timing import measure


def circle_20s() -> tuple[Any, ...]:
    sc = scenarios.load("circle").with_changes(duration=20.0)
    ctl = controllers.load("smc")
    p = sc.plant.vector()
    return sc, ctl, p, sc.reference_samples(), ctl.gains()


def run() -> list[dict[str, Any]]:
    sc, ctl, p, ref, g = circle_20s()
    loop = ClosedLoop(ctl, SimConfig())
    t = measure(lambda: loop.run(sc.x0, ref, p, p, g), repeats=9)
    rows = [{
        "name": "ours: compiled closed loop (CasADi C step + C driver)",
        "command": "sbtwr.sim.loop.ClosedLoop(controllers.load('smc')).run(...)",
        "wall_s": t.median, "spread": t.spread, "sim_s": 20.0,
    }]
    return rows

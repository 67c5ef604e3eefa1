"""Closed-loop simulation speed: a 20 s circle run at 1 kHz with the sliding-mode controller."""

from __future__ import annotations

from typing import Any

from bench.timing import measure
from runtime import controllers, scenarios
from runtime.simulate import ClosedLoop, SimConfig


def circle_20s() -> tuple[Any, ...]:
    sc = scenarios.load("circle").with_changes(duration=20.0)
    ctl = controllers.load("controller")
    p = sc.plant.vector()
    return sc, ctl, p, sc.reference_samples(), ctl.gains()


def run() -> list[dict[str, Any]]:
    sc, ctl, p, ref, g = circle_20s()
    loop = ClosedLoop(ctl, SimConfig())
    t = measure(lambda: loop.run(sc.x0, ref, p, p, g), repeats=9)
    rows = [{
        "name": "ours: compiled closed loop (CasADi C step + C driver)",
        "command": "runtime.simulate.ClosedLoop(controllers.load('controller')).run(...)",
        "wall_s": t.median, "spread": t.spread, "sim_s": 20.0,
    }]
    vm = ClosedLoop(ctl, SimConfig(compiled=False))
    short = ref[:2001]
    tv = measure(lambda: vm.run(sc.x0, short, p, p, g), repeats=5)
    rows.append({
        "name": "ours without a compiler: CasADi virtual machine, step by step (2 s, scaled x10)",
        "command": "ClosedLoop(..., SimConfig(compiled=False)).run(...)",
        "wall_s": tv.median * 10, "spread": tv.spread, "sim_s": 20.0,
    })
    return rows

"""The closed loop through the motors against a plain C loop of the same work.
``python -m bench.motor_loop_speed`` (about a minute).

The hobby robot on the figure-eight (40 s, 40 000 periods, L = 0, 4 RK4 substeps), the
sliding-mode controller, voltage output:

* ``compiled``: ``sbtwr.sim.loop.ClosedLoop`` (one CasADi-generated C period: controller,
  output stage, the plant with motors by RK4, the C driver ``sbtwr/sim/csrc/loop.c``);
* ``plain C``: ``sbtwr.host_c.sil_motors.SilMotorLoop`` in double (the generated C controller, the
  generated C output stage ``sbtwr_output_stage``, the generated C plant with motors, the loop
  ``csrc/sil_loop.c``, its motor stages): the same work written as a C program would;
* ``compiled, torque``: the torque-output loop (no motors) for scale;
* ``measured``: the compiled loop with the sensors, the EKF and the motors
  (hobby_figure8_sensors), and without the motors (torque output) for scale.

Medians of 5 runs after a warm-up, ratios within this run (the machine is shared).
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from sbtwr import run
from sbtwr.control import controllers
from sbtwr.host_c.sil_motors import SilMotorLoop
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop

REPEATS = 5


def _median(fn: Any) -> float:
    fn()
    times = []
    for _ in range(REPEATS):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def measure() -> dict[str, float]:
    sc = scenarios.load("hobby_figure8")
    ctl = controllers.load("smc")
    g = run.gains_for(sc, "smc")
    ref = sc.reference_samples()
    args = (sc.x0, ref, sc.plant.vector(), sc.controller_params.vector(), g)
    loop, sil = ClosedLoop(ctl, sc.sim), SilMotorLoop("smc", sc.sim)
    torque = scenarios.load("hobby_figure8", {"controller.output": "torque"})
    tl = ClosedLoop(ctl, torque.sim)
    out = {
        "compiled": _median(lambda: loop.run(*args, drive=sc.drive)),
        "plain C": _median(lambda: sil.run(*args, drive=sc.drive)),
        "compiled, torque": _median(lambda: tl.run(*args)),
        "measured, motors": _median(lambda: run.run_scenario("hobby_figure8_sensors", "smc")),
        "measured, torque": _median(lambda: run.run_scenario(
            scenarios.load("hobby_figure8_sensors", {"controller.output": "torque"}), "smc")),
    }
    return out


def section() -> list[str]:
    """BENCHMARKS.md's section on the loop through the motors (``make bench``)."""
    t = measure()
    n = 40_000
    ratio = t["compiled"] / t["plain C"]
    lines = ["## 1c. The closed loop through the motors", "",
             "The hobby robot on the figure-eight, 40 s at 1 kHz, voltage output through the "
             "generated output stage to the plant with motors (RK4); `plain C` is the same work "
             "as a C program (the generated C controller, output stage and plant with motors, "
             "`csrc/sil_loop.c`, its motor stages); medians of 5 runs after a warm-up.", "",
             "| loop | s per 40 s run | us per period | ratio to plain C |", "|---|---|---|---|"]
    lines += [f"| {k} | {v:.3f} | {v / n * 1e6:.2f} | {v / t['plain C']:.2f} |"
              for k, v in t.items()]
    lines += ["", f"* the closed loop with motors within 1.5x of a plain C loop of the same "
              f"work: **{'met' if ratio <= 1.5 else 'missed'}** ({ratio:.2f})",
              "* the `measured` rows (sensors, EKF, delay queue; `run_scenario`, results "
              "assembly included) are not the plain C row's work: no plain C program drives the "
              "motors on the estimate. Their ratio to each other says what the motors add to "
              "the measured loop; section 1b compares the measured loop with its plain C twin."]
    return lines


def main() -> int:
    print("\n".join(section()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Monte Carlo throughput against the loop's own cost: runs per CPU-second of a batch of runs
(``studies.batch``: one process, one compiled loop) and the rate one run's loop allows alone.

Measured in CPU time (this process's, and the workers' after their pool has closed), so that
a machine shared with other work gives the cost of the runs, not the time spent waiting for a
core; the loop alone and the batch are interleaved, so that the load hits both alike; the
wall time of the same studies is reported beside it.
"""

from __future__ import annotations

import os
import resource
import statistics
import time
from collections.abc import Callable
from typing import Any

from sbtwr.control import controllers
from sbtwr.estimation.sensors import draw_errors
from sbtwr.run import gains_for, resolve, sensing_for
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop
from sbtwr.studies import montecarlo
from sbtwr.studies import robot_montecarlo as robot_mc

from . import timing

DURATION = 40.0  # [s] of every run
ROBOT_STUDY = "robot"  # runtime/studies/designs/robot.toml


def _cpu(fn: Callable[[], object]) -> tuple[float, float]:
    """(CPU, wall) seconds of ``fn``, the CPU of this process and of its finished children."""
    def total() -> float:
        own = resource.getrusage(resource.RUSAGE_SELF)
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    c0, t0 = total(), time.perf_counter()
    fn()
    return total() - c0, time.perf_counter() - t0


def loop_alone(scenario: str, variant: str) -> Callable[[], tuple[float]]:
    """One run's closed loop alone (``ClosedLoop.run`` on the scenario's nominal plant, its
    reference sampled and its sensor errors drawn beforehand), as a callable returning its CPU
    seconds (for ``timing.interleave``)."""
    sc = scenarios.load(scenario, {"duration": DURATION})
    name, _ = resolve(sc, variant)
    ctl = controllers.load(name)
    g = gains_for(sc, variant)
    p = sc.plant_schedule()
    ref = sc.reference_samples()
    theta0 = controllers.initial_theta(ctl) if ctl.adaptive else None
    sensing = sensing_for(sc)
    loop = ClosedLoop(ctl, sc.sim, sensing)
    kw: dict[str, Any] = {"drive": sc.drive}
    if sensing is not None:
        kw["errors"] = draw_errors(sc.sensors, ref.shape[0] - 1, sc.sim.dt)
    pc = sc.controller_params.vector()

    def once() -> tuple[float]:
        return (_cpu(lambda: loop.run(sc.x0, ref, p, pc, g, theta0, **kw))[0],)

    return once


def _mc_tasks(variant: str, n: int) -> list[montecarlo.Task]:
    plants = montecarlo.draw(n, seed=1)
    return [montecarlo.Task(i, tuple(map(float, p)), variant, "circle",
                            (("duration", DURATION),), 0.05) for i, p in enumerate(plants)]


def _robot_tasks(n: int) -> list[robot_mc.Task]:
    study = robot_mc.load(ROBOT_STUDY, n=n, duration=DURATION)
    todo = robot_mc.tasks(study)
    return [t for t in todo if t.scenario == todo[0].scenario and t.variant == todo[0].variant]


def run(n: int = 20, n_robot: int = 8, alternations: int = 7) -> list[dict[str, Any]]:
    """Per study: the loop alone and one batch in this process, interleaved (``timing.
    interleave``: loop, batch, batch, loop, ...; the share of the loop's rate is the median of
    each pair's loop CPU over the batch's CPU per run, so a load that comes and goes hits both
    sides of a pair alike), then the study on every core."""
    rows = []
    montecarlo.run(n=2, seed=99, duration=2.0, workers=1, variants=("smc", "fbfn"))  # warm
    cases: list[tuple[str, str, str, Callable[[int], list[Any]], Callable[[list[Any]], Any]]] = [
        ("smc, ideal state", "circle", "smc", lambda k: _mc_tasks("smc", k),
         montecarlo.run_tasks),
        ("fbfn, ideal state", "circle", "fbfn", lambda k: _mc_tasks("fbfn", k),
         montecarlo.run_tasks),
    ]
    robot = _robot_tasks(n_robot)
    cases.append((f"whole robot ({robot[0].scenario}, {robot[0].variant}: sensors, EKF, "
                  "motors)", robot[0].scenario, robot[0].variant, lambda k: robot[:k],
                  robot_mc.run_tasks))
    workers = os.cpu_count() or 1
    for label, scenario, variant, make, batch in cases:
        k = n_robot if label.startswith("whole") else n
        tasks = make(k)
        load0 = os.getloadavg()[0]

        def per_run(tasks: list[Any] = tasks, batch: Callable[[list[Any]], Any] = batch
                    ) -> tuple[float, float]:
            cpu, wall = _cpu(lambda: batch(tasks))
            return cpu / len(tasks), wall

        # warm-up pair: this process's compiled loop and caches
        paired = timing.interleave(loop_alone(scenario, variant), per_run, alternations)[0]
        wall1 = per_run()[1]
        cpu2, wall2 = _cpu(lambda tasks=tasks, batch=batch: _study(batch, tasks, workers))
        loop_s, cpu1 = statistics.median(paired.a), statistics.median(paired.b)
        lo, hi = paired.ratio_range
        rows.append({"case": label, "runs": k, "loop_s": loop_s, "loop_rate": 1.0 / loop_s,
                     "cpu_per_run_s": cpu1, "rate_per_core": 1.0 / cpu1, "wall_1": wall1,
                     "workers": workers, "wall_all": wall2, "cpu_all_per_run_s": cpu2 / k,
                     "share": paired.ratio, "share_range": (lo, hi),
                     "alternations": alternations,
                     "load": (load0, os.getloadavg()[0])})
    return rows


def _study(batch: Callable[[list[Any]], Any], tasks: list[Any], workers: int) -> None:
    from sbtwr.studies.batch import map_batches

    map_batches(batch, tasks, "bench", workers=workers)


def section() -> list[str]:
    rows = run()
    lines = ["## 3. Monte Carlo throughput (40 s runs, +-30 % plants; the whole robot's draws)",
             "", (__doc__ or "").split("\n\n")[0].replace("\n", " "), "",
             "| study | runs | loop alone [ms CPU] | rate the loop allows [runs/s] | batch, 1 "
             "process [ms CPU/run] | runs per CPU-second | share of the loop's rate (10th-90th "
             "percentile of the pairs) | wall, 1 process [s] | wall, all cores [s] | CPU/run on "
             "all cores [ms] | load average |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["share_range"]
        lines.append(f"| {r['case']} | {r['runs']} | {r['loop_s'] * 1e3:.1f} | "
                     f"{r['loop_rate']:.1f} | {r['cpu_per_run_s'] * 1e3:.1f} | "
                     f"{r['rate_per_core']:.1f} | {r['share']:.0%} ({lo:.0%}-{hi:.0%}) | "
                     f"{r['wall_1']:.2f} | {r['wall_all']:.2f} ({r['workers']} workers) | "
                     f"{r['cpu_all_per_run_s'] * 1e3:.1f} | "
                     f"{r['load'][0]:.1f}-{r['load'][1]:.1f} |")
    smc, others = rows[0], rows[1:]
    lines += ["", f"* 40 s SMC runs at least 40 a CPU-second (ideal state): "
              f"{_met(smc['rate_per_core'] >= 40)} ({smc['rate_per_core']:.1f})"]
    lines += [f"* {r['case']}: at least 80 % of the rate its loop allows: "
              f"{_met(r['share'] >= 0.8)} ({r['share']:.0%})" for r in others]
    lines += ["", f"The loop alone and the batch alternate ({rows[0]['alternations']} pairs "
              "after a warm-up pair, `bench.timing.interleave`); the medians of each side and "
              "of the pairs' ratios are given. Per run beyond the loop: the draw's scenario "
              "(its document changed and checked again, the files read once a batch), the "
              "feasibility check of the drawn plant (the steady tilt and torques at every "
              "changed reference row, compiled C), the sensor errors' draw, the metrics and "
              "the result. Commands: `bench.throughput.run()` (`montecarlo.run_tasks`, "
              "`robot_montecarlo.run_tasks` in this process; `studies.batch.map_batches` on "
              "all cores)."]
    return lines


def _met(ok: bool) -> str:
    return "**met**" if ok else "**not met**"


if __name__ == "__main__":
    print("\n".join(section()))

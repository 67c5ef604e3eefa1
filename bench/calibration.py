"""Calibration accuracy (issue targets): UMBmark with 5 runs each way and 2 mm tape noise on
wheels 0.5 % unequal and b 1 % off, over 20 seeds, closed loop (the hobby robot, its motors,
sensors and EKF: runtime/calibration/simulated.py); the gyro's half-track over 60 s of the
hobby figure-eight; the whole-robot Monte Carlo with and without calibration
(runtime/studies/designs/robot_calibrated.toml, robot_wheels.toml).

    python -m bench.calibration [--seeds 20] [--mc 500] [--mc-uncalibrated 40]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from sbtwr import load_scenario, run_scenario
from sbtwr.calibration import simulated
from sbtwr.estimation import track
from sbtwr.studies import robot_montecarlo as rmc

R, B = 0.04, 0.1
TRUTH = {"right": R * 1.0025, "left": R * 0.9975}  # 0.5 % unequal
B_TRUE = B * 1.01


def one_seed(seed: int, tape: float = simulated.TAPE, side: float = 4.0, rounds: int = 2
             ) -> dict[str, float]:
    """One builder's calibration (straight run, UMBmark ``rounds`` times): each estimate's
    relative errors ("umbmark1": the first round's least-squares fit), the first round's
    residual scatter [m] and standard errors."""
    info: dict[str, Any] = {}
    found = simulated.calibrated("hobby", {"plant.wheels": TRUTH, "plant.half_track": B_TRUE},
                                 seed, side=side, length=5.0, tape=tape, rounds=rounds,
                                 details=info)
    first = info["rounds"][0]["fit"]
    found["umbmark1"] = first["odometry"]
    ratio = TRUTH["right"] / TRUTH["left"]
    out = {"sigma": first["sigma"], "sigma_e": first["sigma_e"],
           "sigma_b": first["sigma_b"] / B_TRUE}
    for k, odo in found.items():
        out[f"{k}_ratio"] = odo.radius_right / odo.radius_left / ratio - 1
        out[f"{k}_b"] = odo.half_track / B_TRUE - 1
        out[f"{k}_mean"] = (odo.radius_right + odo.radius_left) / (2 * R) - 1
    return out


def umbmark_accuracy(seeds: int, workers: int = 2) -> list[dict[str, float]]:
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(one_seed, range(seeds)))


def gyro_convergence(duration: float = 60.0) -> dict[str, Any]:
    sc = load_scenario("hobby_figure8_sensors", {"duration": duration,
                                                "plant.half_track": B_TRUE,
                                                "plant.wheels": TRUTH})
    res = run_scenario(sc)
    est = track.estimate(res.sim.readings, res.sim.xhat, sc.sim.dt,
                         sc.sensors.encoders.counts_per_rev, sc.controller_params.vector())
    return {"b_err": est.b[-1] / B_TRUE - 1, "sigma_b": est.sigma_b[-1] / B_TRUE,
            "ratio_err": est.ratio[-1] / (TRUTH["right"] / TRUTH["left"]) - 1,
            "t_02": est.converged(B_TRUE, 2e-3), "t_01": est.converged(B_TRUE, 1e-3)}


def section(seeds: int = 20, mc: int = 500, mc_uncal: int = 40) -> list[str]:
    t0 = time.perf_counter()
    acc = umbmark_accuracy(seeds)
    lines = ["## Odometry calibration (tape and gyro)", "",
             f"UMBmark (5 runs each way, 4 m squares, 2 mm tape noise) after a 5 m straight run, "
             f"closed loop on the hobby robot (motors, sensors, EKF), wheels 0.5 % unequal and "
             f"b 1 % off, {seeds} seeds (`python -m bench.calibration`; targets: ratio within "
             "0.05 %, b within 0.1 %):", "",
             "| estimate | max abs ratio error | max abs b error | max abs mean-radius error |",
             "|---|---|---|---|"]
    for k in ("umbmark", "fused"):
        a = np.array([[r[f"{k}_ratio"], r[f"{k}_b"], r[f"{k}_mean"]] for r in acc])
        m = np.max(np.abs(a), axis=0) * 100
        lines.append(f"| {k} | {m[0]:.4f} % | {m[1]:.4f} % | {m[2]:.4f} % |")
    g = gyro_convergence()
    t02 = "never" if g["t_02"] is None else f"{g['t_02']:.1f} s"
    lines += ["", f"The gyro's half-track over 60 s of the hobby figure-eight (b 1 % off, wheels "
              f"0.5 % apart): error {g['b_err'] * 100:+.3f} % (1 sigma {g['sigma_b'] * 100:.3f} "
              f"%), within 0.2 % from {t02}; ratio error {g['ratio_err'] * 100:+.4f} %.", ""]
    if mc:
        for name, n in (("robot_calibrated", mc), ("robot_wheels", mc_uncal)):
            study = rmc.load(name, n=n)
            summ = rmc.summary(rmc.run(study))
            lines += [f"Whole-robot Monte Carlo `{name}` ({n} draws per scenario):", "",
                      "| scenario | controller | runs | success | 95 % Wilson interval |",
                      "|---|---|---|---|---|"]
            lines += [f"| {s['scenario']} | {s['controller']} | {s['runs']} | "
                      f"{s['success_rate'] * 100:.1f} % | {s['ci_low'] * 100:.1f}-"
                      f"{s['ci_high'] * 100:.1f} % |" for s in summ]
            lines.append("")
    lines.append(f"Section time: {time.perf_counter() - t0:.0f} s.")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.calibration", description=__doc__)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--mc", type=int, default=500)
    ap.add_argument("--mc-uncalibrated", type=int, default=40)
    a = ap.parse_args(argv)
    print("\n".join(section(a.seeds, a.mc, a.mc_uncalibrated)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

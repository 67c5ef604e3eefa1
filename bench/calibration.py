"""Calibration accuracy (issue targets): UMBmark with 5 runs each way and 2 mm tape noise on
wheels 0.5 % unequal and b 1 % off, over 20 seeds, closed loop (the hobby robot, its motors,
sensors and EKF: runtime/calibration/simulated.py): Borenstein and Feng's formulas and the
least-squares fit on the same runs, one round and two (the second round's squares driven on the
first round's result), beside the Cramer-Rao bound of 2 mm tape and 5 runs; the gyro's
half-track over 60 s of the hobby figure-eight, offline and online (the track stage); the
whole-robot Monte Carlo with and without calibration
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
from sbtwr.calibration import simulated, umbmark
from sbtwr.calibration.square import stop
from sbtwr.core import artifacts
from sbtwr.estimation import track
from sbtwr.studies import robot_montecarlo as rmc

R, B = 0.04, 0.1
TRUTH = {"right": R * 1.0025, "left": R * 0.9975}  # 0.5 % unequal
B_TRUE = B * 1.01


def one_seed(seed: int, tape: float = simulated.TAPE, side: float = 4.0, rounds: int = 2,
             length: float = 5.0, straight_runs: int = 1) -> dict[str, float]:
    """One builder's calibration (per round ``straight_runs`` straight runs, then UMBmark,
    ``rounds`` times): each estimate's relative errors ("umbmark1": the first round's
    least-squares fit), the first round's residual scatter [m] and standard errors."""
    info: dict[str, Any] = {}
    found = simulated.calibrated("hobby", {"plant.wheels": TRUTH, "plant.half_track": B_TRUE},
                                 seed, side=side, length=length, tape=tape, rounds=rounds,
                                 straight_runs=straight_runs, details=info)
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


def cramer_rao(side: float = 4.0, runs: int = umbmark.RUNS, tape: float = simulated.TAPE
               ) -> tuple[float, float]:
    """The Cramer-Rao bound (1 sigma) of the radius ratio and of b, relative, from ``runs``
    squares each way with independent normal tape noise ``tape`` [m] per coordinate: the
    inverse Fisher information tape^2 (J^T J)^-1, J the ends' derivatives in (e, b) at the
    truth (``square.stop``, the fit's model; unbiased estimators of e = (R_r - R_l) / (R_r +
    R_l) and b)."""
    used = (R, R, B)
    r0 = (TRUTH["right"] + TRUTH["left"]) / 2
    e0 = (TRUTH["right"] - TRUTH["left"]) / (2 * r0)

    def ends(q: np.ndarray) -> np.ndarray:
        truth = (r0 * (1 + q[0]), r0 * (1 - q[0]), q[1])
        return np.concatenate([stop(side, d, used, truth, np.zeros(2)) for d in (-1.0, 1.0)])

    q0, h = np.array([e0, B_TRUE]), np.array([1e-7, 1e-7 * B_TRUE])
    J = np.column_stack([(ends(q0 + h[k] * np.eye(2)[k]) - ends(q0 - h[k] * np.eye(2)[k]))
                         / (2 * h[k]) for k in range(2)])
    cov = tape**2 * np.linalg.inv(runs * J.T @ J)
    return float(2 * np.sqrt(cov[0, 0])), float(np.sqrt(cov[1, 1]) / B_TRUE)


def umbmark_accuracy(seeds: int, workers: int = 2, rounds: int = 2, length: float = 5.0,
                     straight_runs: int = 1) -> list[dict[str, float]]:
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(one_seed, range(seeds), [simulated.TAPE] * seeds, [4.0] * seeds,
                             [rounds] * seeds, [length] * seeds, [straight_runs] * seeds))


def gyro_convergence(duration: float = 60.0, online: bool = False) -> dict[str, Any]:
    """The gyro's half-track over the hobby figure-eight (b 1 % off, wheels 0.5 % apart):
    offline (``estimation.track.estimate`` over the run's readings) or online (the loop's
    track stage feeding the EKF's odometry), its errors, the first times from which b stays
    within 0.2 % and 0.1 %, and the run's final position error [m]."""
    sc = load_scenario("hobby_figure8_sensors", {"duration": duration,
                                                "plant.half_track": B_TRUE,
                                                "plant.wheels": TRUTH,
                                                "estimator.track": online})
    res = run_scenario(sc)
    if online:
        states = list(artifacts.load_json("track.json")["states"])
        tk = res.sim.track
        e = tk[:, states.index("e")]
        est = track.TrackEstimate(res.sim.theta_t, tk[:, states.index("b")], (1 + e) / (1 - e),
                                  tk[:, states.index("b_z")], np.sqrt(tk[:, 3]),
                                  np.sqrt(tk[:, 6]))
    else:
        est = track.estimate(res.sim.readings, res.sim.xhat, sc.sim.dt,
                             sc.sensors.encoders.counts_per_rev,
                             sc.controller_params.vector())
    return {"b_err": est.b[-1] / B_TRUE - 1, "sigma_b": est.sigma_b[-1] / B_TRUE,
            "ratio_err": est.ratio[-1] / (TRUTH["right"] / TRUTH["left"]) - 1,
            "t_02": est.converged(B_TRUE, 2e-3), "t_01": est.converged(B_TRUE, 1e-3),
            "final": res.metrics["final_position_error_m"]}


def estimates(rounds: int) -> list[tuple[str, str]]:
    """(key of ``one_seed``, label) of the estimates of a calibration in ``rounds`` rounds."""
    out = [("bf", "Borenstein and Feng's formulas, 1 round"),
           ("umbmark1", "least squares, 1 round (the command's)")]
    if rounds > 1:
        out.append(("umbmark", "least squares, 2nd round (squares on round 1's result)"))
    return [*out, ("fused", f"round {rounds}'s fused with the gyro's over its squares")]


def accuracy_lines(acc: list[dict[str, float]], rounds: int = 2) -> list[str]:
    """The accuracy table: per estimate the ratio's and b's errors (max abs, and b's mean and
    spread), b / R's (what UMBmark measures: the turns are wheel arcs) and the mean radius'."""
    lines = ["| estimate | ratio, max abs | b, max abs | b, mean +- sd | b / R, max abs | "
             "b / R, mean +- sd | mean radius, max abs |", "|---|---|---|---|---|---|---|"]
    for k, what in estimates(rounds):
        ratio, b, m = (np.array([r[f"{k}_{q}"] for r in acc]) for q in ("ratio", "b", "mean"))
        q = (1 + b) / (1 + m) - 1
        lines.append(f"| {what} | {np.max(np.abs(ratio)):.4%} | {np.max(np.abs(b)):.4%} | "
                     f"{b.mean():+.4%} +- {b.std():.4%} | {np.max(np.abs(q)):.4%} | "
                     f"{q.mean():+.4%} +- {q.std():.4%} | {np.max(np.abs(m)):.4%} |")
    return lines


def floor_lines(acc: list[dict[str, float]]) -> list[str]:
    """The Cramer-Rao bounds beside the measured scatter."""
    cr_ratio, cr_b = cramer_rao()
    scatter = float(np.sqrt(np.mean([r["sigma"] ** 2 for r in acc])))
    _, cr_b_seen = cramer_rao(tape=scatter)
    corr = np.corrcoef([r["umbmark1_b"] for r in acc], [r["umbmark1_mean"] for r in acc])[0, 1]
    return ["", f"Cramer-Rao bound of 5 runs each way with 2 mm tape on the 4 m square (1 "
            f"sigma): ratio {cr_ratio:.5%}, b / R {cr_b:.4%}. The ends scatter more than the "
            f"tape: {scatter * 1e3:.1f} mm RMS residual (the closed loop's run-to-run spread), "
            f"whose bound is {cr_b_seen:.4%}. b alone also carries the straight run's scale "
            f"(2 mm on 5 m: 0.04 % 1 sigma): its error follows the mean radius' (correlation "
            f"{corr:.3f}), the ratio b / R the odometry's heading uses does not."]


def gyro_lines() -> list[str]:
    out = ["", "The gyro's half-track, 60 s of the hobby figure-eight (b 1 % off, wheels 0.5 % "
           "apart):", "", "| track filter | b error (1 sigma) | within 0.2 % from | within 0.1 "
           "% from | ratio error | final position error |", "|---|---|---|---|---|---|"]
    for online in (False, True):
        g = gyro_convergence(online=online)
        t = ["never" if g[k] is None else f"{g[k]:.1f} s" for k in ("t_02", "t_01")]
        out.append(f"| {'online (track stage)' if online else 'offline (over the run)'} | "
                   f"{g['b_err']:+.3%} ({g['sigma_b']:.3%}) | {t[0]} | {t[1]} | "
                   f"{g['ratio_err']:+.4%} | {g['final'] * 1e3:.1f} mm |")
    return out


def mc_lines(name: str, n: int) -> list[str]:
    summ = rmc.summary(rmc.run(rmc.load(name, n=n)))
    return [f"Whole-robot Monte Carlo `{name}` ({n} draws per scenario):", "",
            "| scenario | controller | runs | success | 95 % Wilson interval |",
            "|---|---|---|---|---|",
            *(f"| {s['scenario']} | {s['controller']} | {s['runs']} | "
              f"{s['success_rate'] * 100:.1f} % | {s['ci_low'] * 100:.1f}-"
              f"{s['ci_high'] * 100:.1f} % |" for s in summ), ""]


def section(seeds: int = 20, mc: int = 500, mc_uncal: int = 40) -> list[str]:
    t0 = time.perf_counter()
    acc = umbmark_accuracy(seeds, straight_runs=3)  # the command's default (--runs 3)
    lines = ["## Odometry calibration (tape and gyro)", "",
             "UMBmark (5 runs each way, 4 m squares, 2 mm tape noise) after three 5 m "
             "straight runs (averaged), two rounds, "
             f"closed loop on the hobby robot (motors, sensors, EKF), wheels 0.5 % unequal and "
             f"b 1 % off, {seeds} seeds, relative errors (`python -m bench.calibration`; "
             "targets: ratio within 0.05 %, b within 0.1 %):", "", *accuracy_lines(acc),
             *floor_lines(acc), "", "The same with a 10 m straight run (one UMBmark round):",
             "", *accuracy_lines(umbmark_accuracy(seeds, rounds=1, length=10.0), rounds=1),
             *gyro_lines(), ""]
    if mc:
        lines += [*mc_lines("robot_calibrated", mc), *mc_lines("robot_wheels", mc_uncal)]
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

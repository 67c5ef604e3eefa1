"""Issue #11, item 4 (phase 1): learning rates that carry over between robots.
``python -m bench.study_rates [--out FILE]`` (about 1 minute).

The FBFN controller (torque-input simulator, ``sbtwr.sim.loop.ClosedLoop``) on Table I's robot
and on the hobby robot (``runtime/robot/robots``; plant = controller model = the robot's body),
in the
setting where the networks matter (``sbtwr.studies.study``): a wide boundary layer
(phi_s = phi_eta = 1 rad/s) and viscous wheel friction the controller's model does not have
(Table I: 1 N m s/rad as
the bundled ``*_friction`` scenarios; hobby: 0.0054 N m s/rad, 0.067 N m at the 0.5 m/s cruise,
the size of its gearbox's Coulomb friction). Both the paper's FBFN (``nominal_weight = 0``: the
networks replace the model terms) and the residual one (``= 1``).

Rates: ``paper`` (the printed lambda), ``paper x 1e4``, and the robot-invariant default rho
(``RHO_DEFAULT`` for all six, 1/s^2, and a sweep) turned into lambda for each robot by the
generated ``fbfn_rates`` (``derive.control.fbfn``), with the initial weights in units of the
networks' output scale; ``smc`` (same boundary layer) is the no-learning reference. Reported:
how far the posture weights moved (max |W_p - W_p0|, N m), the adaptation frequency
sqrt(lambda_Wp) |Delta_p0| (rad/s) the rates give, and the tracking.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from sbtwr.control import controllers
from sbtwr.core import artifacts
from sbtwr.robot import motors, params
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop, SimConfig

# (robot, label, unmodelled viscous friction per wheel in N m s/rad). "equivalent": the same
# disturbance of the surface as Table I's 1 N m s/rad, Delta_p0 * 2 c v/R at 0.5 m/s (0.38
# rad/s^2); "realistic": the hobby gearbox's friction size (27 times that disturbance).
PLANTS = (("table1", "1 N m s/rad", 1.0), ("hobby", "equivalent", 2.0e-4),
          ("hobby", "realistic", 0.0054))
SCENARIOS = ("line", "circle", "figure8")
WIDE = 1.0
RHO_DEFAULT = float(artifacts.load_json("learning_rates.json")["proposal"]["rho"])  # 1/s^2
RHO_SWEEP = (2.5, 25.0, 250.0)
LAMBDAS = tuple(artifacts.load_json("learning_rates.json")["lambda_names"])


def lambdas(p: np.ndarray, gains: np.ndarray, rho: float) -> tuple[dict[str, float], np.ndarray]:
    lam, scales = artifacts.function("fbfn_rates")(p, gains, np.full(6, rho))
    return (dict(zip(LAMBDAS, np.asarray(lam).ravel().tolist(), strict=True)),
            np.asarray(scales).ravel())


def output_scales(p: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """[F_p, F_y] = a / |Delta_0| (N m): the networks' output scales on this model."""
    _, sc = lambdas(p, gains, 1.0)
    return sc[[2, 5]]


def scaled_theta0(p: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """The generated initial parameters with the weights in units of the output scale: the
    paper's W0 on Table I (0.0012, 0.0077 N m) times F_robot / F_table1 per network."""
    ctl = controllers.load("fbfn")
    th = controllers.initial_theta(ctl).copy()
    nr = artifacts.load_json("controllers.json")["fbfn"]["n_rules"]
    ratio = output_scales(p, gains) / output_scales(params.table_i().vector(), gains)
    n_p = nr * (2 + len(artifacts.load_json("controllers.json")["fbfn"]["networks"]["p"]
                        ["inputs"]))
    th[:nr] *= ratio[0]
    th[n_p:n_p + nr] *= ratio[1]
    return th


def run(robot: str, friction: float, scenario: str, rates: str, nominal_weight: float,
        scale_w0: bool = False) -> dict[str, object]:
    p = params.load(motors.ROBOT_DIR / f"{robot}.toml").vector()
    m = motors.load(robot)
    tmax = min(50.0, m.stall_torque())
    sc = scenarios.load(scenario)
    kind = "smc" if rates == "smc" else "fbfn"
    ctl = controllers.load(kind)
    over = {**dict(sc.gains), "tau_max": tmax, "phi_s": WIDE, "phi_eta": WIDE}
    if kind == "fbfn":
        over["nominal_weight"] = nominal_weight
        base = ctl.gains(over)
        paper = {n: float(base[ctl.gain_names.index(n)]) for n in LAMBDAS}
        if rates == "paper x 1e4":
            over.update({n: v * 1e4 for n, v in paper.items()})
        elif rates.startswith("rho "):
            over.update(lambdas(p, base, float(rates.split()[1]))[0])
    gains = ctl.gains(over)
    theta0 = controllers.initial_theta(ctl) if ctl.adaptive else None
    if ctl.adaptive and scale_w0:
        theta0 = scaled_theta0(p, gains)
    loop = ClosedLoop(ctl, SimConfig(torque_limit=tmax, friction=friction))
    res = loop.run(sc.x0, sc.reference_samples(), p, p, gains, theta0, theta_every=100)
    e = np.hypot(res.x[:, 0] - res.ref[:, 0], res.x[:, 1] - res.ref[:, 1])
    tail = e[res.t >= res.t[-1] - 10.0]
    out: dict[str, object] = {
        "status": res.status, "t_end": float(res.t[-1]), "final": float(e[-1]),
        "rms_tail": float(np.sqrt(np.mean(tail**2))), "alpha": float(np.max(np.abs(res.x[:, 3]))),
        "effort": float(np.sum(res.u**2) * sc.sim.dt),
        "dW": float("nan"), "freq": float("nan")}
    if kind == "fbfn":
        nr = artifacts.load_json("controllers.json")["fbfn"]["n_rules"]
        dW = np.abs(res.theta[:, :nr] - res.theta[0, :nr]).max()
        _, scales = lambdas(p, gains, 1.0)
        lam_wp = gains[ctl.gain_names.index("lambda_Wp")]
        out.update(dW=float(dW), freq=float(np.sqrt(lam_wp) * abs(scales[0])))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    t0 = time.time()
    lines = ["| robot | friction | scenario | rates | nominal_weight | status | final error (m) | "
             "rms error last 10 s (m) | max abs alpha | control effort (N^2 m^2 s) | "
             "max abs (W_p - W_p0) (N m) | sqrt(lambda_Wp) abs(Delta_p0) (rad/s) |",
             "|" + "---|" * 12]
    scales_lines = []
    for robot in dict.fromkeys(r for r, _, _ in PLANTS):
        p = params.load(motors.ROBOT_DIR / f"{robot}.toml").vector()
        g = controllers.load("fbfn").gains()
        lam, sc = lambdas(p, g, RHO_DEFAULT)
        scales_lines.append(
            f"| {robot} | {sc[0]:.4g} | {sc[1]:.4g} | {sc[2]:.4g} | {sc[3]:.4g} | {sc[4]:.4g} | "
            f"{sc[5]:.4g} | "
            + " | ".join(f"{lam[n]:.3g}" for n in LAMBDAS) + " |")
    summary: dict[tuple[str, str], dict[str, int]] = {}
    rate_sets = ("paper", "paper x 1e4", f"rho {RHO_DEFAULT:g}, W0 as printed",
                 *(f"rho {r:g}" for r in RHO_SWEEP))
    for robot, label, friction in PLANTS:
        for scenario in SCENARIOS:
            cases = [("smc", 0.0)] + [(r, w) for w in (0.0, 1.0) for r in rate_sets]
            for rates, w in cases:
                r = run(robot, friction, scenario, rates.split(",")[0], w,
                        rates.startswith("rho") and "printed" not in rates)
                tg = dict(scenarios.load(scenario).targets)
                ok = (r["status"] == "completed" and r["final"] <= tg["final_position_error_m"]
                      and r["alpha"] <= tg["max_abs_alpha_rad"])
                key = (rates, "-" if rates == "smc" else f"{w:g}")
                summary.setdefault(key, {})
                summary[key][f"{robot} ({label})"] = summary[key].get(f"{robot} ({label})",
                                                                      0) + int(ok)
                status = r["status"] if r["status"] == "completed" else \
                    f"{r['status']} at {r['t_end']:.2f} s"
                lines.append(
                    f"| {robot} | {label} | {scenario} | {rates} | "
                    f"{'-' if rates == 'smc' else w:} | {status} | {r['final']:.4f} | "
                    f"{r['rms_tail']:.4f} | {r['alpha']:.3f} | {r['effort']:.3g} | {r['dW']:.3g} | "
                    f"{r['freq']:.3g} |".replace("nan", "-"))
    plants = [f"{r} ({lb})" for r, lb, _ in PLANTS]
    text = "\n".join([
        "# Learning rates across robots (issue #11, item 4)", "",
        f"Written by `python -m bench.study_rates` ({time.time() - t0:.0f} s); see its docstring."
        f" rho default = {RHO_DEFAULT} 1/s^2 for all six rates.", "",
        "Scales (`fbfn_rates`, default gains) and the lambda the default rho gives:", "",
        "| robot | Delta_p0 (1/(kg m^2)) | a_p (rad/s^2) | F_p (N m) | Delta_y0 | a_y | F_y | "
        + " | ".join(LAMBDAS) + " |", "|" + "---|" * 13, *scales_lines, "",
        "Rates 'rho X': the six lambda from rho = X by `fbfn_rates`, the initial weights in units "
        "of the output scale (the paper's W0 times F_robot / F_table1); 'W0 as printed': the "
        "paper's 0.0012, 0.0077 N m.", "",
        "Scenario targets met (of line, circle, figure-eight):", "",
        "| rates | nominal_weight | " + " | ".join(plants) + " |",
        "|" + "---|" * (2 + len(plants)),
        *(f"| {k[0]} | {k[1]} | " + " | ".join(f"{v.get(pl, 0)}/3" for pl in plants) + " |"
          for k, v in summary.items()), "", *lines, ""])
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

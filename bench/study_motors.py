"""Issue #11, item 6 (phase 1): do the paper's controllers meet their targets through the motors,
and which effect decides? ``python -m bench.study_motors [--out FILE]`` (about 2 minutes).

For each bundled robot with motors (``runtime/robot/robots``), each tracking scenario (its
reference,
start and gains; plant = controller model = the robot's body) and both controllers, the
closed loop is run

* ``torque``: ideal torque actuators (``sbtwr.sim.loop.ClosedLoop``), torques limited to what the
  motor gives at its current limit (tau_max and the actuator limit);
* ``motors``: through the generated output stage and the plant with motors
  (``bench.motor_loop``), the controller's model without the rotors (rotor_inertia = 0 in its
  p: the phase-1 setting, before the rotors joined the controllers' model);

and, to find out which effect matters, ``motors`` with one thing changed: the rotor inertia
removed from the plant (``J_m = 0``), the voltage and current limits lifted (``no limits``), the
friction not compensated (``no comp``), the inductance changed (``L = 0`` / ``L = 1 mH``), or
the controller's nominal model told the rotors' inertia: ``ctrl N^2 J_m`` (added to the wheels'
I_wa, the naive reflected inertia) and ``ctrl + tilt`` (also 2 J_m (N - 1)^2 on I_yy: all of the
rotors' mass-matrix terms but the constant pitch-forward coupling -2 J_m N (N - 1)/R, which no
body parameter can carry), alone and with the friction not (or half) compensated, and
``ctrl rotors (derived)``: the controller's p with the rotor entries (phase 2: the derived
terms, cross term included).

Targets: the scenario's (final position error, max |alpha|).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sbtwr.control import controllers
from sbtwr.robot import motors, params
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop, SimConfig

from . import motor_loop

ROBOTS = ("table1", "hobby")
SCENARIOS = ("line", "circle", "figure8")
KINDS = ("smc", "fbfn")


@dataclass(frozen=True)
class Variant:
    label: str
    changes: tuple[tuple[str, float], ...] = ()  # motor-vector changes (plant)
    compensation: float = 1.0
    inductance: float | None = None  # None: the robot's
    ctrl_rotor: str = ""  # "", "naive", "tilt"
    no_limits: bool = False


VARIANTS = (
    Variant("motors"),
    Variant("J_m = 0", (("rotor_inertia", 0.0),)),
    Variant("no limits", no_limits=True),
    Variant("no comp", compensation=0.0),
    Variant("comp 50 %", compensation=0.5),
    Variant("L = 0", inductance=0.0),
    Variant("L = 1 mH", inductance=1e-3),
    Variant("ctrl N^2 J_m", ctrl_rotor="naive"),
    Variant("ctrl + tilt", ctrl_rotor="tilt"),
    Variant("ctrl rotors (derived)", ctrl_rotor="derived"),
    Variant("ctrl N^2 J_m, no comp", compensation=0.0, ctrl_rotor="naive"),
    Variant("ctrl N^2 J_m, comp 50 %", compensation=0.5, ctrl_rotor="naive"),
)

I_IWA, I_IYY = params.index("Iwa"), params.index("Iyy")


def _index() -> dict[str, int]:
    return {str(r["name"]): i for i, r in enumerate(motors.layout())}


ROTOR = ("rotor_inertia", "gear_ratio")  # entries of p (generated/parameters.json)


def controller_model(p: np.ndarray, m: motors.MotorSet, how: str) -> np.ndarray:
    """The controller's p: without the rotors ("", "naive", "tilt": optionally their inertia
    lumped into the body's parameters, see the docstring) or with them ("derived")."""
    if how == "derived":
        return p.copy()
    pc = p.copy()
    pc[params.index("rotor_inertia")] = 0.0
    n, j = m["gear_ratio"], m["rotor_inertia"]
    if how in ("naive", "tilt"):
        pc[I_IWA] += n * n * j
    if how == "tilt":
        pc[I_IYY] += 2 * j * (n - 1) ** 2
    return pc


def summarise(x: np.ndarray, ref: np.ndarray, status: str, t_end: float) -> dict[str, float]:
    e = np.hypot(x[:, 0] - ref[:, 0], x[:, 1] - ref[:, 1])
    return {"status": status, "t_end": t_end, "final": float(e[-1]),
            "alpha": float(np.max(np.abs(x[:, 3])))}


def run_one(robot: str, scenario: str, kind: str, variant: Variant | None) -> dict[str, object]:
    p = params.load(motors.ROBOT_DIR / f"{robot}.toml").vector()
    m0 = motors.load(robot)
    sc = scenarios.load(scenario)
    ctl = controllers.load(kind)
    tmax = min(50.0, m0.stall_torque())
    gains = ctl.gains({**dict(sc.gains), "tau_max": tmax})
    theta0 = controllers.initial_theta(ctl) if ctl.adaptive else None
    ref = sc.reference_samples()
    if variant is None:
        res = ClosedLoop(ctl, SimConfig(torque_limit=tmax)).run(sc.x0, ref, p, p, gains, theta0)
        out = summarise(res.x, res.ref, res.status, float(res.t[-1]))
        out.update(V=float("nan"), i=float("nan"), vsat=float("nan"), isat=float("nan"),
                   terr=float("nan"), u=float(np.max(np.abs(res.u))))
        return out
    idx = _index()
    m = m0.vector().copy()
    p = p.copy()
    for k, v in variant.changes:
        if k in ROTOR:
            p[params.index(k)] = v
        else:
            m[idx[k]] = v
    if variant.inductance is not None:
        m[idx["inductance"]] = variant.inductance
    supply = m0["voltage_max"]
    if variant.no_limits:
        m[idx["voltage_max"]] = m[idx["current_max"]] = supply = 1e6
    inductive = m[idx["inductance"]] > 0
    cfg = motor_loop.LoopConfig(inductive=inductive, substeps=8 if inductive else 4)
    pc = controller_model(p, m0, variant.ctrl_rotor)
    r = motor_loop.run(ctl, cfg, sc.x0, ref, p, pc, gains, m, supply, variant.compensation,
                       theta0)
    out = summarise(r.x, r.ref, r.status, float(r.t[-1]))
    vmax, imax = m[idx["voltage_max"]], m[idx["current_max"]]
    out.update(V=float(np.max(np.abs(r.V))), i=float(np.max(np.abs(r.i))),
               vsat=float(np.mean(np.abs(r.V) >= vmax * (1 - 1e-9))),
               isat=float(np.mean(np.abs(r.i) >= imax * (1 - 1e-3))),
               terr=float(np.sqrt(np.mean((r.tau - r.u) ** 2))), u=float(np.max(np.abs(r.u))))
    return out


def input_gains(robot: str) -> dict[str, float]:
    """Delta_p = r1 g22 + r2 g21 (C_theta -> S1_dot) and g23 (C_y -> omega_dot) at the upright
    rest: the controller's model (``decoupled``, no rotors) and the plant with its rotors (the
    current -> acceleration sensitivity of ``dynamics_motors`` over N k_t)."""
    import casadi as ca
    from sbtwr.core import artifacts

    p = params.load(motors.ROBOT_DIR / f"{robot}.toml").vector()
    m = motors.load(robot).vector().copy()
    idx = _index()
    m[idx["inductance"]] = 1.0
    g = dict(zip(controllers.load("smc").gain_names, controllers.load("smc").gains(),
                 strict=True))
    p_blind = controller_model(p, motors.load(robot), "")
    _, B = artifacts.function("decoupled")(np.zeros(7), p_blind)
    B = np.asarray(B)
    x = ca.SX.sym("x", 9)
    f = artifacts.function("dynamics_motors")(x, ca.DM.zeros(2), p, m)
    J = np.asarray(ca.Function("j", [x], [ca.jacobian(f, x)])(np.zeros(9)))
    per_torque = J[4:7, 7:9] / (p[params.index("gear_ratio")] * m[idx["torque_constant"]])
    common = per_torque @ np.array([0.5, 0.5])  # C_theta = tau_r + tau_l
    diff = per_torque @ np.array([0.5, -0.5])  # C_y = tau_r - tau_l
    return {"Delta_p model": g["r1"] * B[1, 0] + g["r2"] * B[0, 0], "g23 model": B[2, 1],
            "Delta_p plant": g["r1"] * common[1] + g["r2"] * common[0], "g23 plant": diff[2]}


def met(row: dict[str, object], scenario: str) -> bool:
    targets = dict(scenarios.load(scenario).targets)
    return (row["status"] == "completed"
            and row["final"] <= targets.get("final_position_error_m", np.inf)
            and row["alpha"] <= targets.get("max_abs_alpha_rad", np.inf))


def table(rows: list[tuple[str, str, str, str, dict[str, object]]]) -> str:
    head = ("| robot | scenario | controller | loop | status | final error (m) | max abs alpha "
            "(rad) | max abs u (N m) | max abs V | max abs i (A) | at V limit | at i limit | "
            "rms(tau - u) (N m) | targets |")
    lines = [head, "|" + "---|" * 14]
    for robot, scenario, kind, label, row in rows:
        status = row["status"] if row["status"] == "completed" else \
            f"{row['status']} at {row['t_end']:.2f} s"
        lines.append(
            f"| {robot} | {scenario} | {kind} | {label} | {status} | {row['final']:.4f} | "
            f"{row['alpha']:.3f} | {row['u']:.3g} | {row['V']:.3g} | {row['i']:.3g} | "
            f"{row['vsat']:.1%} | {row['isat']:.1%} | {row['terr']:.3g} | "
            f"{'met' if met(row, scenario) else 'missed'} |")
    return "\n".join(lines).replace("nan%", "-").replace("| nan ", "| - ")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="write the Markdown here too")
    ap.add_argument("--robots", nargs="*", default=list(ROBOTS))
    args = ap.parse_args(argv)
    t0 = time.time()
    rows = []
    for robot in args.robots:
        for scenario in SCENARIOS:
            for kind in KINDS:
                rows.append((robot, scenario, kind, "torque",
                             run_one(robot, scenario, kind, None)))
                for v in VARIANTS:
                    rows.append((robot, scenario, kind, v.label,
                                 run_one(robot, scenario, kind, v)))
    gains_lines = ["| robot | Delta_p, controller's model | Delta_p, plant with rotors | ratio | "
                   "g23, model | g23, plant | ratio |", "|---|---|---|---|---|---|---|"]
    for robot in args.robots:
        ig = input_gains(robot)
        gains_lines.append(
            f"| {robot} | {ig['Delta_p model']:.4g} | {ig['Delta_p plant']:.4g} | "
            f"{ig['Delta_p model'] / ig['Delta_p plant']:.3g} | {ig['g23 model']:.4g} | "
            f"{ig['g23 plant']:.4g} | {ig['g23 model'] / ig['g23 plant']:.3g} |")
    summary = ["| robot | loop | " + " | ".join(f"{sc} {k}" for sc in SCENARIOS for k in KINDS)
               + " |", "|" + "---|" * (2 + len(SCENARIOS) * len(KINDS))]
    labels = ["torque", *(v.label for v in VARIANTS)]
    for robot in args.robots:
        for label in labels:
            cells = [("met" if met(row, sc) else
                      ("fell" if row["status"] != "completed" else "missed"))
                     for rb, sc, _, lb, row in rows if rb == robot and lb == label]
            summary.append(f"| {robot} | {label} | " + " | ".join(cells) + " |")
    text = "\n".join([
        "# Motors in the loop (issue #11, item 6)", "",
        f"Written by `python -m bench.study_motors` ({time.time() - t0:.0f} s). See the module "
        "docstring for the loops.", "",
        "Torque-to-acceleration gains at the upright rest (default r1, r2), from the generated "
        "functions:", "", *gains_lines, "", "Targets (the scenario's):", "", *summary, "",
        table(rows), ""])
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Feasibility of a reference before a run: the steady tilt and wheel torques it needs.

Along a reference the robot must accelerate at v_r_dot while turning at omega_r and omega_r_dot.
Holding the tilt constant (omega_alpha = 0) that takes the tilt alpha with a(alpha, omega_r) =
v_r_dot, the steady relation of ``derive/model/steady.py`` (generated ``steady``), and the wheel
torques that ``steady`` gives at that tilt with the yaw acceleration omega_r_dot. A reference is
refused when that tilt exceeds ``tilt_limit`` (0.2 rad, the tilt bound of the tracking targets)
or a torque exceeds the actuator limit: the feedback needs headroom beyond these feedforward
values, so passing the check is necessary, not sufficient. The error names the time, the place,
the limit and the needed value; runs can override the check (``[reference] allow_infeasible =
true`` in a scenario, ``--allow-infeasible`` on the command line).

The default acceleration limit of waypoint paths (``default_accel``) is a(alpha) at half the
tilt bound, the margin left for the feedback and the transients.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np

from ..core import artifacts, layout
from ..core.errors import InputError

#: Tilt bound of the tracking targets [rad]; the feasibility check's tilt limit.
TILT_LIMIT = 0.2
#: Fraction of TILT_LIMIT the default acceleration of waypoint paths may tilt the robot.
TILT_MARGIN = 0.5
_NEWTON = 12


class FeasibilityError(InputError):
    """A reference needs more tilt or torque than the robot has (one line: when, where, what)."""


def steady_accel(alpha: float, p: np.ndarray, omega: float = 0.0) -> float:
    """The forward acceleration a(alpha, omega) that holds the tilt alpha [m/s^2]."""
    return float(artifacts.function("steady")(alpha, 0.0, omega, 0.0, p)[0])


def default_accel(p: np.ndarray) -> float:
    """The default a_max of waypoint paths: a(TILT_MARGIN * TILT_LIMIT) [m/s^2]."""
    return steady_accel(TILT_MARGIN * TILT_LIMIT, p)


@cache
def _solver(n: int) -> ca.Function:
    """(v_dot[n], v[n], omega[n], omega_dot[n], p[n_params]) -> (alpha[n], residual[n], tau[2, n]):
    alpha from a(alpha, omega) = v_dot by Newton's method, then the steady torques."""
    steady = artifacts.function("steady")
    a_r, v, om, omd = (ca.SX.sym(k) for k in ("a_r", "v", "om", "omd"))
    p = ca.SX.sym("p", len(layout.parameters()))
    al = ca.SX.sym("al")
    acc = steady(al, v, om, omd, p)[0]
    acc_fn = ca.Function("acc", [al, v, om, omd, p], [acc, ca.jacobian(acc, al)])
    slope = acc_fn(0, 0, 0, 0, p)[1]
    alpha = a_r / slope
    for _ in range(_NEWTON):
        f, df = acc_fn(alpha, v, om, omd, p)
        alpha = ca.fmin(1.5, ca.fmax(-1.5, alpha - (f - a_r) / df))
    f, _ = acc_fn(alpha, v, om, omd, p)
    tau = steady(alpha, v, om, omd, p)[1]
    one = ca.Function("need", [a_r, v, om, omd, p], [alpha, f - a_r, tau])
    return one.map(n)


@cache
def ref_columns() -> dict[str, int]:
    """Index of each reference row entry (generated/controllers.json)."""
    return {r["name"]: i for i, r in enumerate(artifacts.load_json("controllers.json")["smc"]
                                                ["ref"])}


def requirements(ref: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady tilt (n,), its residual (n,; not ~0 where no tilt holds v_r_dot) and wheel
    torques (n, 2) for reference rows ``ref`` (n, 7) and parameters p (n_params,)."""
    col = ref_columns()
    rows = np.atleast_2d(ref)
    alpha, res, tau = _solver(rows.shape[0])(rows[:, col["vdot_r"]], rows[:, col["v_r"]],
                                              rows[:, col["omega_r"]],
                                              rows[:, col["omegadot_r"]], p)
    return (np.asarray(alpha).ravel(), np.asarray(res).ravel(), np.asarray(tau).T)


def check(ref: np.ndarray, t: np.ndarray, p: np.ndarray, torque_limit: float,
          tilt_limit: float = TILT_LIMIT, where: str = "reference",
          locate=None) -> None:
    """Raise ``FeasibilityError`` naming the sample that exceeds a limit the most.

    ref (n, 7) reference rows at times t (n,) [s]; p (n_params,) the robot's parameters;
    ``locate(k)`` an optional description of sample k's place (default its x_r, y_r)."""
    alpha, res, tau = requirements(ref, p)
    c = ref_columns()
    x, y, v, om, a, omd = (ref[:, c[n]] for n in ("x_r", "y_r", "v_r", "omega_r", "vdot_r",
                                                   "omegadot_r"))
    solved = np.abs(res) <= 1e-6 * (1 + np.abs(a))
    tilt_ratio = np.where(solved, np.abs(alpha) / tilt_limit, np.inf)
    tau_ratio = np.max(np.abs(tau), axis=1) / torque_limit
    ratio = np.maximum(tilt_ratio, tau_ratio)
    if not np.any(ratio > 1.0):
        return
    k = int(np.argmax(ratio))  # the worst sample (the first one if no tilt holds it)
    if not np.all(solved):
        k = int(np.flatnonzero(~solved)[0])
    place = locate(k) if locate else f"(x_r, y_r) = ({x[k]:.3f}, {y[k]:.3f}) m"
    head = f"{where}: at t = {t[k]:.3f} s, {place}"
    override = ("refused before the run (set [reference] allow_infeasible = true, or pass "
                "--allow-infeasible, to run it anyway)")
    if tilt_ratio[k] >= tau_ratio[k]:
        need = f"{abs(alpha[k]):.3f} rad" if solved[k] else "more than any tilt gives"
        raise FeasibilityError(
            f"{head}, v_r_dot = {a[k]:.3f} m/s^2 at omega_r = {om[k]:.3f} rad/s needs a steady "
            f"tilt of {need}; the limit is {tilt_limit:g} rad: {override}")
    wheel = int(np.argmax(np.abs(tau[k])))
    name = artifacts.load_json("parameters.json")["input"][wheel]["name"]
    raise FeasibilityError(
        f"{head}, v_r = {v[k]:.3f} m/s, omega_r = {om[k]:.3f} rad/s, omega_r_dot = "
        f"{omd[k]:.3f} rad/s^2 need {name} = {abs(tau[k, wheel]):.1f} N m; the limit is "
        f"{torque_limit:g} N m: {override}")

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

import sys
import tempfile
from functools import cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..core import artifacts, cbuild, layout
from ..core.errors import InputError

#: Tilt bound of the tracking targets [rad]; the feasibility check's tilt limit.
TILT_LIMIT = 0.2
#: Fraction of TILT_LIMIT the default acceleration of waypoint paths may tilt the robot.
TILT_MARGIN = 0.5
#: Newton steps of the steady tilt (``_solver``). From alpha = v_r_dot / slope, 5 steps reach
#: the 12-step value to 1.4e-15 rad on every row that has a solution, up to the +-1.5 rad clamp
#: (tests/test_batch.py); 6 keep a step in hand at half the cost of 12 (the check runs once a
#: drawn plant in a Monte Carlo: 12 steps were ~7 ms of a 40 s run's ~30 ms around its loop).
_NEWTON = 6
#: Rows per call of the compiled solver (the last call padded with zero rows).
_CHUNK = 1024


class FeasibilityError(InputError):
    """A reference needs more tilt or torque than the robot has (one line: when, where, what)."""


def steady_accel(alpha: float, p: np.ndarray, omega: float = 0.0) -> float:
    """The forward acceleration a(alpha, omega) that holds the tilt alpha [m/s^2]."""
    return float(artifacts.function("steady")(alpha, 0.0, omega, 0.0, p)[0])


def default_accel(p: np.ndarray) -> float:
    """The default a_max of waypoint paths: a(TILT_MARGIN * TILT_LIMIT) [m/s^2]."""
    return steady_accel(TILT_MARGIN * TILT_LIMIT, p)


@cache
def _solver(n: int, newton: int = _NEWTON) -> ca.Function:
    """(v_dot[n], v[n], omega[n], omega_dot[n], p[n_params]) -> (alpha[n], residual[n], tau[2, n]):
    alpha from a(alpha, omega) = v_dot by ``newton`` steps of Newton's method, then the steady
    torques."""
    steady = artifacts.function("steady")
    a_r, v, om, omd = (ca.SX.sym(k) for k in ("a_r", "v", "om", "omd"))
    p = ca.SX.sym("p", len(layout.parameters()))
    al = ca.SX.sym("al")
    acc = steady(al, v, om, omd, p)[0]
    acc_fn = ca.Function("acc", [al, v, om, omd, p], [acc, ca.jacobian(acc, al)])
    slope = acc_fn(0, 0, 0, 0, p)[1]
    alpha = a_r / slope
    for _ in range(newton):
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


@cache
def _compiled(n: int) -> ca.Function | None:
    """``_solver(n)`` generated as C by CasADi, compiled (``core.cbuild``, cached by content)
    and loaded back (``casadi.external``): the same arithmetic, bit for bit, at the cost of C
    rather than of CasADi's virtual machine (~0.9 us a row instead of ~3 us). None without a
    C compiler (the virtual machine then)."""
    try:
        cbuild.host_compiler()
    except cbuild.CompileError:
        return None
    fn = _solver(n)
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("feasibility.c", {"with_header": False})
        cg.add(fn)
        cg.generate(tmp + "/")
        src = Path(tmp, "feasibility.c").read_text()
    try:
        lib = cbuild.build_shared({"feasibility.c": src}, "feasibility")
    except cbuild.CompileError as err:
        print(f"sbtwr: warning: {err}; the feasibility check runs in CasADi's virtual machine",
              file=sys.stderr)
        return None
    return ca.external(fn.name(), str(lib))


def _solve(cols: list[np.ndarray], p: np.ndarray) -> tuple[np.ndarray, ...]:
    """``_solver`` on the rows (four columns of n) in chunks of ``_CHUNK``, compiled if it can
    be: (alpha (n,), residual (n,), tau (n, 2))."""
    n = cols[0].size
    fn = _compiled(_CHUNK)
    if fn is None:
        alpha, res, tau = _solver(n)(*cols, p)
        return np.asarray(alpha).ravel(), np.asarray(res).ravel(), np.asarray(tau).T
    parts: list[list[np.ndarray]] = [[], [], []]
    for s in range(0, n, _CHUNK):
        k = min(_CHUNK, n - s)
        args = [np.pad(c[s:s + k], (0, _CHUNK - k)) for c in cols]  # zero rows: alpha = 0
        alpha, res, tau = fn(*args, p)
        parts[0].append(np.asarray(alpha).ravel()[:k])
        parts[1].append(np.asarray(res).ravel()[:k])
        parts[2].append(np.asarray(tau)[:, :k].T)
    return tuple(np.concatenate(q) for q in parts)


#: Reference rows within this of a solved row (relative, each input: |change| <= SAME (1 +
#: |value|)) reuse its solution: a circle's rates are constant but for rounding (40,001 rows,
#: 3,002 real changes, 14,000 rounding-level ones). The solution moves by about its slope times
#: that (the tilt by ~1e-13 rad), far below the 3 decimals the check reports.
SAME = 1e-12


def _anchors(cols: np.ndarray) -> np.ndarray:
    """Index (n,) of the row each row reuses the solution of (``SAME``): itself, or an earlier
    row it is within SAME of; the anchors are the rows solved."""
    n = cols.shape[1]
    new = np.ones(n, dtype=bool)
    new[1:] = np.any(np.abs(np.diff(cols, axis=1)) > SAME * (1 + np.abs(cols[:, 1:])), axis=0)
    while True:  # a row drifted beyond SAME from its anchor becomes one (a few passes)
        anchor = np.flatnonzero(new)[np.cumsum(new) - 1]
        far = np.any(np.abs(cols - cols[:, anchor]) > SAME * (1 + np.abs(cols)), axis=0)
        if not far.any():
            return anchor
        new |= far


#: The rows to solve of the last read-only reference asked about (``_rows``): a batch of runs
#: of one scenario asks about the same array for every drawn plant.
_last: list[Any] = [None, None]


def _rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(the inputs of the rows to solve (4, m), their indices (m,), the solved row of every row
    (n,)); kept for a read-only array that owns its data (it cannot have changed since)."""
    if _last[0] is rows:
        return _last[1]
    col = ref_columns()
    cols = np.stack([rows[:, col[k]] for k in ("vdot_r", "v_r", "omega_r", "omegadot_r")])
    solved, which = np.unique(_anchors(cols), return_inverse=True)
    out = (np.ascontiguousarray(cols[:, solved]), solved, which)
    if not rows.flags.writeable and rows.base is None:
        _last[:] = [rows, out]
    return out


def requirements(ref: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady tilt (n,), its residual (n,; not ~0 where no tilt holds v_r_dot) and wheel
    torques (n, 2) for reference rows ``ref`` (n, 7) and parameters p (n_params,); a row within
    ``SAME`` of an earlier solved row takes that row's values."""
    cols, _, which = _rows(np.atleast_2d(ref))
    alpha, res, tau = _solve(list(cols), p)
    return alpha[which], res[which], tau[which]


def check(ref: np.ndarray, t: np.ndarray, p: np.ndarray, torque_limit: float,
          tilt_limit: float = TILT_LIMIT, where: str = "reference",
          locate=None) -> None:
    """Raise ``FeasibilityError`` naming the sample that exceeds a limit the most.

    ref (n, 7) reference rows at times t (n,) [s]; p (n_params,) the robot's parameters;
    ``locate(k)`` an optional description of sample k's place (default its x_r, y_r).
    Evaluated on the solved rows (``requirements``): a row that reuses a solution comes after
    the row it reuses, so the first worst row is a solved one."""
    cols, rows, _ = _rows(np.atleast_2d(ref))
    alpha, res, tau = _solve(list(cols), p)
    c = ref_columns()
    solved = np.abs(res) <= 1e-6 * (1 + np.abs(cols[0]))
    tilt_ratio = np.where(solved, np.abs(alpha) / tilt_limit, np.inf)
    tau_ratio = np.max(np.abs(tau), axis=1) / torque_limit
    ratio = np.maximum(tilt_ratio, tau_ratio)
    if not np.any(ratio > 1.0):
        return
    j = int(np.argmax(ratio))  # the worst sample (the first one if no tilt holds it)
    if not np.all(solved):
        j = int(np.flatnonzero(~solved)[0])
    k = int(rows[j])
    x, y, v, om, a, omd = (ref[k, c[n]] for n in ("x_r", "y_r", "v_r", "omega_r", "vdot_r",
                                                   "omegadot_r"))
    place = locate(k) if locate else f"(x_r, y_r) = ({x:.3f}, {y:.3f}) m"
    head = f"{where}: at t = {t[k]:.3f} s, {place}"
    override = ("refused before the run (set [reference] allow_infeasible = true, or pass "
                "--allow-infeasible, to run it anyway)")
    if tilt_ratio[j] >= tau_ratio[j]:
        need = f"{abs(alpha[j]):.3f} rad" if solved[j] else "more than any tilt gives"
        raise FeasibilityError(
            f"{head}, v_r_dot = {a:.3f} m/s^2 at omega_r = {om:.3f} rad/s needs a steady "
            f"tilt of {need}; the limit is {tilt_limit:g} rad: {override}")
    wheel = int(np.argmax(np.abs(tau[j])))
    name = artifacts.load_json("parameters.json")["input"][wheel]["name"]
    raise FeasibilityError(
        f"{head}, v_r = {v:.3f} m/s, omega_r = {om:.3f} rad/s, omega_r_dot = "
        f"{omd:.3f} rad/s^2 need {name} = {abs(tau[j, wheel]):.1f} N m; the limit is "
        f"{torque_limit:g} N m: {override}")

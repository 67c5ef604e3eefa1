"""A plain LQR baseline, controller kind ``lqr``: balance and speed/yaw by an LQR design on the
derived model linearised at the upright at rest, under the same kinematic outer loop as the
paper's controllers.

    outer loop   e = (11), [v_c, omega_c] = [phi2, phi3]     the generated ``kinematic``
                 function: the law ``smc`` and ``fbfn`` implement (derive/control/kinematic.py)
    inner loop   z = [alpha, omega_alpha, v, omega],  z_c = [0, 0, v_c, omega_c]
                 u = sat(-K (z - z_c), tau_max),  K = lqr(A_z, B_z, Q, R)

A_z, B_z: the rows and columns for z of the derived Jacobians at v = 0, omega = 0
(``linear_matrices``: ``sbtwr.linearize``'s matrices, without python-control) with the
controller's model parameters; Q = diag(q_alpha, q_omega_alpha, q_v, q_omega), R = r_tau I;
K = R^-1 B_z^T X with X the stabilising solution of the continuous algebraic Riccati equation
(``scipy.linalg.solve_continuous_are``): what ``control.lqr`` computes without slycot, call for
call, without importing python-control (with its matplotlib and scipy.signal: 1.9 s of
start-up; tests/test_bench_baselines.py checks the two are equal, tests/test_linearize.py that
the design leaves python-control unloaded). The upright at any constant v, omega holds with
zero torque, so the command z_c needs no feedforward torque. What it deliberately lacks (it is
the baseline): no feedforward of the reference's acceleration (phi2_dot: the tilt a speed
change needs), no integral action (friction leaves a speed error that the outer loop's k1 e1
must absorb), one design point (no gain scheduling), no model of the payload or the friction.

The gains are data in ``GAINS`` (the layout of this controller, as ``controllers.json`` is
for the generated ones): the kinematic gains and tau_max of the paper's controllers, the LQR
weights, and the eight entries of K, which ``design`` computes from the weights and the model
(they cannot be set by hand).
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from typing import Any

import casadi as ca
import numpy as np

from ..core import artifacts, layout
from .linear import linear_matrices

NAME = "lqr"
#: The inner loop's states, in the order of z.
STATES = ("alpha", "omega_alpha", "v", "omega")
DIAG = ("e1", "e2", "e3", "V_kin", "phi2", "phi3", "tau_r_raw", "tau_l_raw")


def _k_names() -> tuple[str, ...]:
    return tuple(f"K_{u}_{z}" for u in layout.inputs().names for z in STATES)


def _gain(name: str, default: float, unit: str, source: str, positive: bool = True,
          derived: bool = False) -> dict[str, Any]:
    return {"name": name, "default": default, "unit": unit, "positive": positive,
            "source": source, "derived": derived}


@cache
def gain_records() -> tuple[dict[str, Any], ...]:
    """The gain layout: name, default, unit, positive, source, derived (set by ``design``)."""
    paper = {g["name"]: g for g in artifacts.load_json("controllers.json")["smc"]["gains"]}
    shared = tuple(_gain(n, paper[n]["default"], paper[n]["unit"], paper[n]["source"])
                   for n in ("k1", "k2", "k3", "tau_max"))
    bryson = "ours: Bryson's rule, 1/(acceptable value)^2"
    weights = (
        _gain("q_alpha", 400.0, "1/rad^2", bryson + ", 0.05 rad"),
        _gain("q_omega_alpha", 4.0, "s^2/rad^2", bryson + ", 0.5 rad/s"),
        _gain("q_v", 1000.0, "s^2/m^2", bryson + ", 0.03 m/s (0.1 m/s leaves the speed "
              "loop at 1.7 rad/s, slower than the kinematic loop's demands)"),
        _gain("q_omega", 100.0, "s^2/rad^2", bryson + ", 0.1 rad/s"),
        _gain("r_tau", 0.04, "1/(N m)^2", bryson + ", 5 N m per wheel"),
    )
    units = {"alpha": "N m/rad", "omega_alpha": "N m s/rad", "v": "N s", "omega": "N m s/rad"}
    k = tuple(_gain(f"K_{u}_{z}", 0.0, units[z], "LQR of the weights (design)",
                    positive=False, derived=True)
              for u in layout.inputs().names for z in STATES)
    return shared + weights + k


@cache
def spec() -> dict[str, Any]:
    """This controller's layout in the shape of a ``controllers.json`` entry."""
    ref = [{"index": i, "name": n, "unit": u} for i, (n, u) in enumerate(
        zip(layout.reference().names, layout.reference().units, strict=True))]
    gains = [{"index": i, **g} for i, g in enumerate(gain_records())]
    return {"signature": f"lqr(x[{len(layout.state())}], ref[{len(ref)}], "
                         f"p[{len(layout.parameters())}], gains[{len(gains)}]) "
                         f"-> (u[{len(layout.inputs())}], diag[{len(DIAG)}])",
            "ref": ref, "gains": gains, "diag": list(DIAG), "n_theta": 0,
            "source": "runtime/lqr.py (not generated: built from the generated kinematic and "
                      "jacobians functions)"}


def design(values: Mapping[str, float], p: np.ndarray) -> dict[str, float]:
    """K (named ``K_<input>_<state>``) of the LQR of the balance and speed/yaw subsystem of
    the derived model at rest with parameters ``p``: the continuous Riccati equation's
    stabilising X, K = R^-1 B^T X (as ``control.lqr``: the module's docstring)."""
    from scipy.linalg import solve_continuous_are

    A, B, _, _, _ = linear_matrices(0.0, 0.0, p, states=STATES)
    Q = np.diag([values[f"q_{z}"] for z in STATES])
    R = values["r_tau"] * np.eye(B.shape[1])
    X = solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ X)
    return dict(zip(_k_names(), map(float, np.asarray(K).ravel()), strict=True))


@cache
def function() -> ca.Function:
    """``lqr(x, ref, p, gains) -> (u, diag)`` as a CasADi function (the simulator inlines it
    like a generated controller); diag = [e1, e2, e3, V_kin, phi2, phi3, tau_r_raw,
    tau_l_raw] (torques before the saturation)."""
    s = layout.state()
    names = [g["name"] for g in gain_records()]
    x = ca.SX.sym("x", len(s))
    ref = ca.SX.sym("ref", len(layout.reference()))
    p = ca.SX.sym("p", len(layout.parameters()))
    g = ca.SX.sym("gains", len(names))

    def gain(n: str) -> ca.SX:
        return g[names.index(n)]

    e, V, phi, _ = artifacts.function("kinematic")(x, ref, ca.vertcat(*(gain(n) for n in (
        "k1", "k2", "k3"))))
    z = ca.vertcat(*(x[s.index(n)] for n in STATES))
    zc = ca.vertcat(0, 0, phi[0], phi[1])
    K = ca.vertcat(*(ca.horzcat(*(gain(f"K_{u}_{n}") for n in STATES))
                     for u in layout.inputs().names))
    raw = -ca.mtimes(K, z - zc)
    tau_max = gain("tau_max")
    u = ca.fmin(tau_max, ca.fmax(-tau_max, raw))
    return ca.Function(NAME, [x, ref, p, g], [u, ca.vertcat(e, V, phi, raw)],
                       ["x", "ref", "p", "gains"], ["u", "diag"])

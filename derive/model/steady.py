"""Steady tilt: the forward acceleration and wheel torques that hold the body at a constant tilt.

With omega_alpha = 0 and omega_alpha_dot = 0, the pitch row of the decoupled model (6),
0 = f21 + g21 C_theta, fixes C_theta = -f21/g21, and the forward row then gives the acceleration

    v_dot = a(alpha, omega) = f22 - g22 f21 / g21
          = R sin(alpha) (M_b c_z g + omega^2 (...)) / (2 I_wa + 2 J_m N + (M_b + 2 M_w) R^2
            + M_b R c_z cos(alpha))                      (derived, ``steady_relation``),

so a robot accelerating at a steadily holds the tilt alpha with a(alpha) = a: the relation
between forward acceleration and tilt that the reference builder's default acceleration limit
and the feasibility check (``sbtwr.scenario.feasibility``) use. Its small-angle slope at
omega = 0 is da/dalpha = M_b R c_z g / (2 I_wa + 2 J_m N + (M_b + 2 M_w) R^2 + M_b R c_z)
(4.43 m/s^2/rad
with Table I, whose J_m = 0). 2 J_m N is the rotors' cross term (the rotor spins at alpha_dot +
N w, ``derive.model.actuators``): on the model with rotors the steady relation holds it. The
yaw row gives the yaw torque for a yaw acceleration omega_dot: C_y = (omega_dot - f23)/g23,
and (3) the wheel torques.

steady(alpha[1], v[1], omega[1], omegadot[1], p[13]) -> (vdot[1], tau[2])
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..codegen.program import Arg, Out, Program
from ..functions import P, compact_model
from . import symbols as s
from .forms import T3, Model

omegadot = sp.Symbol("omegadot", real=True)
_C_theta, _C_y = sp.symbols("C_theta_ss C_y_ss", real=True)


@dataclass(frozen=True)
class SteadyRelation:
    """The steady-tilt relation, derived from (6) at omega_alpha = 0."""

    acceleration: sp.Expr  # a(alpha, omega), simplified
    slope: sp.Expr  # da/dalpha at alpha = 0, omega = 0
    C_theta: sp.Expr  # -f21/g21 at omega_alpha = 0


def steady_relation(model: Model) -> SteadyRelation:
    """a(alpha, omega), its small-angle slope and C_theta (see the module docstring)."""
    trim = {s.omega_alpha: 0}
    f21, f22 = (sp.simplify(model.f2[i].xreplace(trim)) for i in (0, 1))
    g21, g22 = model.decoupled_input[0, 0], model.decoupled_input[1, 0]
    a = sp.simplify(f22 - g22 * f21 / g21)
    if a.has(s.x, s.y, s.theta, s.v):
        raise RuntimeError(f"the steady acceleration depends on more than alpha, omega: {a}")
    slope = sp.simplify(sp.diff(a.xreplace({s.omega: 0}), s.alpha).xreplace({s.alpha: 0}))
    return SteadyRelation(a, slope, sp.simplify(-f21 / g21))


def steady_program(model: Model) -> Program:
    """The generated ``steady`` function: v_dot and the wheel torques at a constant tilt."""
    cm = compact_model(model)
    trim = {s.omega_alpha: 0}
    steps = [(sym, expr.xreplace(trim)) for sym, expr in cm.steps]
    f2 = cm.f2.xreplace(trim)
    B = cm.decoupled.xreplace(trim)
    steps += [(_C_theta, -f2[0] / B[0, 0]), (_C_y, (omegadot - f2[2]) / B[2, 1])]
    tau = T3 * sp.Matrix([_C_theta, _C_y])
    free = set().union(*(e.free_symbols for _, e in steps)) - {sym for sym, _ in steps}
    if free & {s.x, s.y, s.theta, s.omega_alpha}:
        raise RuntimeError(f"the steady state depends on the pose: {free}")
    return Program(
        "steady",
        (Arg("alpha", (s.alpha,), "tilt held constant [rad]"),
         Arg("v", (s.v,), "forward speed [m/s]"),
         Arg("omega", (s.omega,), "yaw rate [rad/s]"),
         Arg("omegadot", (omegadot,), "yaw acceleration [rad/s^2]"),
         P),
        (Out("vdot", sp.Matrix([f2[1] + B[1, 0] * _C_theta]),
             "forward acceleration that holds alpha (omega_alpha = 0) [m/s^2]"),
         Out("tau", tau, "wheel torques [tau_r, tau_l] of that state and omegadot [N m]")),
        tuple(steps),
        doc="steady tilt: v_dot and wheel torques at constant alpha, derived from (6)",
    )

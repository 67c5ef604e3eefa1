"""The sliding-mode tracking controller of Section III as one ``Program``.

smc(x[7], ref[7], p[13], gains[14]) -> (u[2], diag[12])

* ref = [x_r, y_r, theta_r, v_r, omega_r, vdot_r, omegadot_r] (reference (8) and its rates);
* gains in the order of ``derive.model.symbols.GAINS``;
* u = [tau_r, tau_l] (N m), each saturated to +-tau_max;
* diag = [e1, e2, e3, V_kin, phi2, phi3, S_alpha, S_v, S1, S_eta, C_theta, C_y] (C's before
  the torque saturation; V_kin the kinematic Lyapunov function, e3 wrapped to (-pi, pi]).

Each step names its source: (11), (12) and the kinematic law from ``derive.control.kinematic``
(the periodic law that replaces (15), derived there), (16)-(28) from ``derive.control.sliding``,
the model entries from ``derive.model`` (derived (6)), the torque split from (3) as read in
``derive.model``. Deviations from the paper, all documented where they are made: the kinematic
law (valid for either sign of v_r, continuous at e3 = +-pi, no singular point); sgn ->
sat(S/phi); 1/Delta_p regularised (s/(s^2+eps^2)); torque saturation.
"""

from __future__ import annotations

import math

import sympy as sp

from ..codegen.program import Arg, Clip, Out, Program
from ..functions import P, X, compact_model
from ..model import symbols as s
from ..model.forms import T3, Model
from . import gain_rules
from .kinematic import Kinematic, V_kin, error_definitions, kappa, paper_phi3_regularised, reg_inv
from .sliding import Sliding, sat

REF = Arg("ref", s.REF, "reference [x_r, y_r, theta_r, v_r, omega_r, vdot_r, omegadot_r]")
GAINS = Arg("gains", s.GAIN_SYMBOLS, "gains in the order of parameters.json 'gains'")
DIAG_NAMES = ("e1", "e2", "e3", "V_kin", "phi2", "phi3", "S_alpha", "S_v", "S1", "S_eta",
              "C_theta", "C_y")

tau_r_raw, tau_l_raw = sp.symbols("tau_r_raw tau_l_raw", real=True)


def model_steps(model: Model) -> list[tuple[sp.Symbol, sp.Expr]]:
    """f21, f22, f23 and (6)'s g21, g22, g23 (derived), via the compact mass-matrix solve."""
    cm = compact_model(model)
    B = cm.decoupled
    return [
        *cm.steps,
        (s.F21, cm.f2[0]),
        (s.F22, cm.f2[1]),
        (s.F23, cm.f2[2]),
        (s.G21, B[0, 0]),
        (s.G22, B[1, 0]),
        (s.G23, B[2, 1]),
    ]


_sin_e3, _cos_e3 = sp.symbols("sin_e3 cos_e3", real=True)
_theta_w, _theta_r_w = sp.symbols("theta_w theta_r_w", real=True)


_TWO_PI = sp.Float(2.0 * math.pi)
_INV_TWO_PI = sp.Float(1.0 / (2.0 * math.pi))


def wrap_angle(a: sp.Expr) -> sp.Expr:
    """a - 2 pi round(a / (2 pi)), in [-pi, pi) up to rounding: the same sine and cosine as a
    (floating constants, so every backend prints the same numbers)."""
    return a - _TWO_PI * sp.floor(a * _INV_TWO_PI + sp.Rational(1, 2))


def kinematic_steps(kin: Kinematic) -> list[tuple[sp.Symbol, sp.Expr]]:
    """(11), the implemented kinematic law and the exact rates of phi2, phi3.

    The law depends on e3 only through sin e3 and cos e3, computed once from the difference
    theta_r - theta; e3 itself (wrapped to (-pi, pi] by atan2) is a diagnostic. theta and
    theta_r enter the law only through sines and cosines (it is 2 pi-periodic in them), so they
    are wrapped to [-pi, pi) first (``wrap_angle``): the trigonometry then costs the same for
    every heading (libm's slow argument reduction is for large arguments) and keeps its
    accuracy.
    """
    e1, e2, e3 = error_definitions()
    trig = {sp.sin(s.e3): _sin_e3, sp.cos(s.e3): _cos_e3}
    wrapped = {s.theta: _theta_w, s.theta_r: _theta_r_w}

    def periodic(expr: sp.Expr) -> sp.Expr:
        out = expr.xreplace(trig)
        if out.has(s.e3):
            raise RuntimeError(f"the kinematic law uses e3 outside sin/cos: {out}")
        return out

    return [
        (_theta_w, wrap_angle(s.theta)),
        (_theta_r_w, wrap_angle(s.theta_r)),
        (s.e1, e1.xreplace(wrapped)),
        (s.e2, e2.xreplace(wrapped)),
        (_sin_e3, sp.sin(e3.xreplace(wrapped))),
        (_cos_e3, sp.cos(e3.xreplace(wrapped))),
        (s.e3, sp.atan2(_sin_e3, _cos_e3)),  # diagnostic only
        (kappa, kin.heading_gain),
        (V_kin, periodic(kin.V)),
        (s.phi2, periodic(kin.phi2)),
        (s.phi3, periodic(kin.law_phi3)),
        (s.dphi2, periodic(kin.dphi2)),
        (s.dphi3, periodic(kin.dphi3)),
    ]


def paper_kinematic_steps(kin: Kinematic, eps_e3: float = 0.05, eps_e3_floor: float = 1e-6,
                          eps_den: float = 0.01) -> list[tuple[sp.Symbol, sp.Expr]]:
    """(15) as sbtwr implemented it before the periodic law, e3 wrapped, regularisation
    constants at their former defaults; no generated controller uses it (tests measure what
    (15) does with it). Same step symbols as ``kinematic_steps``, V_kin the paper's V."""

    e1, e2, e3 = error_definitions()
    trig = {sp.sin(s.e3): _sin_e3, sp.cos(s.e3): _cos_e3}
    phi3 = paper_phi3_regularised(kin, eps_e3, eps_e3_floor, eps_den)
    z = (s.e1, s.e2, s.e3, s.v_r, s.omega_r)
    zdot = (*kin.error_rates, s.dv_r, s.domega_r)
    chain = {s.ebar3: kin.ebar3}
    dphi3 = sum((sp.diff(phi3.xreplace(chain), zi) * dzi for zi, dzi in zip(z, zdot,
                                                                            strict=True)),
                sp.Integer(0))
    dphi2 = sum((sp.diff(kin.phi2, zi) * dzi for zi, dzi in zip(z, zdot, strict=True)),
                sp.Integer(0))
    return [
        (s.e1, e1),
        (s.e2, e2),
        (_sin_e3, sp.sin(e3)),
        (_cos_e3, sp.cos(e3)),
        (s.e3, sp.atan2(_sin_e3, _cos_e3)),
        (s.ebar3, kin.ebar3),
        (V_kin, (s.e1**2 + s.e2**2 + s.ebar3**2) / 2),
        (s.phi2, kin.phi2.xreplace(trig)),
        (s.phi3, phi3.xreplace(trig)),
        (s.dphi2, dphi2.xreplace(trig)),
        (s.dphi3, dphi3.xreplace(trig)),
    ]


def surface_steps(sl: Sliding) -> list[tuple[sp.Symbol, sp.Expr]]:
    return [(s.S_alpha, sl.S_alpha), (s.S_v, sl.S_v), (s.S1, sl.S1), (s.S_eta, sl.S_eta)]


def law_steps(sl: Sliding) -> list[tuple[sp.Symbol, sp.Expr]]:
    """C_theta and C_y as solved, with sgn -> sat(S/phi) and 1/Delta_p regularised."""
    num, den = sp.fraction(sp.together(sl.C_theta))
    if sp.expand(den - sl.Delta_p) != 0:
        raise RuntimeError("C_theta's denominator is not Delta_p")
    implemented = {s.sw_1: sat(s.S1 / s.phi_s), s.sw_eta: sat(s.S_eta / s.phi_eta)}
    c_theta = num.xreplace(implemented) * reg_inv(sl.Delta_p, s.eps_delta)
    c_y = sl.C_y.xreplace(implemented)
    tau = T3 * sp.Matrix([s.C_theta, s.C_y])
    return [(s.C_theta, c_theta), (s.C_y, c_y), (tau_r_raw, tau[0]), (tau_l_raw, tau[1])]


def clip(z: sp.Expr, limit: sp.Expr) -> sp.Expr:
    return Clip(z, -limit, limit)


def controller_program(model: Model, kin: Kinematic, sl: Sliding,
                       kinematic: list[tuple[sp.Symbol, sp.Expr]] | None = None,
                       name: str = "smc") -> Program:
    """The backstepping sliding-mode controller (Section III), ready for every backend.

    ``kinematic`` replaces the kinematic steps (default ``kinematic_steps(kin)``; tests pass
    ``paper_kinematic_steps(kin)`` to measure (15))."""
    kin_steps = kinematic_steps(kin) if kinematic is None else kinematic
    steps = kin_steps + surface_steps(sl) + model_steps(model) + law_steps(sl)
    u = sp.Matrix([clip(tau_r_raw, s.tau_max), clip(tau_l_raw, s.tau_max)])
    diag = sp.Matrix([s.e1, s.e2, s.e3, V_kin, s.phi2, s.phi3, s.S_alpha, s.S_v, s.S1,
                      s.S_eta, s.C_theta, s.C_y])
    return Program(
        name,
        (X, REF, P, GAINS),
        (Out("u", u, "wheel torques [tau_r, tau_l] (N m), saturated"),
         Out("diag", diag, "[" + ", ".join(DIAG_NAMES) + "]")),
        tuple(steps),
        doc="backstepping sliding-mode tracking controller, Section III, derived",
        source="derive/control/laws.py (controller_program)",
        title="backstepping sliding-mode tracking controller (Section III)",
        relations=gain_rules.for_symbols(GAINS.symbols),
    )

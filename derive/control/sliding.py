"""Dynamic level (16)-(28): sliding surfaces and the laws for C_y and C_theta, solved.

The surfaces are defined as in the paper: S_eta = omega - phi3 (16), S_alpha = omega_alpha +
k_alpha alpha (22), S_v = v - phi2 (23), S1 = r1 S_v + r2 S_alpha (26). Their time derivatives
are taken along the derived decoupled model (6), written with the opaque entries f21, f22, f23,
g21, g22, g23 (the zero pattern of (6) is checked against ``derive.model``). The laws are then
solved from the sliding conditions

    S_eta_dot = -K_eta1 sgn(S_eta) - K_eta2 S_eta,   S1_dot = -K_s1 sgn(S1) - K_s2 S1,

for C_y and C_theta; nothing is copied from (18) or (28). The implemented laws replace sgn(S) by
sat(S / phi) with the boundary-layer width phi a gain (3.2.2.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..codegen.program import Clip
from ..model import symbols as s
from ..model.forms import Model


@dataclass(frozen=True)
class Sliding:
    """Surfaces, their rates and the solved laws (with sgn as the symbols sw_1, sw_eta)."""

    S_alpha: sp.Expr
    S_v: sp.Expr
    S1: sp.Expr
    S_eta: sp.Expr
    S_alpha_rate: sp.Expr  # (24)
    S_v_rate: sp.Expr  # (25)
    S1_rate: sp.Expr  # (27), with C_theta
    S_eta_rate: sp.Expr  # (17), with C_y
    C_theta: sp.Expr  # solved, with sw_1 = sgn(S1)
    C_y: sp.Expr  # solved, with sw_eta = sgn(S_eta)
    Delta_p: sp.Expr  # r1 g22 + r2 g21, the coefficient of C_theta in S1_dot


def sat(z: sp.Expr) -> sp.Expr:
    """Saturation: z clipped to [-1, 1]."""
    return Clip(z, -1, 1)


def check_decoupled_structure(model: Model) -> None:
    """(6): C_theta drives only pitch and forward, C_y only yaw (derived, not assumed)."""
    B = model.decoupled_input
    if B[0, 1] != 0 or B[1, 1] != 0 or B[2, 0] != 0:
        raise RuntimeError(f"derived (6) is not decoupled: {B}")


def derive_sliding(model: Model) -> Sliding:
    """Surfaces (16), (22), (23), (26) and the laws solved from the sliding conditions."""
    check_decoupled_structure(model)
    S_alpha = s.omega_alpha + s.k_alpha * s.alpha
    S_v = s.v - s.phi2
    S1 = s.r1 * s.S_v + s.r2 * s.S_alpha
    S_eta = s.omega - s.phi3
    # Rates along (5)-(6); phi2, phi3 are functions of time with rates dphi2, dphi3.
    xdot = {
        s.alpha: s.omega_alpha,
        s.omega_alpha: s.F21 + s.G21 * s.C_theta,
        s.v: s.F22 + s.G22 * s.C_theta,
        s.omega: s.F23 + s.G23 * s.C_y,
        s.phi2: s.dphi2,
        s.phi3: s.dphi3,
    }

    def rate(expr: sp.Expr) -> sp.Expr:
        return sp.expand(sum((sp.diff(expr, q) * dq for q, dq in xdot.items()), sp.Integer(0)))

    Sa_dot, Sv_dot = rate(S_alpha), rate(S_v)
    S1_dot = sp.expand(s.r1 * Sv_dot + s.r2 * Sa_dot)
    Se_dot = rate(S_eta)
    C_theta = sp.solve(sp.Eq(S1_dot, -s.K_s1 * s.sw_1 - s.K_s2 * s.S1), s.C_theta)[0]
    C_y = sp.solve(sp.Eq(Se_dot, -s.K_eta1 * s.sw_eta - s.K_eta2 * s.S_eta), s.C_y)[0]
    Delta_p = sp.expand(S1_dot).coeff(s.C_theta)
    return Sliding(
        S_alpha=S_alpha, S_v=S_v, S1=S1, S_eta=S_eta,
        S_alpha_rate=Sa_dot, S_v_rate=Sv_dot, S1_rate=S1_dot, S_eta_rate=Se_dot,
        C_theta=C_theta, C_y=C_y, Delta_p=Delta_p,
    )

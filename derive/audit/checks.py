"""Derived checks reported beside the audit: the Lyapunov identity of (15), the implemented
kinematic law (its Lyapunov rate, periodicity in e3), what (15) does with v_r < 0 and at e3 =
+-pi, and the sliding-surface (zero-dynamics) check on the derived model and on the print."""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy as sp

from ..control.kinematic import Kinematic, kappa, paper_backwards_equilibrium
from ..control.surface import zero_dynamics
from ..model import symbols as s
from ..model.forms import Model, grouping_values
from ..model.steady import steady_relation
from . import paper
from .engine import is_zero_symbolic


def _eigs(e: np.ndarray) -> str:
    return ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" if abs(z.imag) > 1e-12 else f"{z.real:.4g}"
                     for z in e)


def _gain(name: str) -> float:
    return next(gn.default for gn in s.GAINS if gn.name == name)


Section = tuple[str, str, dict[str, Any]]


def kinematic_checks(kin: Kinematic) -> list[Section]:
    """(15)'s Lyapunov identity, the implemented law's, and (15) with v_r < 0 / at e3 = +-pi."""
    return [_printed_law(kin), _implemented_law(kin), _backwards(kin)]


def _printed_law(kin: Kinematic) -> Section:
    target = -s.k1 * s.e1**2 - s.k2 * (s.e3 + s.k3 * s.e2) ** 2
    lyap_ok = is_zero_symbolic(kin.lyapunov_rate - target)
    lyap = (
        "With V = (e1^2 + e2^2 + ebar3^2)/2, ebar3 = e3 + k3 e2 and the derived (15), "
        f"V_dot - (-k1 e1^2 - k2 ebar3^2) simplifies to zero: **{'yes' if lyap_ok else 'no'}** "
        "(`derive/control/kinematic.py`). So the printed 'alpha' of (13) and (15) is k3, as the "
        "audit's wrong-symbol repairs also find. The identity holds for either sign of v_r, but "
        "V leaves e2 out of its rate and the law divides by ebar3; the controllers implement "
        "the periodic law below instead (the next two sections say why)."
    )
    return ("Lyapunov check of the kinematic law (15)", lyap, {"lyapunov_identity_holds": lyap_ok})


def _implemented_law(kin: Kinematic) -> Section:
    law_target = -s.k1 * s.e1**2 - kappa * sp.sin(s.e3) ** 2 / s.k3**2
    law_ok = is_zero_symbolic(kin.law_lyapunov_rate - law_target)
    shifted = [sp.simplify(sp.expand_trig(e.xreplace({s.e3: s.e3 + 2 * sp.pi}) - e)) == 0
               for e in (kin.phi2, kin.law_phi3, kin.dphi2, kin.dphi3)]
    dens = {str(d) for e in (kin.law_phi3, kin.dphi3)
            for d in (sp.fraction(sp.together(e))[1],) if d != 1}
    k2, k3 = _gain("k2"), _gain("k3")
    zeta = float(np.hypot(k2, k3 * 0.5) / (2 * k3 * 0.5))
    law = (
        "Implemented law (`derive/control/kinematic.py`, both controllers): with "
        "V = (e1^2 + e2^2)/2 + (1 - cos e3)/k3^2, which is 2 pi-periodic in e3,\n\n"
        "    v = phi2 = v_r cos e3 + k1 e1,   omega = phi3 = omega_r + kappa sin e3 + "
        "k3^2 v_r e2,   kappa = sqrt(k2^2 + (k3 v_r)^2)\n\n"
        "V_dot - (-k1 e1^2 - kappa sin^2(e3)/k3^2) simplifies to zero: "
        f"**{'yes' if law_ok else 'no'}**, so V_dot <= 0 for every sign of v_r, at v_r = 0 and "
        "through a cusp. phi2, phi3 and their rates are unchanged by e3 -> e3 + 2 pi: "
        f"**{'yes' if all(shifted) else 'no'}** (continuous at e3 = +-pi). Denominators of "
        f"phi3 and phi3_dot: {', '.join(sorted(dens)) or 'none'} (kappa >= k2 > 0: no singular "
        "point). Of (15) it keeps phi2 and the heading terms k2 ebar3 + k3 v_r sin e3, as "
        "kappa sin e3; the cancelling term v_r e2 sin(e3)/ebar3 becomes k3^2 v_r e2. "
        "Linearised with constant v_r: e2_ddot + kappa e2_dot + (k3 v_r)^2 e2 = 0, damping "
        f"ratio kappa/(2 k3 |v_r|) >= 1/2 ({zeta:.2f} at the paper's gains and 0.5 m/s). "
        "Equilibria of the heading: e3 = 0 and e3 = pi (unstable: e3_dot = kappa (e3 - pi) to "
        "first order). At v_r = 0 the lateral error is reduced only while omega_r != 0."
    )
    return ("The implemented kinematic law (any sign of v_r, periodic in e3)", law, {
        "lyapunov_identity_holds": law_ok,
        "periodic_in_e3": all(shifted),
        "denominators": sorted(dens),
    })


def _backwards(kin: Kinematic) -> Section:
    k2, k3 = _gain("k2"), _gain("k3")
    # (15) with v_r < 0: the e2-dynamics on its manifold ebar3 = 0 (e3 = -k3 e2, e1 = 0).
    e2_rate = kin.error_rates[1].xreplace({s.e1: 0, s.e3: -s.k3 * s.e2})
    slope0 = sp.diff(e2_rate, s.e2).xreplace({s.e2: 0})
    e2_star, e3_star = paper_backwards_equilibrium()
    slope_star = sp.diff(e2_rate, s.e2).xreplace({s.e2: e2_star})
    jump = sp.simplify(kin.phi3.xreplace({s.ebar3: kin.ebar3}).xreplace({s.e3: sp.pi})
                       - kin.phi3.xreplace({s.ebar3: kin.ebar3}).xreplace({s.e3: -sp.pi}))
    num = {s.k2: k2, s.k3: k3, s.e1: 0}
    offset = float(abs(e2_star.xreplace(num)))
    jump0 = float(jump.xreplace(num))
    backwards = (
        "On (15)'s manifold ebar3 = 0 (e3 = -k3 e2, e1 = 0) the lateral error obeys "
        f"e2_dot = {sp.sstr(e2_rate)}: slope {sp.sstr(slope0)} at e2 = 0, stable for v_r > 0 "
        "and unstable for v_r < 0, where no bounded omega can hold V_dot <= 0 (omega acts on V "
        "only through ebar3 ebar3_dot, zero on the manifold; the exact (15) cancels the growth "
        "by v_r e2 sin(e3)/ebar3, unbounded there, and the formerly implemented regularised "
        "(15) has V_dot = ... + v_r e2 sin(e3) (1 - rho ebar3^2/(ebar3^2 + q)) > 0 there, "
        "tests/test_controller.py). With e3 wrapped to (-pi, pi], ebar3 = 0 again at "
        f"(e2, e3) = ({sp.sstr(e2_star)}, {sp.sstr(e3_star)}), slope {sp.sstr(slope_star)} "
        "there: stable for v_r < 0. The robot faces against the reference at "
        f"{offset:.2f} m lateral offset (the paper's k3) and drives forwards (v = -v_r): the "
        "backwards line (a reference driven in reverse), measured in closed loop with the "
        "formerly implemented (15) by `tests/test_kinematic_law.py` (final offset pi/k3, "
        "heading error pi; the periodic law tracks the same line to under 2 cm). At e3 = +-pi "
        "(15) jumps: "
        f"phi3(pi) - phi3(-pi) = {sp.sstr(jump)} = {jump0:.3f} rad/s at e1 = 0 with the "
        "paper's k2, a step of the yaw-rate command that the yaw sliding law turns into a "
        "torque step, and heading noise at e3 = +-pi toggles it; the periodic law has no jump "
        "(measured in `tests/test_kinematic_law.py`)."
    )
    return ("What (15) does with v_r < 0 and at e3 = +-pi", backwards, {
        "manifold_e2_rate": sp.sstr(e2_rate),
        "spurious_equilibrium_e2_m": -offset,
        "spurious_equilibrium_e3_rad": float(e3_star),
        "phi3_jump_at_pi_rad_s": jump0,
    })


def steady_check(model: Model) -> tuple[str, str, dict[str, Any]]:
    """The steady relation between forward acceleration and tilt (``derive/model/steady.py``)."""
    rel = steady_relation(model)
    slope = float(rel.slope.xreplace(s.TABLE_I))
    a_fn = sp.lambdify(s.alpha, rel.acceleration.xreplace({**s.TABLE_I, s.omega: 0}), "math")
    body = (
        "Holding the tilt alpha constant (omega_alpha = 0) the pitch row of (6) fixes C_theta = "
        "-f21/g21 and the forward row the acceleration\n\n"
        f"    a(alpha, omega) = {sp.sstr(rel.acceleration)}\n\n"
        f"small-angle slope da/dalpha = {sp.sstr(rel.slope)} = {slope:.4g} m/s^2/rad with "
        f"Table I: a(0.1 rad) = {a_fn(0.1):.3f} m/s^2, a(0.2 rad) = {a_fn(0.2):.3f} m/s^2. "
        "Generated as `casadi/steady.casadi` (v_dot and the wheel torques at a constant tilt, "
        "speed, yaw rate and yaw acceleration); the reference builder's default acceleration "
        "limit and the feasibility check of `runtime/feasibility.py` use it."
    )
    return ("Steady tilt for a forward acceleration", body, {
        "slope_m_s2_per_rad": slope, "a_at_0.1_rad": a_fn(0.1), "a_at_0.2_rad": a_fn(0.2)})


def control_checks(model: Model, kin: Kinematic) -> list[tuple[str, str, dict[str, Any]]]:
    """(title, markdown body, json payload) for each check."""
    vals = {**s.TABLE_I, **{gn.symbol: gn.default for gn in s.GAINS}}
    G = grouping_values(model)
    derived = zero_dynamics(model.f2[0], model.f2[1], model.decoupled_input[0, 0],
                            model.decoupled_input[1, 0], vals)
    pf21 = sp.Add(*(it.expr for it in paper.MODEL if it.quantity.startswith("f21")))
    pf22 = sp.Add(*(it.expr for it in paper.MODEL if it.quantity.startswith("f22")))
    printed = zero_dynamics(pf21.xreplace(G), pf22.xreplace(G), paper.EQ6_PRINTED[0, 0].xreplace(G),
                            paper.EQ6_PRINTED[1, 0].xreplace(G), vals)

    def verdict(e: np.ndarray) -> str:
        return "stable" if np.all(e.real < 0) else "unstable"

    surf = (
        "Zero dynamics of the planar subsystem on S1 = r1 S_v + r2 S_alpha = 0, linearised at "
        "alpha = omega_alpha = omega = 0, with the paper's r1 = 1, r2 = 0.35, K_alpha = 2 and "
        "Table I (`derive/control/surface.py`; `runtime.surface.zero_dynamics` for any gains):\n\n"
        "| model | eigenvalues [1/s] | surface |\n|---|---|---|\n"
        f"| derived | {_eigs(derived)} | **{verdict(derived)}** |\n"
        f"| printed f2, g2 (g22 with the printed sign) | {_eigs(printed)} | "
        f"**{verdict(printed)}** |\n\n"
        "With the printed g22 (whose sign is wrong) the same gains would give a saddle: the "
        "paper's r1, r2 only work on the correct model."
    )
    return [
        *kinematic_checks(kin),
        steady_check(model),
        ("Sliding-surface check (zero dynamics on S1 = 0)", surf, {
            "derived": [[z.real, z.imag] for z in derived],
            "printed": [[z.real, z.imag] for z in printed],
            "derived_stable": bool(np.all(derived.real < 0)),
            "printed_stable": bool(np.all(printed.real < 0)),
        }),
    ]


def adaptive_checks(model: Model, sl) -> list[tuple[str, str, dict[str, Any]]]:
    """The signs (40)-(42) and (56) assume: Delta_p < 0, Delta_y > 0, on the derived model."""
    vals = {**s.TABLE_I, **{gn.symbol: gn.default for gn in s.GAINS}}
    B = model.decoupled_input
    dp = sl.Delta_p.xreplace({s.G21: B[0, 0], s.G22: B[1, 0]})
    f_dp = sp.lambdify(s.alpha, dp.xreplace({k: sp.Float(v) for k, v in vals.items()}), "numpy")
    f_dy = sp.lambdify(s.alpha, B[2, 1].xreplace({k: sp.Float(v) for k, v in vals.items()}),
                       "numpy")
    alphas = np.linspace(-np.pi, np.pi, 2001)
    dps, dys = f_dp(alphas), f_dy(alphas)
    neg = alphas[dps < 0]
    bound = min(abs(neg.min()), neg.max())
    upright = float(f_dp(0.0))
    body = (
        "On the derived model with Table I and r1 = 1, r2 = 0.35: Delta_p = r1 g22 + r2 g21 = "
        f"{upright:.4g} 1/(kg m^2) upright, negative for |alpha| < {bound:.3f}"
        f" rad (it changes sign only when the robot lies nearly flat), so the sign (40)-(42) "
        f"assume holds wherever the robot can balance. Delta_y = R b / G_alpha lies in "
        f"[{dys.min():.4g}, {dys.max():.4g}] > 0 for every alpha, as (56) says. The implemented "
        "update laws carry Delta itself and need neither sign (`derive/control/fbfn.py`)."
    )
    return [("Signs of Delta_p and Delta_y", body, {
        "delta_p_upright": upright,
        "delta_p_negative_for_abs_alpha_below": float(bound),
        "delta_y_min": float(dys.min()), "delta_y_max": float(dys.max()),
    })]

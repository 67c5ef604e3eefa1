"""Kinematic level (7)-(15): tracking errors, their dynamics, the virtual controls.

Everything is derived from the definitions:

* errors (11): e = Rot(theta)^T-like rotation of the posture error (7) into the robot's frame;
* error dynamics (12): the time derivative of (11) along the kinematics (5) of the robot and (8)
  of the reference, rewritten in e1, e2, e3;
* the paper's design, audited against the print: ebar3 (13) = e3 + k3 e2, its derivative (14),
  and the virtual controls (15) solved from V = (e1^2 + e2^2 + ebar3^2)/2, the e1-part of V_dot
  set to -k1 e1^2 and the rest to -k2 ebar3^2 (``lyapunov_rate`` confirms V_dot = -k1 e1^2 -
  k2 ebar3^2 symbolically);
* the implemented law (``derive_kinematic().law_*``), derived the same way from a Lyapunov
  function that is 2 pi-periodic in e3, and its exact time derivatives by the chain rule.

Why the implemented law is not (15). (15) holds V_dot = -k1 e1^2 - k2 ebar3^2 for either sign
of v_r, but only through the term v_r e2 sin(e3)/ebar3, which is unbounded where ebar3 -> 0
with e2 sin e3 != 0, and V leaves e2 out of its rate. On the manifold ebar3 = 0 (e3 = -k3 e2)
the lateral error obeys e2_dot = -v_r sin(k3 e2): it converges for v_r > 0 and diverges at the
rate k3 |v_r| for v_r < 0, and no bounded omega can hold V_dot <= 0 there (omega acts on V only
through ebar3 ebar3_dot, which vanishes on the manifold). With e3 wrapped to (-pi, pi], ebar3 = 0
again at e3 = pi, e2 = -pi/k3 (4.19 m with the paper's k3), where the robot faces against the
reference and drives forwards: a stable equilibrium for v_r < 0, and where the backwards line of
issue #12 ends (``paper_backwards_equilibrium``). ebar3 = e3 + k3 e2 is not periodic in e3, so
(15) also jumps at e3 = +-pi (phi3 by 2 pi k2 / (1 + k3 e1)). Any law whose Lyapunov term
mixes e2 into the heading variable with a fixed sign has the first defect, and any mixing with
the sign of v_r needs d sgn(v_r)/dt, which brings the reference's jerk into phi3_dot (the
reference carries v_r_dot, omega_r_dot only).

The implemented law. With the heading part of V periodic and no mixing,

    V = (e1^2 + e2^2)/2 + (1 - cos e3)/k3^2        (= (e1^2 + e2^2 + (2 sin(e3/2)/k3)^2)/2),

the same design (the e1-part of V_dot set to -k1 e1^2, the rest to -kappa sin^2(e3)/k3^2)
solves to

    v = phi2     = v_r cos e3 + k1 e1                              ((15) unchanged)
    omega = phi3 = omega_r + kappa(v_r) sin e3 + k3^2 v_r e2,  kappa = sqrt(k2^2 + (k3 v_r)^2),

with V_dot = -k1 e1^2 - kappa sin^2(e3)/k3^2 <= 0 identically, for every sign of v_r, at v_r =
0 and through a cusp (``law_lyapunov_rate``, checked symbolically). It has no singular point
(neither 1/ebar3 nor 1/(1 + k3 e1)), depends on e3 only through sin e3 and cos e3 (continuous
and 2 pi-periodic: no jump at e3 = +-pi), and its lateral term k3^2 v_r e2 changes sign with v_r
by itself. Of (15) it keeps phi2 and the two heading terms k2 ebar3 + k3 v_r sin e3, as
kappa sin e3 with kappa the smooth combination sqrt(k2^2 + (k3 v_r)^2) of their gains (k2 at
rest, k3 |v_r| at speed; |v_r| because the heading term must damp for either sign); ebar3 ->
sin e3 removes the mixing; the cancelling term v_r e2 sin(e3)/ebar3 becomes k3^2 v_r e2, the
one that cancels v_r e2 sin e3 in V_dot. Linearised at zero error with constant v_r, e2 and e3
obey e2_ddot + kappa e2_dot + (k3 v_r)^2 e2 = 0: a damping ratio kappa / (2 k3 |v_r|) >= 1/2
at any speed (0.64 at the paper's gains and 0.5 m/s). No law that equals (15) for v_r > 0 can
be continuous at e3 = +-pi (ebar3 = e3 + k3 e2 is not periodic), so "reduces to (15)" holds
for these terms only.

Convergence (references with bounded v_r, omega_r and rates). V is non-increasing, so e1, e2 and
the heading stay bounded; by Barbalat e1 -> 0 and sin e3 -> 0. The equilibria of the heading are
e3 = 0 and e3 = pi (a continuous periodic law must have two); e3 = pi is unstable (there e3_dot
= +kappa (e3 - pi) to first order). Then omega - omega_r -> 0 gives v_r e2 -> 0: e2 -> 0
wherever the reference keeps moving. At v_r = 0: with omega_r != 0 (turning in place) e1_dot =
omega e2 - k1 e1 rotates the position error through e1, which is damped, so e1, e2 -> 0 as well;
with v_r = omega_r = 0 (standing) a lateral offset e2 cannot be reduced by any smooth time-
invariant feedback (Brockett's condition fails for the unicycle); the law then holds e2 where it
is (omega = kappa sin e3 only, v = k1 e1).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..model import symbols as s

# Time-dependent stand-ins used only to differentiate (11).
_t = sp.Symbol("t")

#: The kinematic Lyapunov function of the implemented law, reported in the diagnostics [m^2].
V_kin = sp.Symbol("V_kin", real=True)
#: The heading gain kappa(v_r) of the implemented law [1/s].
kappa = sp.Symbol("kappa", positive=True)


@dataclass(frozen=True)
class Kinematic:
    """Derived kinematic-level expressions (all in plain symbols of ``derive.model.symbols``)."""

    errors: tuple[sp.Expr, sp.Expr, sp.Expr]  # (11): e1, e2, e3 of state and reference
    error_rates: tuple[sp.Expr, sp.Expr, sp.Expr]  # (12) in e1, e2, e3, v, omega, v_r, omega_r
    # The paper's design (13)-(15), audited against the print.
    ebar3: sp.Expr  # (13) in e2, e3
    ebar3_rate: sp.Expr  # (14)
    phi2: sp.Expr  # (15) v law (also the implemented one)
    phi3: sp.Expr  # (15) omega law, exact
    lyapunov_rate: sp.Expr  # V_dot under the exact (15), simplified
    # The implemented law (see the module docstring).
    heading_gain: sp.Expr  # kappa(v_r) = sqrt(k2^2 + (k3 v_r)^2)
    V: sp.Expr  # (e1^2 + e2^2)/2 + (1 - cos e3)/k3^2
    law_phi3: sp.Expr  # omega_r + kappa sin e3 + k3^2 v_r e2, with the symbol kappa
    law_lyapunov_rate: sp.Expr  # V_dot under (phi2, law_phi3), simplified
    dphi2: sp.Expr  # d phi2 / dt
    dphi3: sp.Expr  # d law_phi3 / dt (kappa's rate included), with the symbol kappa


def error_definitions() -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """(11): [e1; e2; e3] = [[cos, sin, 0], [-sin, cos, 0], [0, 0, 1]] [x~; y~; theta~]."""
    xt, yt, tht = s.x_r - s.x, s.y_r - s.y, s.theta_r - s.theta
    rot = sp.Matrix([[sp.cos(s.theta), sp.sin(s.theta), 0],
                     [-sp.sin(s.theta), sp.cos(s.theta), 0],
                     [0, 0, 1]])
    e = rot * sp.Matrix([xt, yt, tht])
    return e[0], e[1], e[2]


def derive_error_rates() -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """(12) derived: d/dt of (11) along (5) and (8), rewritten in e1, e2, e3."""
    fx, fy, fth = (sp.Function(n)(_t) for n in ("X", "Y", "TH"))
    rx, ry, rth = (sp.Function(n)(_t) for n in ("XR", "YR", "THR"))
    timed = {s.x: fx, s.y: fy, s.theta: fth, s.x_r: rx, s.y_r: ry, s.theta_r: rth}
    rates = {
        fx.diff(_t): s.v * sp.cos(fth), fy.diff(_t): s.v * sp.sin(fth), fth.diff(_t): s.omega,
        rx.diff(_t): s.v_r * sp.cos(rth), ry.diff(_t): s.v_r * sp.sin(rth),
        rth.diff(_t): s.omega_r,
    }
    untimed = {v: k for k, v in timed.items()}
    out = []
    for e in error_definitions():
        de = e.xreplace(timed).diff(_t).xreplace(rates).xreplace(untimed)
        # Back to error coordinates: x~ = cos e1 - sin e2, y~ = sin e1 + cos e2, theta_r = theta+e3.
        back = {
            s.x_r: s.x + sp.cos(s.theta) * s.e1 - sp.sin(s.theta) * s.e2,
            s.y_r: s.y + sp.sin(s.theta) * s.e1 + sp.cos(s.theta) * s.e2,
            s.theta_r: s.theta + s.e3,
        }
        de = sp.expand(sp.expand_trig(de.xreplace(back)))
        out.append(sp.expand(sp.trigsimp(de)))
    return out[0], out[1], out[2]


def reg_inv(den: sp.Expr, eps: sp.Expr) -> sp.Expr:
    """Regularised reciprocal d / (d^2 + eps^2): finite, |.| <= 1/(2 eps), ~1/d for |d| >> eps."""
    return den / (den**2 + eps**2)


def _solve_phi2(V_dot_pos: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """v from the e1-part of V_dot: -e1 v + e1 v_r cos e3 = -k1 e1^2; returns (phi2, e1-part)."""
    if sp.expand(V_dot_pos).coeff(s.omega) != 0:
        raise RuntimeError("omega does not cancel from the position part of V_dot")
    e1_part = sp.expand(V_dot_pos).coeff(s.e1, 1) * s.e1
    return sp.solve(sp.Eq(e1_part, -s.k1 * s.e1**2), s.v)[0], e1_part


def derive_kinematic() -> Kinematic:
    """The kinematic level, derived (see the module docstring)."""
    de1, de2, de3 = derive_error_rates()
    V_dot_pos = s.e1 * de1 + s.e2 * de2  # position part of V_dot, linear in v (omega cancels)
    phi2, e1_part = _solve_phi2(V_dot_pos)

    # The paper's design (13)-(15).
    ebar3 = s.e3 + s.k3 * s.e2
    debar3 = sp.expand(de3 + s.k3 * de2)
    rest = sp.expand(V_dot_pos - e1_part) + s.ebar3 * debar3
    phi3 = sp.solve(sp.Eq(rest, -s.k2 * s.ebar3**2), s.omega)[0]
    phi3 = sp.collect(sp.expand(phi3 * (1 + s.k3 * s.e1)), [s.v_r, s.ebar3]) / (1 + s.k3 * s.e1)
    V_dot_v = (s.e1 * de1 + s.e2 * de2 + s.ebar3 * debar3).xreplace({s.v: phi2})
    V_dot = sp.simplify(V_dot_v.xreplace({s.omega: phi3}).xreplace({s.ebar3: ebar3}))

    # The implemented law: V periodic in e3, the rest of V_dot set to -kappa sin^2(e3)/k3^2.
    V = (s.e1**2 + s.e2**2) / 2 + (1 - sp.cos(s.e3)) / s.k3**2
    V_rate = sum((sp.diff(V, e) * de for e, de in zip((s.e1, s.e2, s.e3), (de1, de2, de3),
                                                       strict=True)), sp.Integer(0))
    rest = sp.expand(V_rate - e1_part)
    law_phi3 = sp.expand(sp.solve(sp.Eq(rest, -kappa * sp.sin(s.e3)**2 / s.k3**2),
                                  s.omega)[0])
    law_V_dot = sp.simplify(sp.expand(V_rate.xreplace({s.v: phi2, s.omega: law_phi3})))
    heading_gain = sp.sqrt(s.k2**2 + (s.k3 * s.v_r) ** 2)

    z = (s.e1, s.e2, s.e3, s.v_r, s.omega_r)
    zdot = (de1, de2, de3, s.dv_r, s.domega_r)
    dkappa = s.k3**2 * s.v_r * s.dv_r / kappa  # d kappa/dt, in kappa
    if sp.simplify(dkappa.xreplace({kappa: heading_gain})
                   - sp.diff(heading_gain, s.v_r) * s.dv_r) != 0:
        raise RuntimeError("d kappa/dt is not k3^2 v_r v_r_dot / kappa")

    def rate(expr: sp.Expr) -> sp.Expr:
        out = sum((sp.diff(expr, zi) * dzi for zi, dzi in zip(z, zdot, strict=True)),
                  sp.Integer(0))
        return out + sp.diff(expr, kappa) * dkappa

    return Kinematic(
        errors=error_definitions(),
        error_rates=(de1, de2, de3),
        ebar3=ebar3,
        ebar3_rate=debar3,
        phi2=phi2,
        phi3=phi3,
        lyapunov_rate=V_dot,
        heading_gain=heading_gain,
        V=V,
        law_phi3=law_phi3,
        law_lyapunov_rate=law_V_dot,
        dphi2=rate(phi2),
        dphi3=rate(law_phi3),
    )


def paper_phi3_regularised(kin: Kinematic, eps_e3: sp.Expr, eps_e3_floor: sp.Expr,
                           eps_den: sp.Expr) -> sp.Expr:
    """(15)'s omega law as sbtwr implemented it before the periodic law (kept to measure what
    (15) does; no controller uses it): 1/ebar3 -> ebar3/(ebar3^2 + (eps_e3 e2)^2 +
    eps_e3_floor^2) and 1/(1 + k3 e1) -> d/(d^2 + eps_den^2)."""
    num3 = sp.expand(kin.phi3 * (1 + s.k3 * s.e1))
    eps = sp.sqrt((eps_e3 * s.e2) ** 2 + eps_e3_floor**2)
    num = num3.xreplace({1 / s.ebar3: reg_inv(s.ebar3, eps)})
    if num.has(1 / s.ebar3) or any(
        p.base == s.ebar3 and p.exp.is_negative for p in num.atoms(sp.Pow)
    ):
        raise RuntimeError("1/ebar3 left unregularised in phi3")
    return num * reg_inv(1 + s.k3 * s.e1, eps_den)


def paper_lyapunov_rate_regularised(kin: Kinematic, phi3_reg: sp.Expr) -> sp.Expr:
    """V_dot of (15)'s V = (e1^2 + e2^2 + ebar3^2)/2 under phi2 and a regularised phi3."""
    de1, de2, _ = kin.error_rates
    V_dot = s.e1 * de1 + s.e2 * de2 + s.ebar3 * kin.ebar3_rate
    return V_dot.xreplace({s.v: kin.phi2}).xreplace({s.omega: phi3_reg})


def paper_backwards_equilibrium() -> tuple[sp.Expr, sp.Expr]:
    """(e2, e3) of the spurious equilibrium of (15) with e3 wrapped to (-pi, pi]: ebar3 = 0 at
    e3 = pi, so e2 = -pi/k3; e1 = 0 there (phi2 = -v_r, the robot keeps pace facing back)."""
    e2_star = sp.solve(sp.Eq(sp.pi + s.k3 * s.e2, 0), s.e2)[0]
    return e2_star, sp.pi

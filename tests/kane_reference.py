"""An independent derivation of the same three bodies with Kane's method (for the tests only).

Generalised speeds u1 = alpha_dot, u2 = v (forward), u3 = theta_dot, with three dependent speeds
(lateral axle speed, both wheel spin rates) removed by the rolling constraints written in u.
Built from scratch here (its own frames and points) so that a slip in ``derive.model.mechanics`` is
not shared.
"""

from __future__ import annotations

import sympy as sp
from sbtwr.derive.model import symbols as s
from sympy.physics import mechanics as me


def derive_kane() -> tuple[sp.Matrix, sp.Matrix]:
    """(mass, forcing) of all six speeds' equations, in plain symbols.

    The first three rows are Kane's dynamical equations for [omega_alpha, v, omega]; the last
    three are the time derivatives of the rolling constraints. The unknowns are the six speed
    derivatives [omega_alpha_dot, v_dot, omega_dot, lateral_dot, phi_r_ddot, phi_l_ddot]; the
    dependent speeds have been replaced by their constraint values.
    """
    x, y, th, al, pr, pl = me.dynamicsymbols("kx ky kth kal kpr kpl")
    u1, u2, u3, u4, u5, u6 = me.dynamicsymbols("ku1:7")
    N = me.ReferenceFrame("kN")
    H = me.ReferenceFrame("kH")  # heading
    H.orient_axis(N, N.z, th)
    Bf = me.ReferenceFrame("kB")
    Bf.orient_axis(H, H.y, al)
    Wr = me.ReferenceFrame("kWr")
    Wr.orient_axis(H, H.y, pr)
    Wl = me.ReferenceFrame("kWl")
    Wl.orient_axis(H, H.y, pl)
    H.set_ang_vel(N, u3 * N.z)
    Bf.set_ang_vel(H, u1 * H.y)
    Wr.set_ang_vel(H, u5 * H.y)
    Wl.set_ang_vel(H, u6 * H.y)

    O = me.Point("kO")
    O.set_vel(N, 0)
    P = O.locatenew("kP", x * N.x + y * N.y + s.R * N.z)
    P.set_vel(N, u2 * H.x + u4 * H.y)
    G = P.locatenew("kG", s.cz * Bf.z)
    G.v2pt_theory(P, N, Bf)
    Cr = P.locatenew("kCr", -s.b * H.y)
    Cr.v2pt_theory(P, N, H)
    Cl = P.locatenew("kCl", s.b * H.y)
    Cl.v2pt_theory(P, N, H)
    contact_r = Cr.locatenew("kKr", -s.R * N.z)
    contact_r.v2pt_theory(Cr, N, Wr)
    contact_l = Cl.locatenew("kKl", -s.R * N.z)
    contact_l.v2pt_theory(Cl, N, Wl)

    kd = [
        al.diff() - u1,
        x.diff() - (u2 * sp.cos(th) - u4 * sp.sin(th)),
        y.diff() - (u2 * sp.sin(th) + u4 * sp.cos(th)),
        th.diff() - u3,
        pr.diff() - u5,
        pl.diff() - u6,
    ]
    vc = [
        contact_r.vel(N).dot(H.x),
        contact_l.vel(N).dot(H.x),
        contact_r.vel(N).dot(H.y),
    ]
    body = me.RigidBody("kbody", G, Bf, s.Mb, (me.inertia(Bf, s.Ixx, s.Iyy, s.Izz), G))
    wr = me.RigidBody("kwr", Cr, Wr, s.Mw, (me.inertia(Wr, s.Iwd, s.Iwa, s.Iwd), Cr))
    wl = me.RigidBody("kwl", Cl, Wl, s.Mw, (me.inertia(Wl, s.Iwd, s.Iwa, s.Iwd), Cl))
    loads = [
        (G, -s.Mb * s.g * N.z),
        (Cr, -s.Mw * s.g * N.z),
        (Cl, -s.Mw * s.g * N.z),
        (Wr, s.tau_r * H.y),
        (Wl, s.tau_l * H.y),
        (Bf, -(s.tau_r + s.tau_l) * H.y),
    ]
    km = me.KanesMethod(
        N,
        q_ind=[x, y, th, al, pr, pl],
        u_ind=[u1, u2, u3],
        u_dependent=[u4, u5, u6],
        kd_eqs=kd,
        velocity_constraints=vc,
    )
    km.kanes_equations([body, wr, wl], loads)
    dependent = sp.solve(vc, [u4, u5, u6], dict=True)[0]
    plain = {al: s.alpha, th: s.theta, u1: s.omega_alpha, u2: s.v, u3: s.omega,
             pr: sp.Symbol("phi_r"), pl: sp.Symbol("phi_l")}
    mass = km.mass_matrix.xreplace(dependent).xreplace(plain)
    forcing = km.forcing.xreplace(dependent).xreplace(plain)
    return mass, forcing

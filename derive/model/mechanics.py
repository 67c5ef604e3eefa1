"""Lagrange's equations of the robot with its rolling constraints, from first principles.

Three rigid bodies (see ``derive.model.symbols`` for the axes and signs): the pendulum body (mass
Mb,
central inertia diag(Ixx, Iyy, Izz) in its own frame, centre of mass c_z above the axle
midpoint) and two wheels (mass Mw, inertia Iwa about the axle and Iwd about a diameter) at -b
(right) and +b (left) along the axle. Each wheel rolls without slipping: its contact point has
zero velocity, longitudinally (one constraint per wheel) and laterally (the same constraint for
both wheels), so the six coordinates q = [x, y, theta, alpha, phi_r, phi_l] carry three
nonholonomic constraints and three independent speeds nu = [omega_alpha, v, omega].

``LagrangesMethod`` forms M(q) q_ddot = F(q, q_dot, tau) + A(q)^T lambda with the constraint
multipliers lambda. The multipliers are eliminated exactly by projecting on the constraints'
null space: with q_dot = S(q) nu (A S = 0), S^T A^T = 0, so

    (S^T M S) nu_dot = S^T (F - M S_dot nu),

a 3x3 system (block diagonal: pitch/forward 2x2, yaw 1x1). S is solved from the constraints and
the definitions of nu, not written down by hand.

With ``rotors`` (``derive.model.actuators``), two more bodies join the Lagrangian: each motor's
rotor,
on a frame fixed to the body turned by N (phi - alpha) about a_y (the gearbox makes it spin at N
times its wheel's rate relative to the body), with spin inertia J_m and no mass of its own (its
mass and transverse inertia are the body's). The electromagnetic torques tau_mr, tau_ml act on
the rotors with the reaction on the body; tau_r, tau_l still act between wheel and body (the
gearbox friction). Without ``rotors`` nothing changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp
from sympy.physics import mechanics as me

from . import symbols as s


@dataclass(frozen=True)
class Kinematics:
    """The frames, points and coordinates of the derivation, for what else is derived from it
    (``derive.model.sensor_models``). Expressions in them are functions of time
    (``dynamicsymbols``);
    ``plainify`` turns them into the plain symbols of ``derive.model.symbols``.

    N world, A heading (yawed by theta), B body (A pitched by alpha about a_y), WR/WL wheels;
    P the axle midpoint (velocity set in N); q = [x, y, theta, alpha, phi_r, phi_l]; nu =
    [omega_alpha, v, omega] as functions of time; qd_of_nu, qdd_of_nu: q_dot and q_ddot in nu
    and nu_dot (rolling constraints solved); nu_dot_plain: plain symbols for nu_dot.
    """

    N: me.ReferenceFrame
    A: me.ReferenceFrame
    B: me.ReferenceFrame
    WR: me.ReferenceFrame
    WL: me.ReferenceFrame
    P: me.Point
    q: tuple[sp.Expr, ...]
    nu: tuple[sp.Expr, ...]
    qd_of_nu: sp.Matrix
    qdd_of_nu: sp.Matrix
    nu_dot_plain: tuple[sp.Symbol, sp.Symbol, sp.Symbol]

    def plainify(self, expr: sp.Expr) -> sp.Expr:
        """``expr`` in plain symbols: q_ddot, q_dot through the constraints, then nu_dot ->
        ``nu_dot_plain``, nu and q -> the state symbols (phi_r, phi_l -> ``s.phi_r``, ...)."""
        t = me.dynamicsymbols._t
        qd = [qi.diff(t) for qi in self.q]
        qdd = [qi.diff(t, 2) for qi in self.q]
        expr = expr.xreplace(dict(zip(qdd, self.qdd_of_nu, strict=True)))
        expr = expr.xreplace(dict(zip(qd, self.qd_of_nu, strict=True)))
        nud = [n.diff(t) for n in self.nu]
        expr = expr.xreplace(dict(zip(nud, self.nu_dot_plain, strict=True)))
        plain = dict(zip(self.q, (s.x, s.y, s.theta, s.alpha, s.phi_r, s.phi_l), strict=True))
        plain.update(zip(self.nu, (s.omega_alpha, s.v, s.omega), strict=True))
        return expr.xreplace(plain)


@dataclass(frozen=True)
class Mechanics:
    """Reduced equations of motion ``mass * nu_dot = forcing`` in plain (time-free) symbols.

    mass: 3x3 in (alpha, parameters); forcing: 3x1 in (alpha, nu, tau_r, tau_l, parameters);
    speeds: (x_dot, y_dot, theta_dot, alpha_dot, phi_r_dot, phi_l_dot) in terms of nu;
    kinetic, potential: energies [J]; potential is measured from the ground;
    kinematics: the frames and points behind it (``derive.model.sensor_models`` uses them).
    """

    mass: sp.Matrix
    forcing: sp.Matrix
    speeds: sp.Matrix
    kinetic: sp.Expr
    potential: sp.Expr
    wheel_rates_relative: tuple[sp.Expr, sp.Expr]
    rotor_kinetic: sp.Expr = sp.S.Zero  # the rotors' share of ``kinetic`` (0 without them)
    rotor_rates: tuple[sp.Expr, ...] = ()  # each rotor's angular velocity about a_y [rad/s]
    kinematics: Kinematics | None = None


@dataclass(frozen=True)
class Rotors:
    """The motors' rotors as bodies (``derive.model.actuators``): spin inertia and gear ratio, both
    wheels alike, and the electromagnetic torque symbol on each rotor (right, left)."""

    inertia: sp.Symbol
    gear_ratio: sp.Symbol
    torques: tuple[sp.Symbol, sp.Symbol]


def _tidy(expr: sp.Expr) -> sp.Expr:
    # Entries are small; a per-entry trigsimp keeps them readable without a global simplify.
    return sp.trigsimp(sp.expand(expr))


def derive_lagrange(rotors: Rotors | None = None,
                    radii: tuple[sp.Expr, sp.Expr] | None = None) -> Mechanics:
    """Derive the reduced dynamics with ``LagrangesMethod`` and nonholonomic multipliers.

    ``rotors``: add the motors' rotors as bodies (see the module docstring); None (default): the
    three bodies of the paper's model, the torque-input model. ``radii``: the rolling radii
    (right, left) of unequal wheels (``derive.model.wheels``); None: both R.
    """
    return _derive(rotors, with_bodies=True, radii=radii)


def derive_rotors(rotors: Rotors, radii: tuple[sp.Expr, sp.Expr] | None = None) -> Mechanics:
    """The rotors' share alone: their Lagrangian and torques on the same frames, coordinates and
    constraints, reduced the same way. Lagrange's equations and the projection are linear in the
    Lagrangian and the forces, so ``derive_lagrange()`` plus this is ``derive_lagrange(rotors)``
    (tests/test_actuators.py checks it) at a fraction of the cost: mass and forcing are the
    rotors' terms only, kinetic their energy, potential 0; speeds as ``derive_lagrange``.
    ``radii`` as ``derive_lagrange``.
    """
    return _derive(rotors, with_bodies=False, radii=radii)


def _derive(rotors: Rotors | None, with_bodies: bool,
            radii: tuple[sp.Expr, sp.Expr] | None = None) -> Mechanics:
    q = me.dynamicsymbols("x y theta alpha phi_r phi_l")
    qx, qy, qth, qal, qpr, qpl = q
    nu_t = me.dynamicsymbols("omega_alpha v omega")

    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", [qth, N.z])
    B = A.orientnew("B", "Axis", [qal, A.y])
    WR = A.orientnew("WR", "Axis", [qpr, A.y])
    WL = A.orientnew("WL", "Axis", [qpl, A.y])

    O = me.Point("O")
    O.set_vel(N, 0)
    P = O.locatenew("P", qx * N.x + qy * N.y + s.R * N.z)
    P.set_vel(N, P.pos_from(O).dt(N))
    G = P.locatenew("G", s.cz * B.z)
    G.v2pt_theory(P, N, B)
    CR = P.locatenew("CR", -s.b * A.y)
    CR.v2pt_theory(P, N, A)
    CL = P.locatenew("CL", s.b * A.y)
    CL.v2pt_theory(P, N, A)

    body = me.RigidBody("body", G, B, s.Mb, (me.inertia(B, s.Ixx, s.Iyy, s.Izz), G))
    wheel_r = me.RigidBody("wheel_r", CR, WR, s.Mw, (me.inertia(WR, s.Iwd, s.Iwa, s.Iwd), CR))
    wheel_l = me.RigidBody("wheel_l", CL, WL, s.Mw, (me.inertia(WL, s.Iwd, s.Iwa, s.Iwd), CL))
    bodies = [body, wheel_r, wheel_l] if with_bodies else []
    rotor_bodies = []
    if rotors is not None:
        # Rotor frames fixed to the body, turned by N (phi - alpha): relative to the body each
        # spins N times as fast as its wheel; absolute spin about a_y alpha_dot + N (phi_dot -
        # alpha_dot), plus the body's yaw rate about a_z. Massless: the mass is the body's.
        ratio = rotors.gear_ratio
        RR = B.orientnew("RR", "Axis", [ratio * (qpr - qal), B.y])
        RL = B.orientnew("RL", "Axis", [ratio * (qpl - qal), B.y])
        rotor_bodies = [
            me.RigidBody(name, P, frame, sp.Integer(0),
                         (me.inertia(frame, 0, rotors.inertia, 0), P))
            for name, frame in (("rotor_r", RR), ("rotor_l", RL))
        ]
    body.potential_energy = s.Mb * s.g * G.pos_from(O).dot(N.z)
    wheel_r.potential_energy = s.Mw * s.g * CR.pos_from(O).dot(N.z)
    wheel_l.potential_energy = s.Mw * s.g * CL.pos_from(O).dot(N.z)

    def contact_velocity(centre: me.Point, wheel: me.ReferenceFrame, r: sp.Expr) -> me.Vector:
        return centre.vel(N) + wheel.ang_vel_in(N).cross(-r * N.z)

    # Unequal wheels (derive.model.wheels): each wheel rolls on its own effective radius; the
    # axle stays horizontal at the height R of the bodies' positions (its roll, (R_l - R_r) /
    # (2 b), about 1e-3 rad for wheels 0.5 % apart, is neglected).
    r_r, r_l = radii if radii is not None else (s.R, s.R)
    v_cr, v_cl = contact_velocity(CR, WR, r_r), contact_velocity(CL, WL, r_l)
    constraints = [v_cr.dot(A.x), v_cl.dot(A.x), v_cr.dot(A.y)]
    lateral_left = v_cl.dot(A.y)

    # Each motor acts between the body and its wheel: tau on the wheel, -tau on the body.
    forces = [
        (WR, s.tau_r * A.y),
        (WL, s.tau_l * A.y),
        (B, -(s.tau_r + s.tau_l) * A.y),
    ] if with_bodies else []
    if rotors is not None:
        # The motors' electromagnetic torques act on the rotors, the reaction on the body (the
        # stator); the gearbox passes them to the wheels through the constraint of the frames.
        t_mr, t_ml = rotors.torques
        forces += [(rotor_bodies[0].frame, t_mr * B.y), (rotor_bodies[1].frame, t_ml * B.y),
                   (B, -(t_mr + t_ml) * B.y)]
    lm = me.LagrangesMethod(
        me.Lagrangian(N, *bodies, *rotor_bodies),
        q,
        nonhol_coneqs=constraints,
        forcelist=forces,
        frame=N,
    )
    lm.form_lagranges_equations()
    return _reduce(lm, (N, A, B, WR, WL, P), q, nu_t, constraints, lateral_left, bodies,
                   rotor_bodies, rotors)


def _reduce(lm: me.LagrangesMethod, frames: tuple, q: list, nu_t: list,
            constraints: list, lateral_left: sp.Expr, bodies: list, rotor_bodies: list,
            rotors: Rotors | None) -> Mechanics:
    """Lagrange's equations with multipliers reduced to the 3 speeds nu: the rolling
    constraints solved for q_dot(nu), the null-space projection S^T eliminating the
    multipliers (checked), and every expression in the plain state symbols."""
    N, A, B, WR, WL, P = frames
    t = me.dynamicsymbols._t
    qx, qy, qth, qal, _, _ = q
    n = len(q)
    mass_q = lm.mass_matrix[:, :n]
    mass_lambda = lm.mass_matrix[:, n:]

    qd = sp.Matrix([qi.diff(t) for qi in q])
    # nu is defined by omega_alpha = alpha_dot, omega = theta_dot and v = forward axle speed.
    definitions = [
        qal.diff(t) - nu_t[0],
        qx.diff(t) * sp.cos(qth) + qy.diff(t) * sp.sin(qth) - nu_t[1],
        qth.diff(t) - nu_t[2],
    ]
    solution = sp.solve(constraints + definitions, list(qd), dict=True)
    if len(solution) != 1:
        raise RuntimeError("rolling constraints do not determine q_dot from nu uniquely")
    qd_of_nu = sp.Matrix([sp.simplify(solution[0][qi]) for qi in qd])
    nu_vec = sp.Matrix(nu_t)
    S = qd_of_nu.jacobian(nu_vec)
    A_c = sp.Matrix(constraints).jacobian(qd)
    if sp.simplify(A_c * S) != sp.zeros(3, 3):
        raise RuntimeError("null-space basis S does not satisfy the constraints")
    if sp.simplify(lateral_left.subs(dict(zip(qd, qd_of_nu, strict=True)))) != 0:
        raise RuntimeError("left-wheel lateral constraint is not implied by the right one")
    if sp.simplify(S.T * mass_lambda) != sp.zeros(3, mass_lambda.shape[1]):
        raise RuntimeError("projection does not eliminate the multipliers")

    to_nu = dict(zip(qd, qd_of_nu, strict=True))
    qdd = S * nu_vec.diff(t) + S.diff(t).xreplace(to_nu) * nu_vec
    residual = S.T * (mass_q * qdd - lm.forcing.xreplace(to_nu))
    nud = nu_vec.diff(t)
    mass = residual.jacobian(nud)
    forcing = -(residual - mass * nud)

    plain = {
        qal: s.alpha,
        qth: s.theta,
        qx: s.x,
        qy: s.y,
        nu_t[0]: s.omega_alpha,
        nu_t[1]: s.v,
        nu_t[2]: s.omega,
    }
    inputs = {s.tau_r: s.tau_r, s.tau_l: s.tau_l}

    def plainify(expr: sp.Expr) -> sp.Expr:
        return expr.xreplace(to_nu).xreplace(plain).xreplace(inputs)

    mass = mass.applyfunc(lambda e: _tidy(plainify(e)))
    forcing = forcing.applyfunc(lambda e: _tidy(plainify(e)))
    kinetic = _tidy(plainify(me.kinetic_energy(N, *bodies, *rotor_bodies)))
    potential = _tidy(plainify(me.potential_energy(*bodies))) if bodies else sp.Integer(0)
    speeds = qd_of_nu.applyfunc(plainify)
    rel = (speeds[4] - speeds[3], speeds[5] - speeds[3])
    kin = Kinematics(N, A, B, WR, WL, P, tuple(q), tuple(nu_t), qd_of_nu,
                     qdd.xreplace(to_nu), (s.omega_alpha_dot, s.v_dot, s.omega_dot))
    if rotors is None:
        return Mechanics(mass, forcing, speeds, kinetic, potential, rel, kinematics=kin)
    rotor_kinetic = _tidy(plainify(me.kinetic_energy(N, *rotor_bodies)))
    rotor_rates = tuple(_tidy(plainify(rb.frame.ang_vel_in(N).dot(A.y))) for rb in rotor_bodies)
    return Mechanics(mass, forcing, speeds, kinetic, potential, rel, rotor_kinetic, rotor_rates,
                     kin)

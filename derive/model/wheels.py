"""The plant with unequal wheels: each wheel rolls on its own radius (derived).

Real wheels differ (tyre wear, manufacturing): the largest systematic odometry error of a
differential drive (Borenstein and Feng's UMBmark, 1996). The plant may therefore have wheel
radii R_right, R_left of its own, plant-only inputs ``wheels = [R_right, R_left]`` (m) of
the plant's functions, while every controller and estimator keeps p's one R (and b; the
plant's own half-track is simply its p's b).

``derive.mechanics`` derives the same three bodies (and the rotors' share,
``derive_rotors``) with the rolling constraints on the radii (R_right, R_left): the contact
points' velocities are v_centre + omega_wheel x (-R_wheel z). The axle stays horizontal at the
height R of the body positions (its roll, (R_left - R_right)/(2 b), is neglected: about 1e-3
rad for wheels 0.5 % apart). The reduced mass matrix is no longer block diagonal: the wheels'
spin energy couples forward speed and yaw rate (I_wa b (1/R_right^2 - 1/R_left^2) v omega), and
the rotors' spin couples pitch and yaw (N (N - 1) J_m b (1/R_right - 1/R_left)), so nu_dot is a
full 3x3 solve (adjugate over determinant), generated as steps like
``derive.functions.compact_model``.

With R_right = R_left = R the mass matrix, forcing and spin rates are those of the model every
other function is derived from; ``plant_model`` checks it exactly (symbolically) and
``tests/test_wheels.py`` at random points through the generated functions.

Generated functions (``wheel_programs``):

    dynamics_wheels(x[7], u[2], p[13], wheels[2]) -> (xdot[7])
    spin_rates_wheels(x[7], p[13], wheels[2]) -> (phidot[2])
    dynamics_motors_wheels(x[9], V[2], p[13], m[9], wheels[2]) -> (xdot[9])
    dynamics_motors_l0_wheels(x[7], V[2], p[13], m[9], wheels[2]) -> (xdot[7], i[2])

(the motors' functions are ``derive.model.actuators``' on this mechanics).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..codegen.program import Arg, Out, Program
from ..functions import P, U, X
from . import symbols as s
from .actuators import J_m, N_g, motor_dynamics_programs, tau_ml, tau_mr, wheel_torque_steps
from .mechanics import Mechanics, Rotors, derive_lagrange, derive_rotors

SOURCE = "derive/model/wheels.py (plant_model, wheel_programs)"

R_right, R_left = sp.symbols("R_right R_left", positive=True)
WHEELS = Arg("wheels", (R_right, R_left),
             "the plant's wheel radii [R_right, R_left] (m), plant-only")


@dataclass(frozen=True)
class PlantModel:
    """The reduced dynamics with unequal wheels, rotors included: mass (3x3), forcing (3x1)
    in (alpha, nu, u, p, wheels) and the kinematics ``speeds`` (6x1: x, y, theta, alpha,
    phi_r, phi_l rates)."""

    mass: sp.Matrix
    forcing: sp.Matrix
    speeds: sp.Matrix


def plant_model(reference: Mechanics) -> PlantModel:
    """Derive the plant with unequal wheels (module docstring) and check that with equal
    wheels it is ``reference`` (the mechanics with the rotors the generated model comes from,
    ``derive.model.actuators.rotor_mechanics``): raises RuntimeError if not."""
    radii = (R_right, R_left)
    plain = derive_lagrange(radii=radii)
    rot = derive_rotors(Rotors(J_m, N_g, (tau_mr, tau_ml)), radii=radii)
    mass = (plain.mass + rot.mass).applyfunc(sp.expand)
    out = PlantModel(mass, plain.forcing.applyfunc(sp.expand), plain.speeds)
    equal = {R_right: s.R, R_left: s.R}
    pairs = ((out.mass, reference.mass), (out.forcing, reference.forcing),
             (out.speeds, reference.speeds))
    for mine, ref in pairs:
        if (mine.xreplace(equal) - ref).applyfunc(lambda e: sp.simplify(sp.expand(e))) != \
                sp.zeros(*ref.shape):
            raise RuntimeError("the plant with equal wheels is not the model")
    return out


_m = {(i, j): sp.Symbol(f"mw_{i + 1}{j + 1}", real=True) for i in range(3) for j in range(i, 3)}
_F = sp.symbols("Fw_1 Fw_2 Fw_3", real=True)
_idet = sp.Symbol("idetw", real=True)


def _solve_steps(pm: PlantModel, torques: sp.Matrix | None = None
                 ) -> tuple[list[tuple[sp.Symbol, sp.Expr]], sp.Matrix]:
    """Steps (mass entries, forcing, 1/det) and nu_dot = adj(M) F / det(M) over them; the
    wheel torques u, or ``torques`` (2x1) in their place."""
    M = pm.mass.applyfunc(sp.expand_trig)
    forcing = pm.forcing if torques is None else pm.forcing.xreplace(
        dict(zip(s.INPUT, torques, strict=True)))
    F = forcing.applyfunc(lambda e: sp.expand(sp.expand_trig(e)))
    steps: list[tuple[sp.Symbol, sp.Expr]] = []
    Ms = sp.zeros(3, 3)
    for (i, j), sym in _m.items():
        if M[i, j] != 0:
            steps.append((sym, M[i, j]))
            Ms[i, j] = Ms[j, i] = sym
    steps += list(zip(_F, F, strict=True))
    steps.append((_idet, 1 / sp.expand(Ms.det())))
    nu_dot = (Ms.adjugate() * sp.Matrix(_F) * _idet).applyfunc(sp.expand)
    return steps, nu_dot


def _motor_mechanics(pm: PlantModel, currents: tuple[sp.Expr, sp.Expr]
                     ) -> tuple[list[tuple[sp.Symbol, sp.Expr]], sp.Matrix]:
    torque_steps, tw = wheel_torque_steps(currents)
    steps, nu_dot = _solve_steps(pm, tw)
    return [*torque_steps, *steps], nu_dot


def wheel_programs(pm: PlantModel) -> list[Program]:
    """``dynamics_wheels``, ``spin_rates_wheels`` and the motors' ``dynamics_motors_wheels``,
    ``dynamics_motors_l0_wheels`` (module docstring)."""
    steps, nu_dot = _solve_steps(pm)
    xdot = sp.Matrix.vstack(pm.speeds[:4, 0], nu_dot)
    rel = (pm.speeds[4] - pm.speeds[3], pm.speeds[5] - pm.speeds[3])
    motors = motor_dynamics_programs(pm.speeds[:4, 0], rel,
                                     lambda currents: _motor_mechanics(pm, currents),
                                     (WHEELS,), "_wheels", source=SOURCE,
                                     title="robot with motors, unequal wheels")
    return [*motors,
        Program("dynamics_wheels", (X, U, P, WHEELS),
                (Out("xdot", xdot, "x_dot of the plant with unequal wheels, derived"),),
                tuple(steps),
                doc="x_dot of the plant whose wheels roll on R_right, R_left (plant-only); "
                    "with both R it is dynamics",
                source=SOURCE, title="plant dynamics with unequal wheels"),
        Program("spin_rates_wheels", (X, P, WHEELS),
                (Out("phidot", pm.speeds[4:6, 0],
                     "absolute wheel spin rates [phidot_r, phidot_l] (rad/s)"),),
                doc="rates of the wheel angles phi with unequal wheels (rolling constraints)",
                source=SOURCE, title="wheel spin rates, unequal wheels"),
    ]

"""The model's generated functions (issue #2 contract), as backend-neutral ``Program``s.

p is the parameter vector in the order of ``derive.model.symbols.PARAMS``:
Ixx, Iyy, Izz, R, cz, Iwa, Iwd, Mb, Mw, b, g, rotor_inertia, gear_ratio (the last two: the
motors' rotors, ``derive.model.actuators``; 0 and 1 give the paper's model exactly).

For evaluation the model is not emitted in its expanded form (2) (every parameter product
recomputed in every term) but as the solve of the 3x3 mass-matrix system it came from
(``derive.model.mechanics``): mass entries, forcing, determinant of the 2x2 pitch/forward block,
then
Cramer's rule. ``compact_model`` builds these steps; the tests check the result equals (2).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .codegen.program import Arg, Out, Program
from .model import symbols as s
from .model.forms import T3, Model

X = Arg("x", s.STATE,
        "state [x, y, theta, alpha, omega_alpha, v, omega] (m, m, rad, rad, rad/s, m/s, rad/s)")
U = Arg("u", s.INPUT, "wheel torques [tau_r, tau_l] (N m), positive drives forward")
P = Arg("p", s.PARAM_SYMBOLS, "parameters [" + ", ".join(p.name for p in s.PARAMS) + "] (SI)")

MODEL_SOURCE = "derive/functions.py (model_programs, compact_model) and derive/model/forms.py"

_m11, _m12, _m22, _m33, _idet = sp.symbols("m_11 m_12 m_22 m_33 idet", real=True)
_F1, _F2, _F3 = sp.symbols("F_1 F_2 F_3", real=True)


@dataclass(frozen=True)
class CompactModel:
    """Steps computing the mass-matrix entries and forcing, and f2, g2, (6) over them."""

    steps: tuple[tuple[sp.Symbol, sp.Expr], ...]
    f2: sp.Matrix  # 3x1 over the step symbols
    g2: sp.Matrix  # 3x2
    decoupled: sp.Matrix  # 3x2, (6)


def compact_model(model: Model) -> CompactModel:
    """f2, g2 and (6) as Cramer's rule on the 3x3 block-diagonal mass matrix (derived)."""
    M, F = model.mass, model.forcing
    u = sp.Matrix(s.INPUT)
    F0 = F.xreplace({s.tau_r: 0, s.tau_l: 0})
    Fu = F.jacobian(u)
    if Fu.has(*s.STATE):
        raise RuntimeError("forcing is not affine in the torques with state-free coefficients")
    # sin(2 alpha) -> 2 sin(alpha) cos(alpha): one pair of trigonometric calls for the model.
    M, F0 = M.applyfunc(sp.expand_trig), F0.applyfunc(sp.expand_trig)
    steps = (
        (_m11, M[0, 0]), (_m12, M[0, 1]), (_m22, M[1, 1]), (_m33, M[2, 2]),
        (_idet, 1 / (_m11 * _m22 - _m12**2)),
        (_F1, F0[0]), (_F2, F0[1]), (_F3, F0[2]),
    )

    def solve(r1: sp.Expr, r2: sp.Expr, r3: sp.Expr) -> sp.Matrix:
        return sp.Matrix([(_m22 * r1 - _m12 * r2) * _idet, (_m11 * r2 - _m12 * r1) * _idet,
                          r3 / _m33])

    f2 = solve(_F1, _F2, _F3)
    g2 = sp.Matrix.hstack(*(solve(Fu[0, j], Fu[1, j], Fu[2, j]) for j in range(2)))
    decoupled = (g2 * T3).applyfunc(sp.expand)
    return CompactModel(steps, f2, g2, decoupled)


def model_programs(model: Model) -> list[Program]:
    """dynamics, f, g, energy and decoupled: the functions ``generated/casadi/`` holds."""
    cm = compact_model(model)
    u = sp.Matrix(s.INPUT)
    f = sp.Matrix.vstack(model.f[:4, 0], cm.f2)
    g = sp.Matrix.vstack(sp.zeros(4, 2), cm.g2)
    src = {"source": MODEL_SOURCE}
    return [
        Program("dynamics", (X, U, P), (Out("xdot", f + g * u, "(2), derived"),), cm.steps,
                doc="x_dot = f(x) + g(x) u, form (2) of the derived model", **src),
        Program("f", (X, P), (Out("f", f, "drift of (2), derived"),), cm.steps,
                doc="f(x) of (2), derived", **src),
        Program("g", (X, P), (Out("g", g, "7x2 input matrix of (2), derived"),), cm.steps,
                doc="g(x) of (2), derived", **src),
        Program("energy", (X, P),
                (Out("E", sp.Matrix([model.energy]),
                     "kinetic + potential energy (J), potential from the ground"),),
                doc="total mechanical energy, derived in derive.mechanics", **src),
        Program("decoupled", (X, P),
                (Out("f2", cm.f2, "f21, f22, f23 of (6), derived"),
                 Out("B", cm.decoupled, "3x2 input matrix of (6) for [C_theta; C_y]")),
                cm.steps,
                doc="decoupled dynamic level (6): V_dot = f2 + B [C_theta; C_y]", **src),
    ]


def model_reference(model: Model) -> dict[str, list[sp.Matrix]]:
    """The expanded form-(2) expressions each generated model function must equal (tests)."""
    u = sp.Matrix(s.INPUT)
    return {
        "dynamics": [model.f + model.g * u],
        "f": [model.f],
        "g": [model.g],
        "energy": [sp.Matrix([model.energy])],
        "decoupled": [model.f2, model.decoupled_input],
    }

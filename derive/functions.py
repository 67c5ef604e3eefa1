"""The model's generated functions (issue #2 contract), as backend-neutral ``Program``s.

p is the parameter vector in the order of ``derive.symbols.PARAMS``:
Ixx, Iyy, Izz, R, cz, Iwa, Iwd, Mb, Mw, b, g.
"""

from __future__ import annotations

import sympy as sp

from derive import symbols as s
from derive.codegen.program import Arg, Out, Program
from derive.model import Model

X = Arg("x", s.STATE,
        "state [x, y, theta, alpha, omega_alpha, v, omega] (m, m, rad, rad, rad/s, m/s, rad/s)")
U = Arg("u", s.INPUT, "wheel torques [tau_r, tau_l] (N m), positive drives forward")
P = Arg("p", s.PARAM_SYMBOLS, "parameters [Ixx, Iyy, Izz, R, cz, Iwa, Iwd, Mb, Mw, b, g] (SI)")


def model_programs(model: Model) -> list[Program]:
    """dynamics, f, g, energy and decoupled: the functions ``generated/casadi/`` holds."""
    u = sp.Matrix(s.INPUT)
    return [
        Program("dynamics", (X, U, P), (Out("xdot", model.f + model.g * u, "(2), derived"),),
                doc="x_dot = f(x) + g(x) u, form (2) of the derived model"),
        Program("f", (X, P), (Out("f", model.f, "drift of (2), derived"),),
                doc="f(x) of (2), derived"),
        Program("g", (X, P), (Out("g", model.g, "7x2 input matrix of (2), derived"),),
                doc="g(x) of (2), derived"),
        Program("energy", (X, P),
                (Out("E", sp.Matrix([model.energy]),
                     "kinetic + potential energy (J), potential from the ground"),),
                doc="total mechanical energy, derived in derive.mechanics"),
        Program("decoupled", (X, P),
                (Out("f2", model.f2, "f21, f22, f23 of (6), derived"),
                 Out("B", model.decoupled_input, "3x2 input matrix of (6) for [C_theta; C_y]")),
                doc="decoupled dynamic level (6): V_dot = f2 + B [C_theta; C_y]"),
    ]

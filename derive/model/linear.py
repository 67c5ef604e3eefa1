"""Jacobians of the derived model and the kinematic law alone, as generated functions.

* ``jacobians(x[7], u[2], p[13]) -> (A[7x7], B[7x2])``: A = d xdot/dx, B = d xdot/du of the
  derived model (2), exact. They are differentiated through the compact mass-matrix solve of
  ``derive.functions.compact_model`` by the chain rule (``jacobian_steps``), so the generated
  function is as compact as ``dynamics``; tests check it against the Jacobian of the expanded
  form (2) and against CasADi's automatic differentiation of ``dynamics``. The runtime's
  ``sbtwr.linearize`` builds a ``control.StateSpace`` from it.
* ``kinematic(x[7], ref[7], k[3]) -> (e[3], V_kin, phi[2], dphi[2])``: the kinematic law both
  controllers implement (``derive.control.kinematic``, steps of ``derive.control.laws``), on its
  own: the outer loop the runtime's LQR baseline shares with them.
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from ..codegen.program import Arg, Out, Program
from ..control.kinematic import Kinematic, V_kin
from ..control.laws import REF, kinematic_steps
from ..functions import P, U, X, compact_model
from . import symbols as s
from .forms import Model

Steps = list[tuple[sp.Symbol, sp.Expr]]


def jacobian_steps(steps: Sequence[tuple[sp.Symbol, sp.Expr]], exprs: sp.Matrix,
                   wrt: Sequence[sp.Symbol], prefix: str) -> tuple[Steps, sp.Matrix]:
    """Forward-mode chain rule through straight-line ``steps``: the steps followed by one step
    per nonzero derivative d step / d w, and the Jacobian d exprs / d wrt over them.

    Each step is ``(symbol, expression of the arguments and earlier step symbols)``; the total
    derivative of a step is its partial derivative plus the partials through the earlier steps
    it uses (derived here, not approximated).
    """
    out: Steps = list(steps)
    total: dict[sp.Symbol, list[sp.Expr]] = {}

    def derivative(expr: sp.Expr) -> list[sp.Expr]:
        used = [q for q in expr.free_symbols if q in total]
        return [sp.diff(expr, w) + sum((sp.diff(expr, q) * total[q][j] for q in used),
                                       sp.Integer(0))
                for j, w in enumerate(wrt)]

    for sym, expr in steps:
        row = []
        for w, d in zip(wrt, derivative(expr), strict=True):
            if d == 0:
                row.append(sp.Integer(0))
                continue
            dsym = sp.Symbol(f"{prefix}_{sym}_{w}", real=True)
            out.append((dsym, d))
            row.append(dsym)
        total[sym] = row
    J = sp.Matrix([derivative(e) for e in exprs])
    return out, J


def jacobians_program(model: Model) -> Program:
    """A and B of the derived model (2) at (x, u, p), through the compact solve."""
    cm = compact_model(model)
    u = sp.Matrix(s.INPUT)
    f = sp.Matrix.vstack(model.f[:4, 0], cm.f2)
    g = sp.Matrix.vstack(sp.zeros(4, 2), cm.g2)
    xdot = f + g * u
    steps, J = jacobian_steps(cm.steps, xdot, (*s.STATE, *s.INPUT), "d")
    n = len(s.STATE)
    return Program(
        "jacobians", (X, U, P),
        (Out("A", J[:, :n], "d xdot / dx of (2), derived (derive.linear.jacobian_steps)"),
         Out("B", J[:, n:], "d xdot / du of (2), derived (derive.linear.jacobian_steps)")),
        tuple(steps),
        doc="Jacobians of the derived model (2): xdot ~ A (x - x0) + B (u - u0)")


def jacobians_reference(model: Model) -> list[sp.Matrix]:
    """The Jacobians of the expanded form (2) (what ``jacobians`` must equal; tests)."""
    xdot = model.f + model.g * sp.Matrix(s.INPUT)
    return [xdot.jacobian(sp.Matrix(s.STATE)), xdot.jacobian(sp.Matrix(s.INPUT))]


KINEMATIC_GAINS = Arg("k", (s.k1, s.k2, s.k3), "kinematic gains [k1 (1/s), k2 (1/s), k3 (rad/m)]")


def kinematic_program(kin: Kinematic) -> Program:
    """The implemented kinematic law alone: errors (11), V_kin, the commanded speed and yaw
    rate phi = [phi2, phi3] and their exact rates (``derive.control.kinematic``)."""
    return Program(
        "kinematic", (X, Arg("ref", REF.symbols, REF.doc), KINEMATIC_GAINS),
        (Out("e", sp.Matrix([s.e1, s.e2, s.e3]), "tracking errors (11) [m, m, rad], e3 wrapped"),
         Out("V_kin", sp.Matrix([V_kin]), "the kinematic Lyapunov function [m^2]"),
         Out("phi", sp.Matrix([s.phi2, s.phi3]),
             "commanded forward speed [m/s] and yaw rate [rad/s]"),
         Out("dphi", sp.Matrix([s.dphi2, s.dphi3]), "their time derivatives")),
        tuple(kinematic_steps(kin)),
        doc="the kinematic law of both controllers (derive.control.kinematic) on its own")

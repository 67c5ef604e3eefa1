"""What the derived estimators share: their layout (``Estimator``), the sample arguments of
their steps, forward-mode derivatives over a step list (derive/estimation/filters.py's
docstring describes the estimators)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from ..codegen.program import Arg, Program
from ..functions import P, U
from ..model import symbols as s
from ..model.actuators import VIN, M
from .measurements import VALID, Z, groups_layout, z_layout

SOURCE = "derive/estimation"

#: The actuator inputs of a step: the torques, the motor voltages and the motor parameters
#: (without motors only the torques mean something: no measurement then reads the others).
ACTUATORS = (U, VIN, M)


# A step's arguments: est, the actuator inputs, the measurement vector and its validity (the
#: registry, ``derive.estimation.measurements``), the model parameters, the settings.
def step_args(est: Arg, config: Arg) -> tuple[Arg, ...]:
    """The arguments of an estimator step, in order."""
    return (est, *ACTUATORS, Z, VALID, P, config)


X0 = Arg("x0", sp.symbols("x0_x x0_y x0_theta x0_alpha x0_omega_alpha x0_v x0_omega",
                          real=True),
         "initial estimate of x [x, y, theta, alpha, omega_alpha, v, omega]")

@dataclass(frozen=True)
class Estimator:
    """One derived estimator: its step and init Programs (and its reset, if it re-initialises
    itself) and its layouts."""

    step: Program
    init: Program
    est_names: tuple[str, ...]
    settings: tuple[s.Gain, ...]
    covariance: tuple[tuple[str, ...], ...]  # blocks of states with a covariance (cf: none)
    covariance_offset: int  # index in est of the first block's packed upper triangle
    summary: str
    reset: Program | None = None  # <name>_reset: the step's re-initialisation on its own
    measurements: tuple[dict[str, object], ...] = ()  # the registry's entries it fuses

    @property
    def name(self) -> str:
        return self.step.name

    def layout(self) -> dict[str, object]:
        """The estimator's entry of ``generated/estimators.json``."""
        out: dict[str, object] = {
            "signature": self.step.signature,
            "init": self.init.signature,
            "summary": self.summary,
            "est": list(self.est_names),
            "xhat": list(self.est_names[:7]),
            "config": [{"index": i, "name": g.name, "default": g.default, "unit": g.unit,
                        "positive": g.positive, "source": g.source}
                       for i, g in enumerate(self.settings)],
            "covariance": {"blocks": [list(b) for b in self.covariance],
                           "offset": self.covariance_offset,
                           "packing": "each block's upper triangle row by row, blocks in order; "
                                      "no covariance between blocks"},
            "z": z_layout(),
            "valid": groups_layout(),
        }
        if self.reset is not None:
            out["reset"] = self.reset.signature
        if self.measurements:
            out["measurements"] = list(self.measurements)
        return out


def forward_derivatives(steps: Sequence[tuple[sp.Symbol, sp.Expr]], wrt: Sequence[sp.Symbol],
                        tag: str) -> tuple[list[tuple[sp.Symbol, sp.Expr]],
                                           dict[tuple[sp.Symbol, sp.Symbol], sp.Expr]]:
    """Forward-mode derivatives of every step symbol with respect to ``wrt``.

    Returns new steps (``d<tag>_<step>_<var>``, only the nonzero ones) and a map (step, var)
    -> derivative (a new symbol or 0). The chain rule runs over the step symbols, so shared
    intermediates (the mass matrix, its determinant) are differentiated once.
    """
    deriv: dict[tuple[sp.Symbol, sp.Symbol], sp.Expr] = {}
    out: list[tuple[sp.Symbol, sp.Expr]] = []
    for sym, expr in steps:
        deps = [y for y in expr.free_symbols if any((y, v) in deriv for v in wrt)]
        deps.sort(key=lambda y: y.name)
        for var in wrt:
            d = sp.diff(expr, var) + sp.Add(*(sp.diff(expr, y) * deriv[(y, var)]
                                              for y in deps if deriv[(y, var)] != 0))
            if d == 0:
                deriv[(sym, var)] = sp.Integer(0)
            else:
                dsym = sp.Symbol(f"d{tag}_{sym.name}_{var.name}", real=True)
                out.append((dsym, d))
                deriv[(sym, var)] = dsym
    return out, deriv


def total_derivative(expr: sp.Expr, var: sp.Symbol,
                     deriv: dict[tuple[sp.Symbol, sp.Symbol], sp.Expr]) -> sp.Expr:
    """d expr / d var with the step symbols' derivatives of ``forward_derivatives``."""
    deps = sorted((y for y in expr.free_symbols if (y, var) in deriv), key=lambda y: y.name)
    return sp.diff(expr, var) + sp.Add(*(sp.diff(expr, y) * deriv[(y, var)] for y in deps))


def settings(gains: Sequence[s.Gain]) -> dict[str, sp.Symbol]:
    return {g.name: g.symbol for g in gains}


def select(flag: sp.Symbol, yes: sp.Expr, no: sp.Expr) -> sp.Expr:
    return yes if yes == no else sp.Piecewise((yes, flag > sp.Rational(1, 2)), (no, True))



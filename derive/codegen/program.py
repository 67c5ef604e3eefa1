"""A backend-neutral description of a generated function: arguments, steps and outputs.

A ``Program`` is a straight-line computation: each argument is a flat vector of symbols, each
step assigns an intermediate symbol, each output is a matrix of expressions in the arguments and
the intermediates. The CasADi and C backends both consume it, so both targets compute the same
expressions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp


@dataclass(frozen=True)
class Arg:
    """A flat input vector: its name, its symbols in layout order, and what it is."""

    name: str
    symbols: tuple[sp.Symbol, ...]
    doc: str = ""


@dataclass(frozen=True)
class Out:
    """An output matrix (column-major when flattened) and what it is."""

    name: str
    exprs: sp.Matrix
    doc: str = ""


@dataclass(frozen=True)
class Program:
    """Arguments, ordered intermediate assignments, outputs."""

    name: str
    args: tuple[Arg, ...]
    outs: tuple[Out, ...]
    steps: tuple[tuple[sp.Symbol, sp.Expr], ...] = field(default_factory=tuple)
    doc: str = ""

    def inlined(self) -> list[sp.Matrix]:
        """Outputs with every intermediate substituted (for tests and small programs)."""
        env: dict[sp.Symbol, sp.Expr] = {}
        for sym, expr in self.steps:
            env[sym] = expr.xreplace(env)
        return [o.exprs.xreplace(env) for o in self.outs]

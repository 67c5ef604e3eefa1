"""A backend-neutral description of a generated function: arguments, steps and outputs.

A ``Program`` is a straight-line computation: each argument is a flat vector of symbols, each
step assigns an intermediate symbol, each output is a matrix of expressions in the arguments and
the intermediates. The CasADi and C backends both consume it, so both targets compute the same
expressions.
"""

from __future__ import annotations

import math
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
class Relation:
    """A condition on arguments that sign constraints cannot express, validated by a backend
    before it evaluates (the C init; the runtime's gain check).

    kind: ``"le"`` symbols[0] <= symbols[1]; ``"not_all_zero"`` at least one symbol != 0;
    ``"floor"`` symbols[0] ** power must be a normal number of the precision that evaluates
    (symbols[0] >= REAL_MIN ** (1 / power): a regularisation whose power-th power is a
    denominator, which would underflow to 0 and give 0/0). ``why`` says what breaks otherwise.
    """

    kind: str
    symbols: tuple[sp.Symbol, ...]
    why: str
    power: int = 0

    def __post_init__(self) -> None:
        if self.kind not in ("le", "not_all_zero", "floor"):
            raise ValueError(f"unknown relation kind {self.kind!r}")
        if self.kind == "floor" and (self.power < 1 or len(self.symbols) != 1):
            raise ValueError("a floor relation has one symbol and a power >= 1")

    def floor(self, real_min: float) -> float:
        """The least allowed value of a "floor" relation for a precision's smallest normal
        ``real_min``: real_min ** (1 / power) rounded up to two significant digits (so the
        printed decimal stays above the root)."""
        root = real_min ** (1.0 / self.power)
        e = math.floor(math.log10(root)) - 1
        return float(math.ceil(root / 10.0**e) * 10.0**e)


@dataclass(frozen=True)
class Program:
    """Arguments, ordered intermediate assignments, outputs, and where they come from.

    ``source`` names the derivation (module and function, e.g. ``derive/control/laws.py
    (controller_program)``) for the generated files' headers; ``title`` is a one-line name for
    documentation (``doc`` if empty); ``initial`` gives the initial values of arguments a
    backend keeps in a state (an adaptive controller's ``theta``): argument name -> values;
    ``relations`` the conditions on arguments (gains) a backend validates besides their signs;
    ``truncation`` the steps a backend may skip: (membership Phi, exponent s, threshold T) with
    Phi = exp(-s) counted as 0 when s > T (the FBFN's rules, ``derive.control.truncation``;
    the C does, CasADi keeps the full evaluation as the reference).
    """

    name: str
    args: tuple[Arg, ...]
    outs: tuple[Out, ...]
    steps: tuple[tuple[sp.Symbol, sp.Expr], ...] = field(default_factory=tuple)
    doc: str = ""
    source: str = ""
    title: str = ""
    initial: tuple[tuple[str, tuple[float, ...]], ...] = ()
    relations: tuple[Relation, ...] = ()
    truncation: tuple[tuple[sp.Symbol, sp.Symbol, sp.Expr], ...] = ()

    def arg(self, name: str) -> Arg | None:
        """The argument called ``name``, or None."""
        return next((a for a in self.args if a.name == name), None)

    def out(self, name: str) -> Out | None:
        """The output called ``name``, or None."""
        return next((o for o in self.outs if o.name == name), None)

    def initial_value(self, name: str) -> tuple[float, ...] | None:
        """The initial values of argument ``name`` (``initial``), or None."""
        return dict(self.initial).get(name)

    @property
    def signature(self) -> str:
        """``"name(arg[n], ...) -> (out[n], ...)"``, the sizes from the arguments and outputs
        (the form every generated JSON layout and README states)."""
        ins = ", ".join(f"{a.name}[{len(a.symbols)}]" for a in self.args)
        outs = ", ".join(f"{o.name}[{len(o.exprs)}]" for o in self.outs)
        return f"{self.name}({ins}) -> ({outs})"

    def inlined(self) -> list[sp.Matrix]:
        """Outputs with every intermediate substituted (for tests and small programs)."""
        env: dict[sp.Symbol, sp.Expr] = {}
        for sym, expr in self.steps:
            env[sym] = expr.xreplace(env)
        return [o.exprs.xreplace(env) for o in self.outs]


class Clip(sp.Function):
    """clip(z, lo, hi) = min(hi, max(lo, z)): saturations and projections.

    One node instead of Min(hi, Max(lo, z)), so each backend can print it well: CasADi as
    fmin/fmax, C as two comparisons that pass a NaN z through (fmin/fmax would replace it by a
    bound and hide it from the output check). lo and hi are constants or validated gains.
    """

    nargs = (3,)

    @classmethod
    def eval(cls, z: sp.Basic, lo: sp.Basic, hi: sp.Basic) -> sp.Basic | None:
        if z.is_Number and lo.is_Number and hi.is_Number:
            return sp.Min(hi, sp.Max(lo, z))
        return None

    @staticmethod
    def _imp_(z: float, lo: float, hi: float) -> float:  # lambdify's implementation
        return min(hi, max(lo, z))

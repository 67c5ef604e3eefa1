"""Dimensional analysis of SymPy expressions over (mass, length, time) exponents.

Used by the audit to tell a printed expression that is merely wrong from one that is
dimensionally meaningless (its sums add unlike quantities, or a function's argument carries a
unit).
"""

from __future__ import annotations

import sympy as sp

from ..model.symbols import DIMENSIONS, DIMLESS, Dim


class DimensionError(ValueError):
    """An expression adds quantities of different dimensions or feeds a unit to a function."""


def _scale(d: Dim, k: sp.Rational) -> Dim:
    out = tuple(sp.Rational(e) * k for e in d)
    if any(not e.is_integer for e in out):
        raise DimensionError(f"fractional dimension {out}")
    return tuple(int(e) for e in out)  # type: ignore[return-value]


def dimension(expr: sp.Expr, table: dict[sp.Symbol, Dim] | None = None) -> Dim:
    """Dimension of ``expr`` as (kg, m, s) exponents; raises DimensionError if inconsistent.

    Zero terms are dimension-polymorphic: 0 + x has the dimension of x.
    """
    table = DIMENSIONS if table is None else table

    def walk(e: sp.Expr) -> Dim | None:  # None: the number 0, which fits any dimension
        if e.is_Number:
            return None if e == 0 else DIMLESS
        if e.is_Symbol:
            if e not in table:
                raise DimensionError(f"no dimension known for symbol {e}")
            return table[e]
        if e.is_Add:
            dims = {d for d in (walk(a) for a in e.args) if d is not None}
            if len(dims) > 1:
                raise DimensionError(f"adds unlike quantities {sorted(dims)} in {e}")
            return dims.pop() if dims else None
        if e.is_Mul:
            total = [0, 0, 0]
            for a in e.args:
                d = walk(a)
                if d is None:
                    return None
                total = [t + x for t, x in zip(total, d, strict=True)]
            return tuple(total)  # type: ignore[return-value]
        if e.is_Pow:
            base, ex = e.args
            if walk(ex) not in (None, DIMLESS):
                raise DimensionError(f"exponent carries a unit in {e}")
            d = walk(base)
            if d is None or d == DIMLESS:
                return d
            if not ex.is_Rational:
                raise DimensionError(f"non-rational power of a dimensioned base in {e}")
            return _scale(d, ex)
        if isinstance(e, sp.Function) or e.is_Function:
            for a in e.args:
                if walk(a) not in (None, DIMLESS):
                    raise DimensionError(f"argument of {e.func} carries a unit in {e}")
            return DIMLESS
        raise DimensionError(f"cannot analyse {type(e).__name__}: {e}")

    d = walk(sp.sympify(expr))
    return DIMLESS if d is None else d


def dimension_or_none(expr: sp.Expr) -> tuple[Dim | None, str]:
    """(dimension, "") if consistent, else (None, the reason)."""
    try:
        return dimension(expr), ""
    except DimensionError as err:
        return None, str(err)


def format_dim(d: Dim | None) -> str:
    """Human-readable unit, e.g. (0, 1, -2) -> 'm s^-2'."""
    if d is None:
        return "inconsistent"
    parts = [f"{u}^{e}" if e != 1 else u for u, e in zip(("kg", "m", "s"), d, strict=True) if e]
    return " ".join(parts) if parts else "1"

"""SymPy -> CasADi SX: builds ``casadi.Function`` objects from ``Program`` and saves them.

The Program goes through the shared elimination first (``derive.codegen.cse.eliminate``: dead
steps dropped, one ``sympy.cse``), the same the C target prints, so both targets evaluate the
same intermediate values; each assignment becomes one SX expression (the conversion walks each
SymPy expression once, memoised on the node), and CasADi's own ``cse`` merges what is left.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import casadi as ca
import sympy as sp

from .cse import FMax, FMin, Opaque, eliminate
from .program import Clip, Program

_UNARY: dict[type, Callable[[ca.SX], ca.SX]] = {
    sp.sin: ca.sin,
    sp.cos: ca.cos,
    sp.tan: ca.tan,
    sp.exp: ca.exp,
    sp.log: ca.log,
    sp.atan: ca.atan,
    sp.tanh: ca.tanh,
    sp.Abs: ca.fabs,
    sp.sign: ca.sign,
    sp.floor: ca.floor,  # angle wrapping (derive.control.laws.wrap_angle)
    Opaque: lambda v: v,  # the value (derive.codegen.cse.Opaque)
}


class SXBuilder:
    """Converts SymPy expressions to SX given values for their free symbols."""

    def __init__(self, env: dict[sp.Symbol, ca.SX]) -> None:
        self.env = env
        self.memo: dict[sp.Basic, ca.SX] = {}

    def __call__(self, expr: sp.Basic) -> ca.SX:
        hit = self.memo.get(expr)
        if hit is not None:
            return hit
        out = self._convert(expr)
        self.memo[expr] = out
        return out

    def _convert(self, e: sp.Basic) -> ca.SX:
        if e.is_Symbol:
            if e not in self.env:
                raise KeyError(f"symbol {e} has no value in the generated function")
            return self.env[e]
        if e.is_Number:
            return ca.SX(float(e))
        if e.is_Add:
            args = [self(a) for a in e.args]
            acc = args[0]
            for a in args[1:]:
                acc = acc + a
            return acc
        if e.is_Mul:
            args = [self(a) for a in e.args]
            acc = args[0]
            for a in args[1:]:
                acc = acc * a
            return acc
        if e.is_Pow:
            base, ex = e.args
            b = self(base)
            if ex == -1:
                return 1 / b
            if ex == sp.Rational(1, 2):
                return ca.sqrt(b)
            if ex == -sp.Rational(1, 2):
                return 1 / ca.sqrt(b)
            if ex.is_Integer and ex > 0:
                return ca.constpow(b, int(ex)) if ex > 2 else (b * b if ex == 2 else b)
            if ex.is_Integer and ex < 0:
                return 1 / (ca.constpow(b, -int(ex)) if ex < -2 else b * b)
            return ca.power(b, self(ex))
        if type(e) in _UNARY:
            return _UNARY[type(e)](self(e.args[0]))
        if isinstance(e, sp.atan2):
            return ca.atan2(self(e.args[0]), self(e.args[1]))
        if isinstance(e, FMin):
            return ca.fmin(self(e.args[0]), self(e.args[1]))
        if isinstance(e, FMax):
            return ca.fmax(self(e.args[0]), self(e.args[1]))
        if isinstance(e, sp.Min):
            return self._fold(ca.fmin, e.args)
        if isinstance(e, sp.Max):
            return self._fold(ca.fmax, e.args)
        if isinstance(e, Clip):
            z, lo, hi = (self(a) for a in e.args)
            return ca.fmin(hi, ca.fmax(lo, z))
        if isinstance(e, sp.Piecewise):
            return self._piecewise(e.args)
        if isinstance(e, sp.logic.boolalg.BooleanAtom):
            return ca.SX(1.0 if bool(e) else 0.0)
        if isinstance(e, sp.StrictLessThan | sp.LessThan | sp.StrictGreaterThan | sp.GreaterThan):
            a, b = self(e.lhs), self(e.rhs)
            return {
                sp.StrictLessThan: a < b,
                sp.LessThan: a <= b,
                sp.StrictGreaterThan: a > b,
                sp.GreaterThan: a >= b,
            }[type(e)]
        if isinstance(e, sp.And):
            return self._fold(ca.logic_and, e.args)
        if isinstance(e, sp.Or):
            return self._fold(ca.logic_or, e.args)
        raise NotImplementedError(f"no CasADi translation for {type(e).__name__}: {e}")

    def _fold(self, op: Callable[[ca.SX, ca.SX], ca.SX], args: tuple[sp.Basic, ...]) -> ca.SX:
        vals = [self(a) for a in args]
        acc = vals[0]
        for v in vals[1:]:
            acc = op(acc, v)
        return acc

    def _piecewise(self, pieces: tuple[tuple[sp.Basic, sp.Basic], ...]) -> ca.SX:
        (expr, cond), *rest = pieces
        if cond == sp.true or not rest:
            return self(expr)
        return ca.if_else(self(cond), self(expr), self._piecewise(tuple(rest)))


def build_function(program: Program) -> ca.Function:
    """The CasADi ``Function`` of a ``Program`` (SX, one input per Arg, one output per Out)."""
    inputs = [ca.SX.sym(a.name, len(a.symbols)) for a in program.args]
    env: dict[sp.Symbol, ca.SX] = {}
    for arg, sx in zip(program.args, inputs, strict=True):
        for k, sym in enumerate(arg.symbols):
            env[sym] = sx[k]
    builder = SXBuilder(env)
    flat = eliminate(program)
    for sym in flat.order:
        env[sym] = builder(flat.assigned[sym])
    elements: dict[str, list[ca.SX]] = {o.name: [] for o in program.outs}
    for name, _, expr in flat.outputs:
        elements[name].append(builder(expr))
    outputs = []
    for o in program.outs:
        rows, cols = o.exprs.shape
        m = ca.SX(rows, cols)
        for k, val in enumerate(elements[o.name]):  # column-major, as eliminate flattens
            m[k % rows, k // rows] = val
        outputs.append(m)
    merged = ca.cse(outputs) if hasattr(ca, "cse") else outputs
    return ca.Function(
        program.name,
        inputs,
        list(merged),
        [a.name for a in program.args],
        [o.name for o in program.outs],
    )


def save(program: Program, directory: Path) -> Path:
    """Build and save ``<directory>/<name>.casadi``; returns the path."""
    fn = build_function(program)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{program.name}.casadi"
    fn.save(str(path))
    return path

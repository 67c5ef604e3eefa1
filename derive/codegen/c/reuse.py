"""One generated C function calling another instead of repeating its body.

A "functions" unit may name (caller, callee) pairs (``CUnit.calls``): where an output element
of the caller is the same expression as one of the callee's, the caller's C calls the callee
once (local arrays for its outputs) and copies the element, so the arithmetic is printed once
(``sbtwr_readings`` reuses ``sbtwr_sensors``: the registry's IMU and encoder readings are the
sensor models' outputs). The Programs themselves are unchanged: CasADi and every audit see
the caller's full expressions; only its C lowering reads the callee's outputs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import sympy as sp

from ..program import Arg, Program


@dataclass(frozen=True)
class FunctionCall:
    """A call at the start of a function body: ``c_name(args..., outs...)`` with ``outs``
    local arrays (name, length) the callee writes entirely; ``ops`` the callee's operations."""

    c_name: str
    args: tuple[str, ...]
    outs: tuple[tuple[str, int], ...]
    ops: int


def _flat(m: sp.Matrix) -> list[sp.Expr]:
    """Column-major elements (the C layout of an Out)."""
    return [m[r, c] for c in range(m.cols) for r in range(m.rows)]


def reuse_outputs(program: Program, callee: Program) -> tuple[Program, tuple[Arg, ...]]:
    """``program`` with each output element that equals an output element of ``callee``
    replaced by a symbol of the callee's output (the new Args, one per callee output, named
    ``<callee>_<out>``), and those Args. ValueError if the callee takes an argument the
    program does not have with the same symbols, or if no output is shared (a pair that
    reuses nothing is a stale setting)."""
    for a in callee.args:
        own = program.arg(a.name)
        if own is None or own.symbols != a.symbols:
            raise ValueError(f"{program.name} cannot call {callee.name}: its argument "
                             f"{a.name!r} is not {program.name}'s")
    table: dict[sp.Expr, sp.Symbol] = {}
    extra = []
    for o in callee.outs:
        elems = _flat(o.exprs)
        syms = tuple(sp.Symbol(f"{callee.name}_{o.name}_{k}", real=True)
                     for k in range(len(elems)))
        extra.append(Arg(f"{callee.name}_{o.name}", syms, f"{callee.name}'s {o.name}"))
        for e, sym in zip(elems, syms, strict=True):
            table.setdefault(e, sym)
    outs = tuple(replace(o, exprs=o.exprs.applyfunc(lambda e: table.get(e, e)))
                 for o in program.outs)
    if all(o.exprs == p.exprs for o, p in zip(outs, program.outs, strict=True)):
        raise ValueError(f"{program.name} shares no output with {callee.name}")
    return replace(program, args=(*program.args, *extra), outs=outs), tuple(extra)

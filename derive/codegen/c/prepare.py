"""What does not change between steps, computed once: a controller split into prepare + step.

A controller's parameters ``p`` and gains change only through its init and set_params, yet its
step recomputes their products (mass matrix entries of the nominal model, squared gains, the
rotor terms) every period. ``split`` cuts a controller ``Program`` in two:

* ``prepare(p, gains) -> pre``: every maximal subexpression of the step that depends on
  ``p`` and ``gains`` alone (a whole step, a subtree, or the invariant factors of a product /
  terms of a sum grouped together), in the order the step first uses them;
* the step, the same Program with each of them replaced by an entry of the new argument
  ``pre`` (the C keeps it in the controller's state, written by init and set_params).

The arithmetic of each lifted subexpression is the same text in prepare as it was in the step,
so a lifted whole step or subtree gives the same bits; a group of terms of a sum or factors of
a product is added or multiplied in another order than before, and a division by a gain
(SymPy's z * g**-1) becomes a product with the prepared reciprocal: rounding-level differences,
within the tolerances the C is tested against CasADi with (the CasADi functions keep the full
evaluation; they are the reference).

Not lifted: the bounds of a ``Clip`` (the C's symmetric clip and the accumulations of the
adaptive updates recognise their bounds as gains, ``lower.c_nodes``), plain symbols (a load
from ``pre`` costs what a load from ``p`` or ``gains`` does) and numbers. ``pre`` is an
argument, so the lowering treats it as validated: the C checks prepare's outputs for
finiteness once, when they are written, and a step refuses (``SBTWR_ERR_NUMERIC``) a state
whose prepared values are not all finite.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import sympy as sp

from ..cse import FMax, FMin
from ..program import Arg, Clip, Out, Program

#: The arguments that are constant between two steps (init and set_params write them).
INVARIANT_ARGS = ("p", "gains")


@dataclass(frozen=True)
class Split:
    """A controller split by ``split``: its step program (with the argument ``pre``) and the
    prepare program (``p``, ``gains`` -> ``pre``); ``n`` entries of ``pre``."""

    step: Program
    prepare: Program
    n: int


def split(program: Program, name: str = "pre") -> Split | None:
    """``program`` cut into prepare + step (module docstring); None if nothing is lifted."""
    inv_args = [a for a in program.args if a.name in INVARIANT_ARGS]
    invariant: set[sp.Symbol] = {s for a in inv_args for s in a.symbols}
    defs: dict[sp.Symbol, sp.Expr] = {}  # invariant steps, by symbol
    for sym, e in program.steps:
        if e.free_symbols <= invariant:
            invariant.add(sym)
            defs[sym] = e
    lifted: dict[sp.Expr, sp.Symbol] = {}

    def lift(e: sp.Expr) -> sp.Symbol:
        hit = lifted.get(e)
        if hit is None:
            hit = sp.Symbol(f"{name}_{len(lifted)}", real=True)
            lifted[e] = hit
        return hit

    def walk(e: sp.Basic) -> sp.Basic:
        if e.is_Number or (not e.args and not isinstance(e, sp.Symbol)):
            return e
        if isinstance(e, sp.Symbol):
            return lift(e) if e in defs else e
        if e.free_symbols <= invariant:
            return lift(e)
        if isinstance(e, Clip):
            return e.func(walk(e.args[0]), *e.args[1:])
        if isinstance(e, sp.Add | sp.Mul) and not isinstance(e, FMin | FMax):
            fixed = [a for a in e.args if a.free_symbols and a.free_symbols <= invariant]
            if len(fixed) > 1:  # group the invariant terms (factors) into one entry
                rest = [walk(a) for a in e.args if a not in fixed]
                return e.func(lift(e.func(*fixed)), *rest, evaluate=False)
        new = [walk(a) for a in e.args]
        return e if all(a is b for a, b in zip(new, e.args, strict=True)) else e.func(*new)

    steps = [(sym, walk(e)) for sym, e in program.steps if sym not in defs]
    outs = [Out(o.name, o.exprs.applyfunc(walk), o.doc) for o in program.outs]
    if not lifted:
        return None
    syms = tuple(lifted.values())
    step = dataclasses.replace(
        program, args=(*program.args, Arg(name, syms, "values of p and gains alone (prepare)")),
        outs=tuple(outs), steps=tuple(steps))
    prepare = Program(
        f"{program.name}_prepare", tuple(inv_args),
        (Out(name, sp.Matrix(list(lifted)), "the step's values of p and gains alone"),),
        steps=tuple(defs.items()), doc=f"{program.name}'s invariant values",
        source=program.source)
    return Split(step, prepare, len(syms))

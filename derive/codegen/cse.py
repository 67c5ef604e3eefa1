"""Backend-neutral elimination of a ``Program``: dead steps dropped, one ``sympy.cse``, ordered.

Every target prints the result of ``eliminate`` (the C target through ``c_lower``), so the
common subexpressions are found once, in one place, as SymForce's codegen does before any
printer runs. ``eliminate``

1. keeps only the steps the outputs need;
2. replaces Min/Max by opaque binary ``FMin``/``FMax`` (SymPy's Min/Max re-sort and compare
   their arguments on every rebuild, which makes ``cse`` slow; printing is unaffected);
3. runs one ``sympy.cse`` over the kept steps and all outputs together, so a subexpression
   shared by two steps is computed once;
4. schedules: each step after the temporaries it uses, each temporary after the steps and
   temporaries it uses (depth-first from the steps in their order, so every name is defined
   before use and temporaries sit just before their first use).

Everything iterates lists in a fixed order (never a set), so the output is reproducible.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import sympy as sp

from .program import Program


class FMin(sp.Function):
    """Min as an opaque function (``fmin``): SymPy's Min re-sorts and compares its arguments
    on every rebuild, which makes ``cse`` and ``xreplace`` slow; printing is the same."""

    nargs = (2,)


class FMax(sp.Function):
    """Max as an opaque function (``fmax``); see ``FMin``."""

    nargs = (2,)


class Opaque(sp.Function):
    """The value of its argument, opaque to SymPy: the rounding error of a sum, y - ((a + y)
    - a), would otherwise simplify to 0 once the sum is substituted (Fast2Sum,
    ``derive.estimation.odometry``). C prints ``SBTWR_OPAQUE(v)`` (a volatile under
    -fassociative-math); CasADi takes the value (its SX simplifies the error to 0 itself)."""

    nargs = (1,)


def opaque_minmax(expr: sp.Basic, memo: dict[sp.Basic, sp.Basic]) -> sp.Basic:
    """``expr`` with every Min/Max replaced by nested binary FMin/FMax (argument order kept)."""
    hit = memo.get(expr)
    if hit is not None:
        return hit
    if not expr.args:
        out = expr
    else:
        args = [opaque_minmax(a, memo) for a in expr.args]
        if isinstance(expr, sp.Min | sp.Max):
            f = FMin if isinstance(expr, sp.Min) else FMax
            out = args[-1]
            for a in reversed(args[:-1]):
                out = f(a, out)
        elif all(a is b for a, b in zip(args, expr.args, strict=True)):
            out = expr
        else:
            out = expr.func(*args)
    memo[expr] = out
    return out


def numbered(prefix: str) -> Iterator[sp.Symbol]:
    """``prefix0``, ``prefix1``, ... (real symbols)."""
    k = 0
    while True:
        yield sp.Symbol(f"{prefix}{k}", real=True)
        k += 1


def ordered_symbols(expr: sp.Basic) -> list[sp.Symbol]:
    """Free symbols in first-occurrence order of a preorder walk (deterministic)."""
    seen: dict[sp.Symbol, None] = {}
    for node in sp.preorder_traversal(expr):
        if isinstance(node, sp.Symbol):
            seen.setdefault(node, None)
    return list(seen)


def needed_steps(program: Program) -> list[tuple[sp.Symbol, sp.Expr]]:
    """The steps the outputs depend on, in their original order."""
    defined = {sym: i for i, (sym, _) in enumerate(program.steps)}
    if len(defined) != len(program.steps):
        raise ValueError(f"{program.name}: a step symbol is assigned twice")
    needed: set[int] = set()
    stack = [sym for out in program.outs for e in out.exprs for sym in ordered_symbols(e)
             if sym in defined]
    while stack:
        sym = stack.pop()
        i = defined[sym]
        if i in needed:
            continue
        needed.add(i)
        stack.extend(s for s in ordered_symbols(program.steps[i][1]) if s in defined)
    return [program.steps[i] for i in sorted(needed)]


@dataclass(frozen=True)
class Eliminated:
    """A Program after ``eliminate``.

    order: every assigned symbol (kept steps and CSE temporaries) in an order where each follows
    everything it uses; assigned: symbol -> expression over arguments and earlier symbols;
    outputs: (Out name, flat index, expression) for every output element, column-major per Out;
    steps: the kept step symbols (the rest of ``order`` are temporaries).
    """

    order: tuple[sp.Symbol, ...]
    assigned: Mapping[sp.Symbol, sp.Expr]
    outputs: tuple[tuple[str, int, sp.Expr], ...]
    steps: tuple[sp.Symbol, ...]


def eliminate(program: Program, temp_prefix: str = "cse") -> Eliminated:
    """Steps 1-4 of the module docstring for ``program``."""
    memo: dict[sp.Basic, sp.Basic] = {}
    steps = [(sym, opaque_minmax(e, memo)) for sym, e in needed_steps(program)]
    step_syms = [sym for sym, _ in steps]
    outputs: list[tuple[str, int, sp.Expr]] = []
    for out in program.outs:
        flat = out.exprs.T.reshape(1, out.exprs.rows * out.exprs.cols)  # column-major
        outputs += [(out.name, k, opaque_minmax(e, memo)) for k, e in enumerate(flat)]

    exprs = [e for _, e in steps] + [e for _, _, e in outputs]
    replacements, reduced = sp.cse(exprs, symbols=numbered(temp_prefix), order="none")
    replacements, reduced = _inline_conditions(replacements, reduced)
    assigned: dict[sp.Symbol, sp.Expr] = dict(replacements)
    for sym, e in zip(step_syms, reduced[:len(steps)], strict=True):
        assigned[sym] = e
    reduced_out = reduced[len(steps):]
    order = schedule(step_syms, reduced_out, assigned)
    return Eliminated(
        order=tuple(order),
        assigned=assigned,
        outputs=tuple((name, k, e) for (name, k, _), e in zip(outputs, reduced_out,
                                                                strict=True)),
        steps=tuple(step_syms),
    )


def _inline_conditions(replacements: list[tuple[sp.Symbol, sp.Expr]], reduced: list[sp.Expr]
                       ) -> tuple[list[tuple[sp.Symbol, sp.Expr]], list[sp.Expr]]:
    """Put conditions (relationals, and/or) that ``cse`` pulled out back where they are used:
    a value is a real number in every target, a condition is not."""
    conditions: dict[sp.Symbol, sp.Basic] = {}
    kept: list[tuple[sp.Symbol, sp.Expr]] = []
    for sym, expr in replacements:
        expr = expr.xreplace(conditions) if conditions else expr
        if isinstance(expr, sp.logic.boolalg.Boolean) and not expr.is_Atom:
            conditions[sym] = expr
        else:
            kept.append((sym, expr))
    if not conditions:
        return replacements, reduced
    return kept, [e.xreplace(conditions) for e in reduced]


def schedule(step_syms: list[sp.Symbol], outs: list[sp.Expr],
             assigned: Mapping[sp.Symbol, sp.Expr]) -> list[sp.Symbol]:
    """Assigned symbols in an order where each follows everything it uses."""
    order: list[sp.Symbol] = []
    done: set[sp.Symbol] = set()
    active: set[sp.Symbol] = set()

    def visit(sym: sp.Symbol) -> None:
        if sym in done:
            return
        if sym in active:
            raise ValueError(f"cyclic definition through {sym}")
        active.add(sym)
        for dep in ordered_symbols(assigned[sym]):
            if dep in assigned:
                visit(dep)
        active.discard(sym)
        done.add(sym)
        order.append(sym)

    for sym in step_syms:
        visit(sym)
    for e in outs:
        for dep in ordered_symbols(e):
            if dep in assigned:
                visit(dep)
    return order

"""The FBFN step on its active rules in the C: a lowered body cut into one block per rule.

``mark`` turns each membership step Phi_i = exp(-s_i) of ``Program.truncation`` into
``RuleMembership(exp(-s_i), s_i, T)`` (before ``prepare.split``, which lifts T, a function of
the gains, into ``pre``: computed at init and set_params). After lowering, ``blocks`` moves
every statement that depends on exactly one membership into that rule's block:

    if (SBTWR_RULE_ACTIVE(s_i, T)) { Phi_i, the rule's updates, W_i Phi_i }
    else { theta_next[k] = theta[k], theta_next_lo[k] = theta_lo[k] for the rule's k }

Statements that depend on no membership (the rule's distance d2_i and exponent s_i, the
network's factors shared by all rules) stay before the blocks; those on several (the output
sum) after them. A block's values used after it (the terms W_i Phi_i of the output) are
declared 0 before it: a skipped rule's membership counts as 0 (the neglected part is bounded,
``derive.control.truncation``). The test is !(s > T), so a NaN exponent keeps the rule active
and reaches the output checks as in the full evaluation. The tests are made only with
``-DSBTWR_ACTIVE_RULES``; by default every test is true (the compiler drops the else branches):
the full evaluation, the paper's (the choice measured in BENCHMARKS.md, section 2).
"""

from __future__ import annotations

import dataclasses
import re

import sympy as sp

from ..program import Program
from .lower import CBody, RuleMembership, Statement

_IDENT = re.compile(r"[A-Za-z_][0-9A-Za-z_]*")
_PRODUCT = re.compile(r"[A-Za-z_][0-9A-Za-z_]*( \* [A-Za-z_][0-9A-Za-z_]*)*")
_OUTPUT = re.compile(r"([A-Za-z_][0-9A-Za-z_]*)\[(\d+)\]")


def mark(program: Program) -> Program:
    """``program`` with its truncated memberships as ``RuleMembership`` nodes."""
    if not program.truncation:
        return program
    rules = {phi: (s_i, t) for phi, s_i, t in program.truncation}
    steps = []
    for sym, e in program.steps:
        if sym in rules:
            s_i, t = rules[sym]
            if sp.simplify(e - sp.exp(-s_i)) != 0:
                raise ValueError(f"{program.name}: membership {sym} is not exp(-{s_i}): {e}")
            e = RuleMembership(e, s_i, t)
        steps.append((sym, e))
    return dataclasses.replace(program, steps=tuple(steps))


@dataclasses.dataclass
class _Block:
    """One rule's statements, its membership first."""

    rule: int
    statements: list[Statement]


def _rules_of(statements: tuple[Statement, ...]) -> list[frozenset[int]]:
    """The memberships each statement depends on (through the locals its code names)."""
    of: dict[str, frozenset[int]] = {}
    out: list[frozenset[int]] = []
    n = 0
    for st in statements:
        if st.test:
            deps = frozenset((n,))
            n += 1
        else:
            deps = frozenset().union(*(of.get(i, frozenset()) for i in _IDENT.findall(st.code)))
        if st.local:
            of[st.target] = deps
        out.append(deps)
    return out


def _needed(statements: tuple[Statement, ...], deps: list[frozenset[int]]
            ) -> dict[int, set[str]]:
    """Per rule, the shared locals its block uses, directly or through other shared locals."""
    shared = {st.target: set(_IDENT.findall(st.code))
              for st, d in zip(statements, deps, strict=True) if st.local and not d}
    out: dict[int, set[str]] = {}
    for st, d in zip(statements, deps, strict=True):
        if len(d) == 1:
            out.setdefault(next(iter(d)), set()).update(_IDENT.findall(st.code))
    for names in out.values():
        todo = [n for n in names if n in shared]
        while todo:
            for m in shared[todo.pop()]:
                if m in shared and m not in names:
                    names.add(m)
                    todo.append(m)
    return out


def _group(statements: tuple[Statement, ...]) -> list[Statement | _Block]:
    """Statements and rule blocks in an order that defines every name before its use: a
    shared statement met inside a block goes before it if the block needs it, else after it
    (so the next rule's distance is not live across this rule's updates)."""
    deps_of = _rules_of(statements)
    needed = _needed(statements, deps_of)
    items: list[Statement | _Block] = []
    pending: list[Statement] = []  # shared statements to place after the open block
    for st, deps in zip(statements, deps_of, strict=True):
        last = items[-1] if items else None
        if not deps and isinstance(last, _Block):
            if st.target in needed.get(last.rule, ()):
                items.insert(len(items) - 1, st)
            else:
                pending.append(st)
            continue
        if len(deps) == 1 and not st.test and isinstance(last, _Block) and last.rule in deps:
            last.statements.append(st)
            continue
        items += pending
        pending = []
        if len(deps) == 1 and st.test:
            items.append(_Block(next(iter(deps)), [st]))
        elif len(deps) == 1:
            raise ValueError(f"a statement of rule {set(deps)} outside its block: {st.target}")
        else:
            items.append(st)
    return items + pending


def _copies(block: _Block, body: CBody) -> tuple[tuple[str, str], ...]:
    """(output, input) elements a skipped rule keeps: theta's and theta_lo's of its updates."""
    comp = body.compensated
    out: list[tuple[str, str]] = []
    for st in block.statements:
        if st.local:
            continue
        m = _OUTPUT.fullmatch(st.target)
        if comp is None or m is None or m.group(1) != comp.out or not st.checked:
            raise ValueError(f"rule block writes {st.target}, not an accumulated theta_next")
        k = m.group(2)
        out += [(f"{comp.out}[{k}]", f"{comp.arg}[{k}]"),
                (f"{comp.lo_out}[{k}]", f"{comp.lo_in}[{k}]")]
    return tuple(out)


def _sums(items: list[Statement | _Block]) -> dict[str, tuple[str, list[str]]]:
    """Shared sums of the blocks' values (a network's output, sum_i W_i Phi_i): term -> (sum
    target, its terms in block order), for statements whose code adds one value of each of
    several blocks (SymPy prints the terms in its own order; the running sum adds them rule by
    rule, a rounding-level change of the sum)."""
    owner = {st.target: k for k, item in enumerate(items) if isinstance(item, _Block)
             for st in item.statements if st.local}
    out: dict[str, tuple[str, list[str]]] = {}
    for item in items:
        if isinstance(item, _Block) or not item.local or item.guard:
            continue
        terms = item.code.split(" + ")
        where = [owner.get(n, -1) for n in terms]
        if len(terms) > 1 and min(where) >= 0 and len(set(where)) == len(where):
            ordered = [n for _, n in sorted(zip(where, terms, strict=True))]
            out.update({n: (item.target, ordered) for n in terms})
    return out


def blocks(body: CBody) -> CBody:
    """``body`` with a block per rule (module docstring); unchanged without memberships.

    A sum of one value per block (the output) becomes a running sum inside the blocks, set by
    the first rule's term and added to by the others rule by rule; a skipped rule adds nothing
    (its term is 0)."""
    if not any(st.test for st in body.statements):
        return body
    items = _group(body.statements)
    sums = _sums(items)
    used_after: list[set[str]] = []
    seen: set[str] = set()
    for item in reversed(items):
        used_after.append(set(seen))
        sts = item.statements if isinstance(item, _Block) else [item]
        for st in sts:
            if st.target not in {target for target, _ in sums.values()}:
                seen.update(_IDENT.findall(st.code))
    used_after.reverse()
    out: list[Statement] = []
    started: set[str] = set()
    for item, later in zip(items, used_after, strict=True):
        if not isinstance(item, _Block):
            if item.target not in {target for target, _ in sums.values()}:
                out.append(item)
            continue
        phi = item.statements[0]
        exported = [st for st in item.statements if st.local and st.target in later]
        for st in exported:
            # counted as 0 when skipped: only a product with the membership may leave
            if not (_PRODUCT.fullmatch(st.code) and phi.target in st.code.split(" * ")):
                raise ValueError(f"rule value {st.target} = {st.code} is not a product with "
                                 f"{phi.target}")
            out.append(Statement(st.target, "SBTWR_R(0.0)", 0, True, kind="declare"))
        for st in item.statements:
            if st.target in sums and sums[st.target][0] not in started:
                started.add(sums[st.target][0])
                out.append(Statement(sums[st.target][0], "SBTWR_R(0.0)", 0, True,
                                     kind="declare"))
        out.append(Statement(phi.target, "", 0, True, kind="if", test=phi.test))
        names = {st.target for st in exported}
        for st in item.statements:
            out.append(dataclasses.replace(st, depth=1, test=(),
                                           kind="assign" if st.target in names else ""))
            if st.target in sums:
                target, terms = sums[st.target]
                code = st.target if st.target == terms[0] else f"{target} + {st.target}"
                out.append(Statement(target, code, 1, True, kind="assign", depth=1))
        out.append(Statement(phi.target, "", 0, True, kind="else",
                             copies=_copies(item, body)))
    return dataclasses.replace(body, statements=tuple(out))

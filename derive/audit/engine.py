"""Derived against printed: a computed verdict for every printed expression.

For each printed quantity the audit decides, by computation only:

* ``matches``: printed - derived is identically zero (checked symbolically, with sin/cos of each
  angle reduced modulo sin^2 + cos^2 = 1, and numerically at random points);
* ``sign error``: flipping the sign of the whole expression, or of one or two summands of one of
  its sums (as the print groups them), makes it match;
* ``wrong symbol``: replacing one symbol by another that the derived expression uses
  (everywhere, as an exchange of two symbols, or inside one summand of one of its sums) makes
  it match;
* ``missing factor``: multiplying the whole expression, or one term, by a monomial makes it match;
* ``garbled``: no single such edit repairs it. When two edits (a wrong symbol of like dimension
  followed by a sign flip or a missing factor) repair it, the repair is reported; otherwise the
  corrected expression is the derived one.

A candidate edit must give the derived expression's dimension before it is evaluated.

Every candidate edit is screened numerically at random points (30 significant digits, random
parameters, not Table I, so coincidences of Table I values cannot pass) and the accepted one is
confirmed symbolically. Each record also carries the printed and derived values at three sample
states with Table I parameters and whether the printed form is dimensionally consistent.

Rows that use a grouping symbol (D_alpha, G_alpha, K_alpha, H_bar) are evaluated with the derived
grouping, so each row audits its own expression only; the groupings have rows of their own.
"""

from __future__ import annotations

import itertools
import random
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp

from ..model import symbols as s
from .dimensions import dimension_or_none, format_dim

VERDICTS = ("matches", "sign error", "wrong symbol", "missing factor", "garbled")

# Three sample states (x, y, theta, alpha, omega_alpha, v, omega) reported with Table I values.
SAMPLE_STATES: tuple[tuple[float, ...], ...] = (
    (0.0, 0.0, 0.3, 0.1, 0.3, 0.5, 0.4),
    (1.0, -2.0, -1.1, -0.35, -1.2, 1.5, -0.8),
    (-0.5, 0.7, 2.0, 0.8, 2.0, -0.7, 1.5),
)


@dataclass(frozen=True)
class Verdict:
    """Outcome of classifying one printed expression against its derived counterpart."""

    verdict: str
    repair: str
    corrected: sp.Expr
    symbolic_zero: bool  # printed - derived simplifies to zero


@dataclass(frozen=True)
class Record:
    """One audit row, as written to model_check.json."""

    equation: str
    quantity: str
    verdict: str
    printed: str
    derived: str
    corrected: str | None
    repair: str
    printed_latex: str
    derived_latex: str
    corrected_latex: str | None
    printed_values: tuple[float, ...]
    derived_values: tuple[float, ...]
    dimension_printed: str
    dimension_derived: str
    symbolic_difference_zero: bool
    marks: tuple[str, ...]

    def as_json(self) -> dict[str, object]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def _trig_atoms(expr: sp.Expr) -> list[sp.Expr]:
    args = {a.args[0] for a in expr.atoms(sp.sin, sp.cos)}
    return sorted(args, key=sp.default_sort_key)


def is_zero_symbolic(expr: sp.Expr) -> bool:
    """Exact zero test for rational functions of sin/cos of symbolic angles.

    sin(k a), cos(k a) are expanded, each angle's sin and cos become polynomial variables S, C
    and the numerator is reduced modulo S^2 + C^2 - 1 (a Groebner basis for independent angles).
    Any other function of the symbols (|N|, min/max, atan2, ...) is first taken as an opaque
    value: zero for every value is zero for its own. Otherwise the expression is evaluated in
    exact rationals at points that satisfy the symbols' assumptions (each angle at a rational
    point of the unit circle): a non-zero value there proves it non-zero. Only when neither
    decides does ``simplify`` (a minute on the motor model's energy balance, where this takes a
    second).
    """
    e = sp.expand_trig(sp.sympify(expr))
    reps: dict[sp.Expr, sp.Symbol] = {}
    relations = []
    for i, a in enumerate(_trig_atoms(e)):
        S, C = sp.symbols(f"_S{i} _C{i}")
        reps[sp.sin(a)] = S
        reps[sp.cos(a)] = C
        relations.append((a, S, C))
    e = e.xreplace(reps)
    functions = e.atoms(sp.Function)
    if _reduced_numerator(e.xreplace({f: sp.Dummy() for f in functions}), relations) == 0:
        return True
    if not functions:
        return False
    if _nonzero_somewhere(e, relations):
        return False
    return sp.simplify(sp.sympify(expr)) == 0


def _reduced_numerator(e: sp.Expr, relations: Sequence[tuple[sp.Expr, sp.Symbol, sp.Symbol]]
                       ) -> sp.Expr:
    """The numerator of ``e`` expanded and reduced modulo S^2 + C^2 - 1 for each angle."""
    num, _ = sp.fraction(sp.together(e))
    num = sp.expand(num)
    for _, S, C in relations:
        if num == 0:
            break
        num = sp.expand(sp.rem(num, C**2 + S**2 - 1, C))
    return num


def _nonzero_somewhere(e: sp.Expr, relations: Sequence[tuple[sp.Expr, sp.Symbol, sp.Symbol]],
                       tries: int = 3) -> bool:
    """Whether ``e`` (sin/cos of each angle replaced by S, C) is a non-zero rational at one of
    ``tries`` random exact points: every other symbol a rational allowed by its assumptions,
    each angle's (S, C) = (2 t, 1 - t^2) / (1 + t^2). A proof only where the angles are
    distinct symbols (independent); False when it cannot tell (a zero at a point proves
    nothing)."""
    angles = [a for a, _, _ in relations]
    if not all(isinstance(a, sp.Symbol) for a in angles):
        return False
    rng = random.Random(20261225)
    trig = {S for _, S, _ in relations} | {C for _, _, C in relations}
    free = sorted(e.free_symbols - trig, key=sp.default_sort_key)
    for _ in range(tries):
        point: dict[sp.Expr, sp.Expr] = {}
        for sym in free:
            if sym.is_integer:
                v: sp.Expr = sp.Integer(rng.randint(2, 9))
            else:
                v = sp.Rational(rng.randint(11, 97), rng.randint(11, 97))
            point[sym] = -v if sym.is_negative or sym.is_nonpositive else v
        for _, S, C in relations:
            t = sp.Rational(rng.randint(1, 30), rng.randint(31, 60))
            point[S], point[C] = 2 * t / (1 + t**2), (1 - t**2) / (1 + t**2)
        value = e.xreplace(point)
        if value.is_Rational and value != 0:
            return True
    return False


class Probe:
    """Numeric evaluation at random points, with derived groupings evaluated at each point."""

    def __init__(
        self,
        groupings: Mapping[sp.Symbol, sp.Expr],
        extra_symbols: Sequence[sp.Symbol] = (),
        n_points: int = 4,
        seed: int = 20261213,
    ) -> None:
        rng = random.Random(seed)
        self.points: list[dict[sp.Symbol, sp.Float]] = []
        for _ in range(n_points):
            pt: dict[sp.Symbol, sp.Float] = {}
            # The paper's parameters; the rotor entries at their defaults (J_m = 0: the paper).
            for p in s.BODY_PARAMS:
                pt[p.symbol] = sp.Float(p.value * rng.uniform(0.6, 1.7), 30)
            for p in s.PARAMS[len(s.BODY_PARAMS):]:
                pt[p.symbol] = sp.Float(p.value, 30)
            for sym in (*s.STATE, *s.INPUT, s.C_theta, s.C_y, *extra_symbols):
                pt[sym] = sp.Float(rng.uniform(-1.3, 1.3), 30)
            for gsym, gexpr in groupings.items():
                pt[gsym] = sp.Float(sp.N(gexpr.xreplace(pt), 30), 30)
            self.points.append(pt)

    def values(self, expr: sp.Expr) -> list[sp.Float]:
        out = []
        for pt in self.points:
            val = sp.N(sp.sympify(expr).xreplace(pt), 30)
            if not val.is_number:
                raise ValueError(f"expression has symbols the probe does not know: {val}")
            out.append(val)
        return out

    def equal(self, a: sp.Expr, b_values: Sequence[sp.Float]) -> bool:
        try:
            va = self.values(a)
        except (ValueError, TypeError, ZeroDivisionError):
            return False
        for x, y in zip(va, b_values, strict=True):
            if not (x.is_finite and y.is_finite):
                return False
            if abs(x - y) > sp.Float("1e-18") * (1 + abs(x) + abs(y)):
                return False
        return True


def _pure_factor(ratio: sp.Expr) -> bool:
    """A nontrivial monomial, or the reciprocal of one (a factor dropped or added).

    ``ratio`` comes from ``cancel``, so numerator and denominator are expanded polynomials: a
    monomial is a single term.
    """
    if ratio.is_Number:
        return ratio not in (1, -1) and ratio != 0
    num, den = sp.fraction(ratio)
    single = all(len(sp.Add.make_args(sp.expand(e))) == 1 for e in (num, den))
    return single and (num.is_Number or den.is_Number)


def _fmt(e: sp.Expr) -> str:
    return sp.sstr(e)


def _summands(expr: sp.Expr) -> list[tuple[sp.Expr, tuple[sp.Expr, ...]]]:
    """Every sum in the expression tree with its summands, as the print groups them."""
    seen: set[sp.Expr] = set()
    out = []
    for node in sp.preorder_traversal(expr):
        if node.is_Add and node not in seen:
            seen.add(node)
            out.append((node, node.args))
    return out


def _replace_summands(expr: sp.Expr, node: sp.Expr, new: Mapping[int, sp.Expr]) -> sp.Expr:
    """``expr`` with the summands of one sum ``node`` at the given positions replaced."""
    args = [new.get(k, t) for k, t in enumerate(node.args)]
    return expr.xreplace({node: sp.Add(*args)})


class _Search:
    def __init__(self, printed: sp.Expr, derived: sp.Expr, pool: Sequence[sp.Symbol], probe: Probe):
        self.P = printed
        self.Dv = derived
        self.target = probe.values(derived)
        self.dim, _ = dimension_or_none(derived)
        self.probe = probe
        # A wrong symbol is replaced by one the derived expression uses (or the print's own,
        # for exchanges); the pool only limits that set.
        near = derived.free_symbols | printed.free_symbols
        self.pool = sorted(set(pool) & near, key=sp.default_sort_key)
        self.top_terms = list(sp.Add.make_args(printed))

    def ok(self, cand: sp.Expr) -> bool:
        if dimension_or_none(cand)[0] != self.dim:
            return False
        return self.probe.equal(cand, self.target)

    def _replacements(self, a: sp.Symbol, like_only: bool) -> list[sp.Symbol]:
        da = dimension_or_none(a)[0]
        same = [b for b in self.pool if b != a and dimension_or_none(b)[0] == da]
        if like_only:
            return same
        return same + [b for b in self.pool if b != a and b not in same]

    def substitutions(self, like_only: bool = False) -> Iterator[tuple[sp.Expr, str]]:
        """One wrong symbol: everywhere, as an exchange, or inside one summand of a sum."""
        syms = sorted(self.P.free_symbols, key=sp.default_sort_key)
        for a in syms:
            for b in self._replacements(a, like_only):
                yield self.P.xreplace({a: b}), f"{a} -> {b}"
        for a, b in itertools.combinations(syms, 2):
            if not like_only or dimension_or_none(a)[0] == dimension_or_none(b)[0]:
                yield self.P.xreplace({a: b, b: a}), f"{a} <-> {b}"
        for node, args in _summands(self.P):
            for k, t in enumerate(args):
                for a in sorted(t.free_symbols, key=sp.default_sort_key):
                    for b in self._replacements(a, like_only):
                        yield (_replace_summands(self.P, node, {k: t.xreplace({a: b})}),
                               f"{a} -> {b} in the summand {_fmt(t)} of {_fmt(node)}")

    def sign_flips(self, Q: sp.Expr) -> Iterator[tuple[sp.Expr, str]]:
        yield -Q, "sign of the whole expression"
        for node, args in _summands(Q):
            for k, t in enumerate(args):
                yield _replace_summands(Q, node, {k: -t}), f"sign of {_fmt(t)} in {_fmt(node)}"
            for (k1, t1), (k2, t2) in itertools.combinations(enumerate(args), 2):
                yield (_replace_summands(Q, node, {k1: -t1, k2: -t2}),
                       f"signs of {_fmt(t1)} and {_fmt(t2)} in {_fmt(node)}")

    def factors(self, Q: sp.Expr) -> Iterator[tuple[sp.Expr, str]]:
        if Q != 0:
            ratio = sp.cancel(sp.together(self.Dv / Q))
            if _pure_factor(ratio):
                yield Q * ratio, f"missing factor {_fmt(ratio)}"
        terms = list(sp.Add.make_args(Q))
        if len(terms) > 1:
            for t in terms:
                ratio = sp.cancel(sp.together((self.Dv - (Q - t)) / t))
                if _pure_factor(ratio):
                    yield Q - t + t * ratio, f"missing factor {_fmt(ratio)} in the term {_fmt(t)}"

    def first(self, cands: Iterator[tuple[sp.Expr, str]]) -> tuple[sp.Expr, str] | None:
        for cand, why in cands:
            if self.ok(cand) and is_zero_symbolic(cand - self.Dv):
                return cand, why
        return None


def classify(
    printed: sp.Expr,
    derived: sp.Expr,
    pool: Sequence[sp.Symbol],
    probe: Probe,
    expand_groupings: Callable[[sp.Expr], sp.Expr] = lambda e: e,
) -> Verdict:
    """Computed verdict for ``printed`` against ``derived`` (see the module docstring).

    ``expand_groupings`` replaces grouping symbols by their derived expressions for the final
    symbolic zero test; candidate repairs are compared with ``derived`` as given.
    """
    zero = is_zero_symbolic(expand_groupings(printed - derived))
    search = _Search(printed, derived, pool, probe)
    if zero or search.ok(printed):
        if not zero:
            zero = is_zero_symbolic(expand_groupings(printed - derived))
        if zero:
            return Verdict("matches", "", printed, True)
    levels: list[tuple[str, Iterator[tuple[sp.Expr, str]]]] = [
        ("sign error", search.sign_flips(printed)),
        ("wrong symbol", search.substitutions()),
        ("missing factor", search.factors(printed)),
    ]
    for verdict, cands in levels:
        hit = search.first(cands)
        if hit is not None:
            return Verdict(verdict, hit[1], hit[0], False)
    # Two edits: a like-for-like wrong symbol, then a sign flip or a missing factor.
    for cand, why in search.substitutions(like_only=True):
        second = itertools.chain(((-cand, "sign of the whole expression"),),
                                 search.factors(cand))
        hit = search.first((c, f"{why}; {w}") for c, w in second)
        if hit is not None:
            return Verdict("garbled", hit[1], hit[0], False)
    return Verdict("garbled", "no single or double edit repairs it", derived, False)


def numeric_at_samples(
    expr: sp.Expr, groupings: Mapping[sp.Symbol, sp.Expr], extra: Mapping[sp.Symbol, float]
) -> tuple[float, ...]:
    """Values of ``expr`` at SAMPLE_STATES with Table I parameters (groupings evaluated)."""
    out = []
    for st in SAMPLE_STATES:
        pt: dict[sp.Symbol, sp.Expr] = {k: sp.Float(v, 30) for k, v in s.TABLE_I.items()}
        pt.update({sym: sp.Float(val, 30) for sym, val in zip(s.STATE, st, strict=True)})
        pt.update({k: sp.Float(v, 30) for k, v in extra.items()})
        for gsym, gexpr in groupings.items():
            pt[gsym] = sp.N(gexpr.xreplace(pt), 30)
        out.append(float(sp.N(sp.sympify(expr).xreplace(pt), 20)))
    return tuple(out)


def make_record(
    equation: str,
    quantity: str,
    printed: sp.Expr,
    derived: sp.Expr,
    verdict: Verdict,
    groupings: Mapping[sp.Symbol, sp.Expr],
    marks: Sequence[str] = (),
    extra: Mapping[sp.Symbol, float] | None = None,
) -> Record:
    """Assemble an audit row: forms, values at the sample states, dimensions."""
    extra = extra or {}
    dp, why_p = dimension_or_none(printed)
    dd, _ = dimension_or_none(derived)
    dim_note = format_dim(dp) + (f" ({why_p})" if dp is None else "")
    wrong = verdict.verdict != "matches"
    return Record(
        equation=equation,
        quantity=quantity,
        verdict=verdict.verdict,
        printed=_fmt(printed),
        derived=_fmt(derived),
        corrected=_fmt(verdict.corrected) if wrong else None,
        repair=verdict.repair,
        printed_latex=sp.latex(printed),
        derived_latex=sp.latex(derived),
        corrected_latex=sp.latex(verdict.corrected) if wrong else None,
        printed_values=numeric_at_samples(printed, groupings, extra),
        derived_values=numeric_at_samples(derived, groupings, extra),
        dimension_printed=dim_note,
        dimension_derived=format_dim(dd),
        symbolic_difference_zero=verdict.symbolic_zero,
        marks=tuple(marks),
    )


def audit_items(
    items: Sequence[Any],
    derived_of: Callable[[Any], sp.Expr],
    groupings: Mapping[sp.Symbol, sp.Expr],
    pool: Sequence[sp.Symbol],
    extra_symbols: Sequence[sp.Symbol] = (),
) -> list[Record]:
    """One record per printed item (``derive.audit.paper.Printed``), each with a computed verdict.

    ``derived_of(item)`` is the derived counterpart; a matrix item (like f1) is compared as a
    whole and reported entry by entry. ``extra_symbols`` are the controller quantities the
    probe draws at random; their values at its first point are used at the sample states.
    """
    probe = Probe(groupings, extra_symbols=extra_symbols)
    extra = {sym: float(probe.points[0][sym]) for sym in (*extra_symbols, s.C_theta, s.C_y)}

    def expand(e: sp.Expr) -> sp.Expr:
        return e.xreplace(groupings)

    records = []
    for item in items:
        derived = derived_of(item)
        if isinstance(item.expr, sp.MatrixBase):
            ok = all(is_zero_symbolic(d) for d in (item.expr - derived).applyfunc(expand))
            verdict = Verdict("matches" if ok else "garbled", "", derived, ok)
            records += [make_record(item.equation, f"{item.quantity}[{k + 1}]", item.expr[k],
                                    derived[k], verdict, groupings, item.marks, extra)
                        for k in range(item.expr.shape[0])]
            continue
        verdict = classify(item.expr, derived, pool, probe, expand)
        records.append(make_record(item.equation, item.quantity, item.expr, derived, verdict,
                                   groupings, item.marks, extra))
    return records

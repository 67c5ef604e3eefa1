"""A ``Program`` lowered to flat C statements: the shared elimination, then names and guards.

The Program's steps are ordered assignments whose expressions may use earlier steps. Lowering

1-3. ``derive.codegen.cse.eliminate`` (shared by every target): dead steps dropped (an unused
   ``const`` local would be a warning), one ``sympy.cse`` over the kept steps and all outputs,
   scheduled so every name is defined before use;
4. names every assigned symbol with a unique C identifier;
5. collects the *guards*: values whose non-finiteness an operation would hide (the arguments of
   ``Min``/``Max``, which print as ``fmin``/``fmax`` and drop a NaN, the operands of conditions
   and of ``sign``, and those of ``atan2``, which maps an infinity to a finite angle, unless
   they are bounded: sin, cos, tanh). A guard that is not already a named value gets a
   temporary of its own. The step function checks
   every guard and every output for finiteness before committing.

Before 1-3, ``c_nodes`` rewrites two forms into C-only nodes (the CasADi target never sees
them; it prints the Program as derived):

* ``Clip(z, -b, b)`` -> ``ClipSym(z, b)``: one bit-pattern comparison (|z| <= b) in the C;
* an adaptive update ``theta_next[k] = Clip(theta[k] + d, lo, hi)`` (or ``theta[k] + d``, the
  projected or plain explicit Euler step) -> ``Accumulate``: the C keeps theta as a (hi, lo)
  pair and adds d with a compensated (Fast2Sum) addition, so increments far below the
  resolution of sbtwr_real are not lost (in float, most of the FBFN's are). Only the C needs it:
  the runtime evaluates the CasADi functions in double, where the increments of the derived
  laws are far above the resolution, and SX would simplify the error term
  ``y - ((hi + y) - hi)`` to 0 anyway.

Everything iterates lists in a fixed order (never a set), so the output is reproducible.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp

from ..cse import FMax, FMin, eliminate, numbered, opaque_minmax, ordered_symbols
from ..program import Arg, Clip, Out, Program
from .printer import SbtwrCPrinter

__all__ = ["CBody", "FMax", "FMin", "RuleMembership", "Statement", "c_identifier", "lower",
           "opaque_minmax", "without_output"]

C_KEYWORDS = frozenset("""
    auto break case char const continue default do double else enum extern float for goto if
    inline int long register restrict return short signed sizeof static struct switch typedef
    union unsigned void volatile while _Bool _Complex _Imaginary
    """.split())
# Names a local must not shadow: <math.h>, <stdint.h>, <stddef.h> identifiers used by the C.
RESERVED = C_KEYWORDS | frozenset("""
    sin cos tan asin acos atan atan2 sinh cosh tanh exp log sqrt pow fabs fmin fmax isfinite
    sinf cosf tanf asinf acosf atanf atan2f sinhf coshf tanhf expf logf sqrtf powf fabsf fminf
    fmaxf size_t NULL ok status state i guard
    """.split())



_GUARDED_TYPES: tuple[type, ...] = (FMin, FMax, sp.sign, sp.atan2)


class ClipSym(sp.Function):
    """clip(z, -b, b) for b >= 0 (C only, ``c_nodes``): ``sbtwr_clip_sym(z, b, &bad)``."""

    nargs = (2,)


class Accumulate(sp.Function):
    """Accumulate(hi, lo, d, lower, upper, k): the projected Euler step clip(hi + lo + d,
    lower, upper) of an adaptive parameter kept as a (hi, lo) pair (C only, ``c_nodes``);
    prints as ``sbtwr_accumulate(hi, lo, d, lower, upper, &<out>_lo[k], &bad)``, which returns
    the new hi and writes the new lo. ``lower``/``upper`` are None-free: an unprojected step
    uses -inf/+inf (``AccumulateFree``)."""

    nargs = (6,)


class AccumulateSym(sp.Function):
    """AccumulateSym(hi, lo, d, b, k): as ``Accumulate`` on [-b, b]."""

    nargs = (5,)


class AccumulatePos(sp.Function):
    """As ``Accumulate`` where lower > 0 is guaranteed (a gain the init validates positive):
    positive floats order like their bit patterns, so the range test needs no key transform."""

    nargs = (6,)


class RuleMembership(sp.Function):
    """RuleMembership(phi, s, T): the value phi of a rule the C may skip when s > T
    (``Program.truncation``; C only: ``derive.codegen.c.rules`` builds the blocks). Prints as
    phi; the statement carries the test."""

    nargs = (3,)


class AccumulateFree(sp.Function):
    """AccumulateFree(hi, lo, d, k): as ``Accumulate`` without projection."""

    nargs = (4,)


@dataclass(frozen=True)
class Compensated:
    """An adaptive argument whose update the C accumulates in a (hi, lo) pair: the argument
    (``theta``) and output (``theta_next``) names and their length. The C function takes two
    more arrays, ``<arg>_lo`` (in) and ``<out>_lo`` (out)."""

    arg: str
    out: str
    n: int

    @property
    def lo_in(self) -> str:
        return f"{self.arg}_lo"

    @property
    def lo_out(self) -> str:
        return f"{self.out}_lo"


def _symmetric_clips(expr: sp.Basic) -> sp.Basic:
    """Every Clip(z, -b, b) of ``expr`` as ClipSym(z, b)."""
    clips = [c for c in sp.preorder_traversal(expr) if isinstance(c, Clip)]
    if not clips:
        return expr
    rep = {}
    for c in clips:
        z, lo, hi = c.args
        if sp.simplify(lo + hi) == 0 and not (hi.is_number and hi < 0):
            rep[c] = ClipSym(_symmetric_clips(z), hi)
    return expr.xreplace(rep) if rep else expr


def _accumulation(expr: sp.Expr, hi: sp.Symbol, lo: sp.Symbol, k: int,
                  positive: frozenset[sp.Symbol] = frozenset()) -> sp.Expr | None:
    """``expr`` (clip(hi + d, .., ..), ClipSym(hi + d, b) or hi + d) as an Accumulate node."""
    inner, bounds = expr, None
    if isinstance(expr, ClipSym):
        inner, bounds = expr.args[0], ("sym", expr.args[1])
    elif isinstance(expr, Clip):
        inner, bounds = expr.args[0], ("box", expr.args[1], expr.args[2])
    if not (isinstance(inner, sp.Add) and hi in inner.args):
        return None
    d = inner - hi
    if d.has(lo):
        return None
    kk = sp.Integer(k)
    if bounds is None:
        return AccumulateFree(hi, lo, d, kk)
    if bounds[0] == "sym":
        return AccumulateSym(hi, lo, d, bounds[1], kk)
    lower, upper = bounds[1], bounds[2]
    if all(b in positive or (b.is_number and b > 0) for b in (lower, upper)):
        return AccumulatePos(hi, lo, d, lower, upper, kk)
    return Accumulate(hi, lo, d, lower, upper, kk)


def c_nodes(program: Program, positive: frozenset[sp.Symbol] = frozenset()
            ) -> tuple[Program, Compensated | None]:
    """``program`` with the C-only nodes of the module docstring, and its compensated
    argument (None if it has no adaptive update in the Euler-step form). ``positive``: the
    symbols validated > 0 before evaluation (a box with positive bounds has a cheaper test)."""
    steps = [(sym, _symmetric_clips(e)) for sym, e in program.steps]
    outs = [Out(o.name, o.exprs.applyfunc(_symmetric_clips), o.doc) for o in program.outs]
    args = program.args
    theta, nxt = program.arg("theta"), program.out("theta_next")
    comp = None
    if theta is not None and nxt is not None:
        lo_syms = tuple(sp.Symbol(f"{s.name}__lo", real=True) for s in theta.symbols)
        index = {sym: i for i, (sym, _) in enumerate(steps)}
        flat = list(nxt.exprs.T.reshape(1, nxt.exprs.rows * nxt.exprs.cols))
        new_flat, done = list(flat), 0
        for k, (e, hi, lo) in enumerate(zip(flat, theta.symbols, lo_syms, strict=True)):
            if isinstance(e, sp.Symbol) and e in index:
                i = index[e]
                acc = _accumulation(steps[i][1], hi, lo, k, positive)
                if acc is not None:
                    steps[i] = (e, acc)
                    done += 1
            else:
                acc = _accumulation(e, hi, lo, k, positive)
                if acc is not None:
                    new_flat[k] = acc
                    done += 1
        if done:
            comp = Compensated(theta.name, nxt.name, len(theta.symbols))
            args = (*args, Arg(comp.lo_in, lo_syms, "rounding residuals of theta"))
            m = sp.Matrix(new_flat).reshape(nxt.exprs.cols, nxt.exprs.rows).T
            outs = [Out(o.name, m, o.doc) if o.name == nxt.name else o for o in outs]
    return (dataclasses.replace(program, args=tuple(args), outs=tuple(outs), steps=tuple(steps)),
            comp)


@dataclass(frozen=True)
class Statement:
    """``const sbtwr_real <target> = <code>;`` (local) or ``<target> = <code>;`` (output)."""

    target: str
    code: str
    ops: int
    local: bool
    comment: str = ""
    guard: bool = False  # a value whose finiteness the evaluation must check
    checked: bool = False  # a helper that reports a non-finite result itself (no check needed)
    #: A rule's membership (``RuleMembership``): the C of its exponent s and threshold T.
    test: tuple[str, str] = ()
    #: Structure of a truncated body (``derive.codegen.c.rules``): "" a statement; "declare"
    #: a local set inside a rule's block (declared 0 before it); "assign" its assignment;
    #: "if" a rule's block opens (test: s, T); "else" it closes, ``copies`` the (output,
    #: input) elements a skipped rule keeps.
    kind: str = ""
    depth: int = 0
    copies: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class CBody:
    """The lowered body of one Program."""

    statements: tuple[Statement, ...]
    guards: tuple[str, ...]  # C names of values to check for finiteness
    ops: int  # + - * / and calls after CSE, per evaluation
    n_locals: int
    unused_args: tuple[str, ...] = ()  # Program arguments no output depends on
    compensated: Compensated | None = None  # the argument accumulated in a (hi, lo) pair
    uses_flag: bool = False  # the statements pass &bad to a helper
    #: Ranges of the compensated argument and the box its update projects onto:
    #: (first, last + 1, "sym" | "box" | "free", lower C code, upper C code, lower, upper), the
    #: codes in ``g[i]`` for gains[i], lower/upper as (coefficient, gain index or None for a
    #: constant) (what set_theta validates a new theta against).
    bounds: tuple[tuple[Any, ...], ...] = ()

    @property
    def locals(self) -> tuple[Statement, ...]:
        return tuple(s for s in self.statements if s.local)


def c_identifier(name: str) -> str:
    """A C identifier from a SymPy symbol name: ``sgn(S_1)`` -> ``sgn_S_1``."""
    ident = re.sub(r"[^0-9A-Za-z_]+", "_", name).strip("_")
    if not ident or ident[0].isdigit():
        ident = "v_" + ident
    return ident


def _argument_names(program: Program, arg_names: Mapping[str, str]) -> dict[sp.Symbol, str]:
    """Each argument symbol's C element (``x[3]``); ValueError for a symbol in two arguments."""
    names: dict[sp.Symbol, str] = {}
    for arg in program.args:
        array = arg_names.get(arg.name, arg.name)
        for k, sym in enumerate(arg.symbols):
            if sym in names:
                raise ValueError(f"{program.name}: symbol {sym} appears in two arguments")
            names[sym] = f"{array}[{k}]"
    return names


def _output_slots(order: Sequence[sp.Symbol], outputs: Sequence[sp.Basic]
                  ) -> dict[int, list[int]]:
    """Position in ``order`` after which each output can be written (-1: before the first):
    the position of the last local it uses."""
    position = {sym: k for k, sym in enumerate(order)}
    after: dict[int, list[int]] = {}
    for j, e in enumerate(outputs):
        deps = [position[d] for d in e.free_symbols if d in position]
        after.setdefault(max(deps, default=-1), []).append(j)
    return after


def _local_names(order: Sequence[sp.Symbol], used: set[str]) -> dict[sp.Symbol, str]:
    """A C identifier for each local (its symbol's name, numbered where it is taken)."""
    names = {}
    for sym in order:
        base = c_identifier(sym.name)
        ident, n = base, 1
        while ident in used:
            n += 1
            ident = f"{base}_{n}"
        used.add(ident)
        names[sym] = ident
    return names


def _repeated_inputs(program: Program, exprs: Sequence[sp.Basic], inputs: set[sp.Symbol]
                     ) -> list[sp.Symbol]:
    """The input elements used more than once, in argument order. Each is read into a local
    first: stores to the output arrays could alias the input arrays (both sbtwr_real pointers),
    so the compiler would otherwise reload it after every store."""
    uses: dict[sp.Symbol, int] = {}
    for e in exprs:
        for node in sp.preorder_traversal(e):
            if isinstance(node, sp.Symbol) and node in inputs:
                uses[node] = uses.get(node, 0) + 1
    return [sym for arg in program.args for sym in arg.symbols if uses.get(sym, 0) > 1]


def _printed(node: sp.Expr, printer: SbtwrCPrinter) -> tuple[str, int, tuple[str, ...]]:
    """(C code, operations, test) of a local's expression: a ``RuleMembership`` prints as its
    value, its test as the C of (s, T)."""
    if isinstance(node, RuleMembership):
        test = (printer.expression(node.args[1])[0], printer.expression(node.args[2])[0])
        return (*printer.expression(node.args[0]), test)
    return (*printer.expression(node), ())


def lower(program: Program, arg_names: Mapping[str, str],
          out_names: Mapping[str, str] | None = None,
          printer: type[SbtwrCPrinter] = SbtwrCPrinter,
          positive: frozenset[sp.Symbol] = frozenset()) -> CBody:
    """Lower ``program``; ``arg_names`` maps each Arg name to the C array holding it
    (``x`` -> ``x``), ``out_names`` each Out name to the C array written (default: its name);
    ``printer`` prints the expressions (the C target's, ``CConfig.printer``); ``positive``:
    symbols the caller validates > 0 before evaluating (``c_nodes``).

    Output k of an Out is element k of the column-major flattening of its matrix.
    """
    out_names = dict(out_names or {})
    program, comp = c_nodes(program, positive)
    names = _argument_names(program, arg_names)
    inputs = set(names)

    flat = eliminate(program)
    assigned = dict(flat.assigned)
    step_syms = list(flat.steps)
    outputs = [(f"{out_names.get(name, name)}[{k}]", e) for name, k, e in flat.outputs]
    reduced_out = [e for _, e in outputs]
    order, reduced_out, guards = _extract_guards(list(flat.order), reduced_out, assigned,
                                                 inputs)

    used = set(RESERVED) | set(arg_names.values()) | set(out_names.values()) | {
        o.name for o in program.outs} | {a.name for a in program.args}
    names.update(_local_names(order, used))
    exprs = [*(assigned[sym] for sym in order), *reduced_out]
    hoisted = _repeated_inputs(program, exprs, inputs)
    statements: list[Statement] = []
    element = {sym: names[sym] for sym in hoisted}
    for sym in hoisted:
        names[sym] = c_identifier(names[sym])
    printer_ = printer(names)
    if comp is not None:
        printer_.lo_out = out_names.get(comp.out, comp.out) + "_lo"
    loaded: set[sp.Symbol] = set()

    def checked(e: sp.Basic) -> bool:
        node = assigned.get(e, e) if isinstance(e, sp.Symbol) else e
        return isinstance(node, SELF_CHECKED)

    def load_inputs(e: sp.Basic) -> None:
        # The local copy of a repeated input goes just before its first use.
        for sym in ordered_symbols(e):
            if sym in element and sym not in loaded:
                loaded.add(sym)
                statements.append(Statement(names[sym], element[sym], 0, True))
    step_set, guard_set = set(step_syms), set(guards)
    # Each output is written as soon as everything it uses is defined, so its value does not
    # stay live (in a register or spilled) until the end of a long body.
    after = _output_slots(order, reduced_out)

    def emit_outputs(k: int) -> None:
        for j in after.get(k, []):
            load_inputs(reduced_out[j])
            code, ops = printer_.expression(reduced_out[j])
            statements.append(Statement(outputs[j][0], code, ops, False,
                                        checked=checked(reduced_out[j])))

    emit_outputs(-1)
    for k, sym in enumerate(order):
        load_inputs(assigned[sym])
        code, ops, test = _printed(assigned[sym], printer_)
        comment = sym.name if sym in step_set and names[sym] != sym.name else ""
        statements.append(Statement(names[sym], code, ops, True, comment, sym in guard_set,
                                    checked(assigned[sym]), test))
        emit_outputs(k)
    referenced: set[sp.Symbol] = set().union(*(e.free_symbols for e in exprs))
    unused = tuple(a.name for a in program.args if not referenced & set(a.symbols))
    return CBody(
        statements=tuple(statements),
        guards=tuple(names[g] for g in guards),
        ops=sum(s.ops for s in statements),
        n_locals=len(order) + len(hoisted),
        unused_args=unused,
        compensated=comp,
        uses_flag=printer_.uses_flag,
        bounds=_theta_bounds(program, comp, printer),
    )


#: Nodes whose helper reports a non-finite result through the flag (their value needs no check).
SELF_CHECKED: tuple[type, ...] = (Clip, ClipSym, Accumulate, AccumulatePos, AccumulateSym,
                                  AccumulateFree)


def _theta_bounds(program: Program, comp: Compensated | None,
                  printer: type[SbtwrCPrinter]) -> tuple[tuple[Any, ...], ...]:
    """The projection box of each compensated entry, as ranges (``CBody.bounds``)."""
    if comp is None:
        return ()
    gains = program.arg("gains")
    names = {sym: f"g[{i}]" for i, sym in enumerate(gains.symbols)} if gains else {}
    pr = printer(names)
    index = {sym: i for i, sym in enumerate(gains.symbols)} if gains else {}

    def data(e: sp.Expr) -> tuple[float, int | None]:
        # coefficient and gain index of a bound c * gain (or a constant c: index None)
        coeff, rest = e.as_coeff_Mul()
        if rest == 1:
            return float(coeff), None
        if rest in index:
            return float(coeff), index[rest]
        raise ValueError(f"{program.name}: projection bound {e} is not c * gain")

    def box(kind: str, lo: sp.Expr | None, hi: sp.Expr | None) -> tuple[Any, ...]:
        if lo is None or hi is None:
            return ("free", "", "", None, None)
        return (kind, pr.expression(lo)[0], pr.expression(hi)[0], data(lo), data(hi))

    by_k: dict[int, tuple[Any, ...]] = {}
    nodes = [e for _, e in program.steps] + [e for o in program.outs for e in o.exprs]
    for e in nodes:
        if isinstance(e, Accumulate | AccumulatePos):
            by_k[int(e.args[5])] = box("box", e.args[3], e.args[4])
        elif isinstance(e, AccumulateSym):
            by_k[int(e.args[4])] = box("sym", -e.args[3], e.args[3])
    out: list[tuple[Any, ...]] = []
    for k in range(comp.n):
        b = by_k.get(k, box("free", None, None))
        if out and out[-1][1] == k and out[-1][2:] == b:
            out[-1] = (out[-1][0], k + 1, *b)
        else:
            out.append((k, k + 1, *b))
    return tuple(out)


_IDENT = re.compile(r"[A-Za-z_][0-9A-Za-z_]*")


def without_output(body: CBody, name: str, args: Sequence[str] = ()) -> CBody:
    """``body`` without the output array ``name`` (e.g. the diagnostics): its statements
    removed, then every local nothing left uses (dead code, found backwards from the remaining
    outputs through the identifiers of each statement's code).

    The statements that stay are the same text, so the remaining outputs are bit-identical to
    ``body``'s. A removed output that was a plain copy of a local still computed becomes a
    guard of that local (checked for finiteness as the output was), so the evaluation fails
    exactly when ``body``'s would, except for values only the removed output needed.
    ``args``: the argument arrays, to report those the remaining statements no longer read.
    """
    prefix = f"{name}["
    dropped = [st for st in body.statements if not st.local and st.target.startswith(prefix)]
    kept = [st for st in body.statements if st not in dropped]
    copied = {st.code for st in dropped if not st.checked and _IDENT.fullmatch(st.code)}
    needed: set[str] = set()
    live: list[Statement] = []
    for st in reversed(kept):
        if st.local and st.target not in needed:
            continue
        if st.local and st.target in copied:
            st = dataclasses.replace(st, guard=True)
        live.append(st)
        needed.update(_IDENT.findall(st.code))
    live.reverse()
    statements = tuple(live)
    guards = tuple(st.target for st in statements if st.local and st.guard)
    text = " ".join(st.code for st in statements)
    return dataclasses.replace(
        body,
        statements=statements,
        guards=guards,
        ops=sum(st.ops for st in statements),
        n_locals=sum(1 for st in statements if st.local),
        uses_flag=body.uses_flag and "&bad" in text,
        unused_args=tuple(a for a in args if not re.search(rf"\b{a}\[", text)),
    )


#: Functions whose value is finite whenever it is not NaN (a NaN propagates through atan2).
_BOUNDED_TYPES: tuple[type, ...] = (sp.sin, sp.cos, sp.tanh)


def _guard_operands(expr: sp.Basic) -> list[tuple[sp.Basic, bool]]:
    """Operands whose NaN/inf ``expr`` could hide, outermost first, each with whether only an
    infinity could be hidden (an operand of atan2: a NaN propagates through it).

    A Min/Max nested directly in another is not itself an operand: its own operands are.
    """
    found: list[tuple[sp.Basic, bool]] = []

    def walk(node: sp.Basic) -> None:
        if isinstance(node, _GUARDED_TYPES):
            inf_only = isinstance(node, sp.atan2)
            for arg in node.args:
                if isinstance(arg, _GUARDED_TYPES):
                    walk(arg)
                else:
                    found.append((arg, inf_only))
                    walk(arg)
            return
        if isinstance(node, sp.Piecewise):
            for _, cond in node.args:
                for rel in _relationals(cond):
                    found.extend(((rel.lhs, False), (rel.rhs, False)))
        for arg in node.args:
            walk(arg)

    walk(expr)
    return found


def _relationals(cond: sp.Basic) -> list[sp.Basic]:
    if isinstance(cond, sp.core.relational.Relational):
        return [cond]
    out: list[sp.Basic] = []
    for arg in getattr(cond, "args", ()):
        out += _relationals(arg)
    return out


def _extract_guards(order: list[sp.Symbol], outs: list[sp.Expr],
                    assigned: dict[sp.Symbol, sp.Expr], inputs: set[sp.Symbol],
                    ) -> tuple[list[sp.Symbol], list[sp.Expr], list[sp.Symbol]]:
    """Give every non-trivial guarded operand a temporary; return (order, outs, guards).

    Inputs are validated before evaluation and numbers are finite, so neither is a guard.
    """
    fresh = numbered("guard")
    out_order: list[sp.Symbol] = []
    guards: list[sp.Symbol] = []

    hoisted: dict[sp.Basic, sp.Symbol] = {}

    def hoist(expr: sp.Expr) -> sp.Expr:
        # Outermost operands first; an operand nested in a hoisted one is hoisted when the
        # temporary is placed (it then appears in that temporary's expression).
        for operand, inf_only in _guard_operands(expr):
            if operand.is_Number or operand in inputs or not expr.has(operand):
                continue
            if inf_only and isinstance(assigned.get(operand, operand), _BOUNDED_TYPES):
                continue  # sin, cos, tanh: never infinite, and atan2 passes their NaN on
            if isinstance(operand, sp.Symbol):
                if operand not in guards:
                    guards.append(operand)
                continue
            g = hoisted.get(operand)
            if g is None:
                g = next(fresh)
                hoisted[operand] = g
                assigned[g] = operand
                place(g)
                guards.append(g)
            expr = expr.xreplace({operand: g})
        return expr

    def place(sym: sp.Symbol) -> None:
        assigned[sym] = hoist(assigned[sym])
        out_order.append(sym)

    for sym in order:
        place(sym)
    new_outs = [hoist(e) for e in outs]
    return out_order, new_outs, guards


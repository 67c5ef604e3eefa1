"""SymPy -> C99 expressions for the generated library, precision-generic and MISRA-minded.

``SbtwrCPrinter`` subclasses SymPy's ``C99CodePrinter`` and overrides every arithmetic node, so
the text it prints is fixed by this file alone:

* literals go through ``SBTWR_R(...)`` (``0.5f`` in the float build, ``0.5`` in the double build)
  and math functions through ``SBTWR_SIN(...)`` etc. (``sinf``/``sin``), so the float build has
  no double promotion;
* every binary operation whose operand is itself an operation is parenthesised (MISRA C:2012
  rule 12.1), and sums and products are folded left to right in SymPy's argument order, the
  order ``derive.codegen.casadi_backend`` folds them in, so both targets round alike;
* ``x**2`` -> ``x * x``, ``x**-1`` -> division, ``x**(1/2)`` -> ``SBTWR_SQRT``; a product's
  factors with negative powers become one divisor;
* the operations are counted while printing: each ``+``, ``-`` (binary or unary), ``*``, ``/``
  and each function call (comparisons and ``?:`` are not counted).

Symbols print through a name table (symbol -> C expression, e.g. ``x[3]`` or ``e_1``); a symbol
missing from it is an error, so no free symbol can leak into the C.
"""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp
from sympy.printing.c import C99CodePrinter

# SymPy function class name -> macro of the generated header (defined per precision).
FUNCTION_MACROS: dict[str, str] = {
    "sin": "SBTWR_SIN",
    "cos": "SBTWR_COS",
    "tan": "SBTWR_TAN",
    "asin": "SBTWR_ASIN",
    "acos": "SBTWR_ACOS",
    "atan": "SBTWR_ATAN",
    "atan2": "SBTWR_ATAN2",
    "sinh": "SBTWR_SINH",
    "cosh": "SBTWR_COSH",
    "tanh": "SBTWR_TANH",
    "exp": "SBTWR_EXP",
    "log": "SBTWR_LOG",
    "Abs": "SBTWR_FABS",
}

# Macro -> (float function, double function): what the header defines.
MATH_MACROS: dict[str, tuple[str, str]] = {
    **{m: (f"{name.lower()}f", name.lower()) for name, m in FUNCTION_MACROS.items()
       if name != "Abs"},
    "SBTWR_FABS": ("fabsf", "fabs"),
    "SBTWR_SQRT": ("sqrtf", "sqrt"),
    "SBTWR_POW": ("powf", "pow"),
    "SBTWR_FMIN": ("fminf", "fmin"),
    "SBTWR_FMAX": ("fmaxf", "fmax"),
    "SBTWR_FLOOR": ("floorf", "floor"),
}

_OPERATOR_CHARS = frozenset(" +-*/?:<>=!&|")


def c_literal(value: float) -> str:
    """A non-negative real literal through the precision macro: 0.5 -> ``SBTWR_R(0.5)``.

    The digits are Python's shortest round-trip repr of the double, so the double build gets the
    exact double and the float build the float nearest to it.
    """
    if not value >= 0.0 or value == float("inf"):
        raise ValueError(f"c_literal takes a finite non-negative value, got {value!r}")
    text = repr(float(value))
    if "e" not in text and "." not in text:
        text += ".0"
    return f"SBTWR_R({text})"


def is_atomic(code: str) -> bool:
    """True if ``code`` needs no parentheses as an operand: a name, ``a[3]``, a call, ``(..)``."""
    if not code or code[0] == "-":
        return False
    depth = 0
    for ch in code:
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth -= 1
        elif depth == 0 and ch in _OPERATOR_CHARS:
            return False
    return True


class SbtwrCPrinter(C99CodePrinter):
    """Prints SymPy expressions as C for ``sbtwr_real``, counting operations (``self.ops``)."""

    printmethod = "_sbtwr_c"

    def __init__(self, names: Mapping[sp.Symbol, str]) -> None:
        super().__init__({"strict": True})
        self.names = dict(names)
        self.ops = 0
        self.uses_flag = False  # a helper that reports through ``flag`` was printed

    # -- entry points ---------------------------------------------------------------------

    def expression(self, expr: sp.Basic) -> tuple[str, int]:
        """C text of ``expr`` and the number of operations it performs."""
        before = self.ops
        code = self._print(sp.sympify(expr))
        return code, self.ops - before

    def operand(self, expr: sp.Basic) -> str:
        code = self._print(expr)
        return code if is_atomic(code) else f"({code})"

    # -- atoms ----------------------------------------------------------------------------

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        try:
            return self.names[expr]
        except KeyError:
            raise KeyError(f"symbol {expr} has no C name (not an argument or an assigned "
                           "intermediate of the Program)") from None

    def _number(self, value: float) -> str:
        if value < 0:
            self.ops += 1
            return "-" + c_literal(-value)
        return c_literal(value)

    def _print_Integer(self, expr: sp.Integer) -> str:
        return self._number(float(int(expr)))

    def _print_Rational(self, expr: sp.Rational) -> str:
        return self._number(float(expr))

    def _print_Float(self, expr: sp.Float) -> str:
        return self._number(float(expr))

    _print_Zero = _print_One = _print_NegativeOne = _print_Integer
    _print_Half = _print_Rational

    def _print_Exp1(self, expr: sp.Basic) -> str:
        return c_literal(float(sp.E))

    def _print_Pi(self, expr: sp.Basic) -> str:
        return c_literal(float(sp.pi))

    def _print_BooleanTrue(self, expr: sp.Basic) -> str:
        return "(1 == 1)"

    def _print_BooleanFalse(self, expr: sp.Basic) -> str:
        return "(1 == 0)"

    # -- arithmetic -----------------------------------------------------------------------

    def _binary(self, op: str, left: str, right_expr: sp.Basic) -> str:
        self.ops += 1
        return f"{left} {op} {self.operand(right_expr)}"

    def _print_Add(self, expr: sp.Add) -> str:
        # Left fold in argument order; C's left associativity of + and - keeps that order
        # without parentheses around the running sum.
        first, *rest = expr.args
        if rest and first.as_coeff_Mul()[0].is_negative and not (
                rest[0].as_coeff_Mul()[0].is_negative):
            first, rest[0] = rest[0], first  # -c + a -> a - c: the same rounding, no unary minus
        acc = self.operand(first)
        for term in rest:
            coeff, body = term.as_coeff_Mul()
            if coeff.is_negative:
                acc = self._binary("-", acc, _keep(-coeff, body))
            else:
                acc = self._binary("+", acc, term)
        return acc

    def _print_Mul(self, expr: sp.Mul) -> str:
        coeff, body = expr.as_coeff_Mul()
        if coeff.is_negative:
            inner = self._print(_keep(-coeff, body))
            self.ops += 1
            return "-" + (inner if is_atomic(inner) else f"({inner})")
        num: list[sp.Basic] = []
        den: list[sp.Basic] = []
        for factor in expr.args:
            if factor.is_Pow and factor.exp.is_Rational and factor.exp.is_negative:
                den.append(sp.Pow(factor.base, -factor.exp, evaluate=False))
            else:
                num.append(factor)
        code = self._fold("*", num) if num else c_literal(1.0)
        if den:
            divisor = self._fold("*", den)
            self.ops += 1
            left = code if is_atomic(code) else f"({code})"
            right = divisor if is_atomic(divisor) else f"({divisor})"
            code = f"{left} / {right}"
        return code

    def _fold(self, op: str, factors: list[sp.Basic]) -> str:
        # Left fold; the running product needs no parentheses (left associativity).
        acc = self.operand(factors[0])
        for factor in factors[1:]:
            acc = self._binary(op, acc, factor)
        return acc

    def _print_Pow(self, expr: sp.Pow) -> str:
        base, ex = expr.args
        if ex.is_Integer:
            n = int(ex)
            if n == 0:
                return c_literal(1.0)
            power = self._fold("*", [base] * abs(n)) if abs(n) <= 4 else self._pow_call(
                base, sp.Integer(abs(n)))
            if n > 0:
                return power
            self.ops += 1
            return f"{c_literal(1.0)} / {power if is_atomic(power) else f'({power})'}"
        if ex == sp.Rational(1, 2):
            return self._call("SBTWR_SQRT", [base])
        if ex == -sp.Rational(1, 2):
            root = self._call("SBTWR_SQRT", [base])
            self.ops += 1
            return f"{c_literal(1.0)} / {root}"
        return self._pow_call(base, ex)

    def _pow_call(self, base: sp.Basic, ex: sp.Basic) -> str:
        return self._call("SBTWR_POW", [base, ex])

    # -- functions ------------------------------------------------------------------------

    def _call(self, macro: str, args: list[sp.Basic] | tuple[sp.Basic, ...]) -> str:
        self.ops += 1
        return f"{macro}({', '.join(self._print(a) for a in args)})"

    def _print_Function(self, expr: sp.Function) -> str:
        name = type(expr).__name__
        macro = FUNCTION_MACROS.get(name)
        if macro is None:
            raise NotImplementedError(f"no C translation for the function {name}: {expr}")
        return self._call(macro, expr.args)

    _print_Abs = _print_atan2 = _print_exp = _print_log = _print_Function
    _print_sin = _print_cos = _print_tan = _print_asin = _print_acos = _print_Function
    _print_atan = _print_sinh = _print_cosh = _print_tanh = _print_Function

    def _minmax(self, macro: str, args: tuple[sp.Basic, ...]) -> str:
        # Nested in SymPy's argument order: Min(a, b, c) -> fmin(a, fmin(b, c)).
        if len(args) == 1:
            return self._print(args[0])
        self.ops += 1
        return f"{macro}({self._print(args[0])}, {self._minmax(macro, args[1:])})"

    def _print_Min(self, expr: sp.Min) -> str:
        return self._minmax("SBTWR_FMIN", expr.args)

    def _print_Max(self, expr: sp.Max) -> str:
        return self._minmax("SBTWR_FMAX", expr.args)

    # Saturations and adaptive updates (templates/c/_numeric.c.j2): compared as bit patterns,
    # so no floating-point flag can remove the NaN test; a NaN is reported in ``flag``.

    #: The name of the local that collects non-finite flags (``sbtwr_bits``); its address is
    #: passed to the helpers below.
    flag = "bad"
    #: The output array of rounding residuals written by Accumulate nodes (set by c_lower).
    lo_out = "theta_next_lo"

    def _helper(self, name: str, args: tuple[sp.Basic, ...], ops: int, *extra: str) -> str:
        self.ops += ops
        self.uses_flag = True
        text = ", ".join([*(self._print(a) for a in args), *extra, f"&{self.flag}"])
        return f"{name}({text})"

    def _print_Clip(self, expr: sp.Basic) -> str:
        return self._helper("sbtwr_clip", expr.args, 2)

    def _print_ClipSym(self, expr: sp.Basic) -> str:
        return self._helper("sbtwr_clip_sym", expr.args, 1)

    def _lo_out(self, k: sp.Basic) -> str:
        return f"&{self.lo_out}[{int(k)}]"

    def _print_Accumulate(self, expr: sp.Basic) -> str:
        *args, k = expr.args
        return self._helper("sbtwr_accumulate", tuple(args), 6, self._lo_out(k))

    def _print_AccumulatePos(self, expr: sp.Basic) -> str:
        *args, k = expr.args
        return self._helper("sbtwr_accumulate_pos", tuple(args), 6, self._lo_out(k))

    def _print_AccumulateSym(self, expr: sp.Basic) -> str:
        *args, k = expr.args
        return self._helper("sbtwr_accumulate_sym", tuple(args), 5, self._lo_out(k))

    def _print_AccumulateFree(self, expr: sp.Basic) -> str:
        *args, k = expr.args
        return self._helper("sbtwr_accumulate_free", tuple(args), 4, self._lo_out(k))

    def _print_Opaque(self, expr: sp.Basic) -> str:
        return f"SBTWR_OPAQUE({self._print(expr.args[0])})"

    def _print_floor(self, expr: sp.Basic) -> str:
        return self._call("SBTWR_FLOOR", expr.args)

    _print_FMin = _print_Min  # derive.codegen.c_lower's opaque Min/Max
    _print_FMax = _print_Max

    def _print_sign(self, expr: sp.sign) -> str:
        a = self.operand(expr.args[0])
        zero, one = c_literal(0.0), c_literal(1.0)
        self.ops += 1  # the unary minus of -1
        return f"(({a} > {zero}) ? {one} : (({a} < {zero}) ? (-{one}) : {zero}))"

    # -- conditionals ---------------------------------------------------------------------

    def _print_Piecewise(self, expr: sp.Piecewise) -> str:
        *pieces, (last, cond) = expr.args
        if cond != sp.true:
            raise ValueError(f"Piecewise without a default (True) branch: {expr}")
        code = self._print(last)
        for value, c in reversed(pieces):
            rest = code if is_atomic(code) else f"({code})"
            code = f"{self.operand(c)} ? {self.operand(value)} : {rest}"
        return code

    def _print_Relational(self, expr: sp.core.relational.Relational) -> str:
        op = {"<": "<", "<=": "<=", ">": ">", ">=": ">=", "==": "==", "!=": "!="}[expr.rel_op]
        return f"{self.operand(expr.lhs)} {op} {self.operand(expr.rhs)}"

    def _print_And(self, expr: sp.And) -> str:
        return " && ".join(self.operand(a) for a in expr.args)

    def _print_Or(self, expr: sp.Or) -> str:
        return " || ".join(self.operand(a) for a in expr.args)

    def _print_Not(self, expr: sp.Not) -> str:
        return f"!{self.operand(expr.args[0])}"


def _keep(coeff: sp.Expr, body: sp.Expr) -> sp.Expr:
    """coeff * body without re-sorting or distributing (body may be a sum)."""
    if coeff == 1:
        return body
    if body == 1:
        return coeff
    return sp.Mul(coeff, *sp.Mul.make_args(body), evaluate=False)


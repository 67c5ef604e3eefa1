"""Audit rows for the printed model of Section II: (2), its groupings, (3) and (6)."""

from __future__ import annotations

import sympy as sp

from ..model import symbols as s
from ..model.forms import T3, Model, grouped_terms, grouping_forms, grouping_values
from . import paper
from .engine import Record, audit_items, is_zero_symbolic

POOL: tuple[sp.Symbol, ...] = (
    *s.PARAM_SYMBOLS,
    s.alpha,
    s.theta,
    s.omega_alpha,
    s.v,
    s.omega,
    s.D_alpha,
    s.G_alpha,
    s.K_alpha,
    s.H_bar,
)


def derived_counterpart(
    model: Model, key: str, terms: dict[str, dict[str, sp.Expr]] | None = None
) -> sp.Expr:
    """The derived expression a printed record is compared with (see ``derive.audit.paper``)."""
    kind, _, rest = key.partition(":")
    terms = grouped_terms(model) if terms is None else terms
    if kind == "f1":
        return model.f[:4, 0]
    if kind == "f2":
        row, mono = rest.split(":")
        return terms[row].get(mono, sp.Integer(0))
    if kind == "g2":
        i, j = (int(k) for k in rest.split(","))
        return terms[f"g2{i + 1}_{'rl'[j]}"][""]
    if kind == "grouping":
        return grouping_forms(model)[rest]
    if kind == "decoupled":
        i, j = (int(k) for k in rest.split(","))
        g2 = sp.Matrix(3, 2, lambda a, c: terms[f"g2{a + 1}_{'rl'[c]}"][""])
        return sp.expand((g2 * T3)[i, j])
    raise KeyError(key)


def audit_model(model: Model) -> list[Record]:
    """One record per printed quantity of Section II, each with a computed verdict."""
    terms = grouped_terms(model)
    return audit_items(paper.MODEL, lambda item: derived_counterpart(model, item.derived, terms),
                       grouping_values(model), POOL)


def consistency(model: Model) -> list[dict[str, object]]:
    """Does (2) with (3) give (6)? For the print as printed and for the derived model."""
    C = sp.Matrix([s.C_theta, s.C_y])
    groupings = grouping_values(model)
    # (3) as printed gives [tau_l; tau_r]; (2) multiplies [tau_r; tau_l].
    swap = sp.Matrix([[0, 1], [1, 0]])
    printed_u = swap * paper.EQ3_PRINTED_T
    checks = []
    for label, g2, T, eq6 in (
        ("print: (2) with (3) as printed", paper.G2_PRINTED, printed_u, paper.EQ6_PRINTED),
        ("print: (2) with (3) read as [tau_r; tau_l]", paper.G2_PRINTED, T3, paper.EQ6_PRINTED),
        ("derived: (2) with (3) read as [tau_r; tau_l]", model.g2, T3, None),
    ):
        lhs = (g2 * T * C).applyfunc(lambda e: sp.expand(e.xreplace(groupings)))
        ref = eq6 if eq6 is not None else model.decoupled_input
        rhs = (ref * C).applyfunc(lambda e: sp.expand(e.xreplace(groupings)))
        rows_ok = [is_zero_symbolic(a - b) for a, b in zip(lhs, rhs, strict=True)]
        structure = eq6 is None and model.decoupled_input[0, 1] == 0 \
            and model.decoupled_input[1, 1] == 0 and model.decoupled_input[2, 0] == 0
        checks.append({
            "check": label,
            "holds": all(rows_ok) and (eq6 is not None or structure),
            "rows_holding": rows_ok,
        })
    return checks

"""Renders the audit and the derived equations: model_check.md/.json, equations.md."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import sympy as sp

from ..model import symbols as s
from ..model.forms import Model, grouped_forms, grouping_forms
from .engine import SAMPLE_STATES, VERDICTS, Record

CONVENTIONS = """\
* World frame: X, Y horizontal, Z up. Yaw theta about +Z, counter-clockwise seen from above.
* Heading frame: a_x forward, a_y to the robot's left along the axle, a_z up.
* The right wheel is at -b a_y, the left wheel at +b a_y.
* Tilt alpha about +a_y: alpha > 0 tilts the body forward (centre of mass ahead of the axle).
* Motor torques tau_r, tau_l act on the wheels about +a_y (reaction on the body): positive
  torques drive the robot forward. u = [tau_r, tau_l] as in (2).
* (3) is read as [tau_r; tau_l] = [[1/2, 1/2], [1/2, -1/2]] [C_theta; C_y]: C_theta = tau_r +
  tau_l, C_y = tau_r - tau_l. The print writes [tau_l; tau_r] on the left of (3), which with (2)'s
  u = [tau_r; tau_l] would give omega_dot = f23 - (R b / G_alpha) C_y and contradict (4), (6),
  (17), (18) and Delta_y = R b / G_alpha > 0 in (56); our reading keeps all of them.
* theta_dot = omega and alpha_dot = omega_alpha (the print uses both spellings).
"""


def _md_math(latex: str) -> str:
    return f"$$\n{latex}\n$$"


def _values(vals: Sequence[float]) -> str:
    return ", ".join(f"{v:.6g}" for v in vals)


def _state_line(i: int) -> str:
    st = SAMPLE_STATES[i]
    return ", ".join(f"{n} = {v:g}" for n, v in zip(s.STATE_NAMES, st, strict=True))


def model_check_markdown(
    sections: Sequence[tuple[str, str, Sequence[Record]]],
    consistency: Sequence[dict[str, object]],
    extra_sections: Sequence[tuple[str, str]] = (),
) -> str:
    """The audit as Markdown: per section a summary table, then one block per wrong row."""
    all_records = [r for _, _, recs in sections for r in recs]
    counts = Counter(r.verdict for r in all_records)
    out = ["# Audit of the printed equations against the derivation", ""]
    out.append(
        "Every verdict below is computed by `derive/audit/engine.py` (symbolic difference, "
        "candidate "
        "repairs screened numerically and confirmed symbolically); none is written by hand. "
        "Values are at three sample states with Table I parameters:"
    )
    out.append("")
    for i in range(len(SAMPLE_STATES)):
        out.append(f"* state {i + 1}: {_state_line(i)}")
    out += ["", "Summary: " + ", ".join(f"{counts.get(v, 0)} {v}" for v in VERDICTS), ""]
    out += ["## Conventions", "", CONVENTIONS]
    for title, intro, recs in sections:
        out += [f"## {title}", "", intro, ""]
        out.append("| eq. | quantity | verdict | repair | printed dimension "
                   "| printed at states 1-3 | derived at states 1-3 |")
        out.append("|---|---|---|---|---|---|---|")
        for r in recs:
            repair = r.repair.replace("|", "\\|") if r.repair else ""
            out.append(
                f"| {r.equation} | {r.quantity} | **{r.verdict}** | {repair} | "
                f"{r.dimension_printed.split(' (')[0]} | {_values(r.printed_values)} | "
                f"{_values(r.derived_values)} |"
            )
        out.append("")
        for r in recs:
            if r.verdict == "matches":
                continue
            out += [f"### {r.equation} {r.quantity}: {r.verdict}", ""]
            if r.marks:
                out += [f"*On the page:* {'; '.join(r.marks)}.", ""]
            out += ["Printed:", "", _md_math(r.printed_latex), ""]
            out += ["Derived:", "", _md_math(r.derived_latex), ""]
            if r.repair:
                out += [f"Repair found: {r.repair}.", ""]
            out += ["Corrected:", "", _md_math(r.corrected_latex or r.derived_latex), ""]
            if r.dimension_printed.startswith("inconsistent"):
                out += [f"Dimension check of the print: {r.dimension_printed}.", ""]
    if consistency:
        out += ["## Consistency of (2), (3) and (6)", ""]
        out += ["| check | holds | rows holding (pitch, forward, yaw) |", "|---|---|---|"]
        for c in consistency:
            holding: list[bool] = c["rows_holding"]  # type: ignore[assignment]
            rows = ", ".join("yes" if ok else "no" for ok in holding)
            out.append(f"| {c['check']} | {'yes' if c['holds'] else 'no'} | {rows} |")
        out.append("")
    for title, body in extra_sections:
        out += [f"## {title}", "", body.rstrip(), ""]
    return "\n".join(out)


def equations_markdown(model: Model) -> str:
    """The derived model in LaTeX, in the paper's groupings."""
    grouped = grouped_forms(model)
    groups = grouping_forms(model)
    nu_dot = sp.Matrix(sp.symbols(r"\dot{\omega}_\alpha \dot{v} \dot{\omega}"))
    lines = ["# Derived equations of motion", ""]
    lines += [
        "Derived in `derive/model/mechanics.py` (Lagrange's equations with the rolling "
        "constraints and "
        "their multipliers, eliminated by projection on the constraints' null space) and brought "
        "to the paper's form (2) in `derive/model/forms.py`. Conventions:", "", CONVENTIONS, "",
        "## Reduced equations (3 independent speeds)", "",
        "Mass matrix and forcing, $M(\\alpha)\\,\\dot\\nu = F$ with "
        "$\\nu = [\\omega_\\alpha, v, \\omega]$:", "",
        _md_math(sp.latex(model.mass) + r"\," + sp.latex(nu_dot) + " = "
                 + sp.latex(model.forcing)),
        "",
        "## Form (2): $\\dot x = f(x) + g(x) u$", "",
        _md_math(r"f_1 = " + sp.latex(model.f[:4, 0])),
        "",
    ]
    for name in ("f21", "f22", "f23"):
        lines += [_md_math(f"{name[0]}_{{{name[1:]}}} = " + sp.latex(grouped[name])), ""]
    g2 = sp.Matrix(3, 2, lambda i, j: grouped[f"g2{i + 1}_{'rl'[j]}"])
    lines += [_md_math(r"g_2 = " + sp.latex(g2)), ""]
    lines += ["## Groupings", ""]
    for name, sym in (("D_alpha", s.D_alpha), ("G_alpha", s.G_alpha), ("K_alpha", s.K_alpha),
                      ("H_bar", s.H_bar)):
        lines += [_md_math(sp.latex(sym) + " = " + sp.latex(groups[name])), ""]
    lines += [
        "## Decomposition (3)-(6)", "",
        "$C_\\theta = \\tau_r + \\tau_l$, $C_y = \\tau_r - \\tau_l$, and", "",
        _md_math(r"\dot V = f_2 + " + sp.latex(sp.Matrix(3, 2, lambda i, j: sp.factor(
            model.decoupled_input[i, j]))) + r"\begin{bmatrix} C_\theta \\ C_y \end{bmatrix}"),
        "",
        "## Energy", "",
        _md_math("E = " + sp.latex(model.energy)),
        "",
        "With $u$ applied, $\\dot E = \\tau_r(\\dot\\phi_r - \\omega_\\alpha) + "
        "\\tau_l(\\dot\\phi_l - \\omega_\\alpha)$, the wheels' spin rates relative to the body "
        "(tested):", "",
        _md_math(r"\dot\phi_r - \omega_\alpha = " + sp.latex(model.wheel_rates_relative[0])
                 + r",\quad \dot\phi_l - \omega_\alpha = "
                 + sp.latex(model.wheel_rates_relative[1])),
    ]
    return "\n".join(lines)


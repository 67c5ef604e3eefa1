"""Audit rows for the printed tracking controller of Section III, (12)-(31)."""

from __future__ import annotations

import sympy as sp

from ..control.kinematic import Kinematic
from ..control.sliding import Sliding
from ..model import symbols as s
from ..model.forms import Model, grouping_values
from . import paper
from .engine import Record, audit_items
from .model import POOL as MODEL_POOL

POOL: tuple[sp.Symbol, ...] = (
    *MODEL_POOL, *s.GAIN_SYMBOLS[:10], *s.REF,
    s.e1, s.e2, s.e3, s.ebar3, s.phi2, s.phi3, s.dphi2, s.dphi3,
    s.S_alpha, s.S_v, s.S1, s.S_eta, s.F21, s.F22, s.F23, s.G21, s.G22, s.G23,
    s.C_theta, s.C_y, s.sw_1, s.sw_eta,
)
CONTROL_SYMBOLS: tuple[sp.Symbol, ...] = tuple(
    sym for sym in POOL if sym not in (*s.PARAM_SYMBOLS, *s.STATE, *s.INPUT, s.C_theta, s.C_y,
                                       s.D_alpha, s.G_alpha, s.K_alpha, s.H_bar)
)
SECTION_INTRO = (
    "Section III, (12)-(31), against the laws derived in `derive/control/` (kinematic.py: "
    "(11) differentiated along (5) and (8), (15) solved from the Lyapunov design; sliding.py: "
    "C_y and C_theta solved from the sliding conditions). sgn(S) stays symbolic here; the "
    "implemented laws use sat(S/phi). The model entries f2i, g2i are the (6) entries, with "
    "g23 = R b / G_alpha as derived. The rows of (13)-(15) audit the paper's design; the "
    "controllers implement a kinematic law derived in its place (periodic in e3, valid for "
    "either sign of v_r): see the checks 'The implemented kinematic law' and 'What (15) does "
    "with v_r < 0 and at e3 = +-pi' below."
)


def _split_robust(c_theta: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """C_theta = model term + robust term (the terms with K_s1, K_s2)."""
    model_part = c_theta.xreplace({s.K_s1: 0, s.K_s2: 0})
    return model_part, sp.simplify(c_theta - model_part)


def derived_control(kin: Kinematic, sl: Sliding) -> dict[str, sp.Expr]:
    g23 = {s.G23: s.R * s.b / s.G_alpha}
    model_part, robust = _split_robust(sl.C_theta)
    return {
        "kin:de1": kin.error_rates[0], "kin:de2": kin.error_rates[1],
        "kin:de3": kin.error_rates[2], "kin:ebar3": kin.ebar3, "kin:debar3": kin.ebar3_rate,
        "kin:phi2": kin.phi2, "kin:phi3": kin.phi3,
        "sl:S_eta_rate": sl.S_eta_rate.xreplace(g23), "sl:C_y": sl.C_y.xreplace(g23),
        "sl:S_alpha_rate": sl.S_alpha_rate, "sl:S_v_rate": sl.S_v_rate,
        "sl:S1_rate": sl.S1_rate, "sl:C_theta": sl.C_theta,
        "sl:C_theta_model": model_part, "sl:C_theta_robust": robust,
    }


def audit_control(model: Model, kin: Kinematic, sl: Sliding) -> list[Record]:
    """One record per printed control-law quantity, each with a computed verdict."""
    derived = derived_control(kin, sl)
    return audit_items(paper.CONTROL, lambda item: derived[item.derived],
                       grouping_values(model), POOL, CONTROL_SYMBOLS)

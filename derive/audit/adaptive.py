"""Audit rows for the printed adaptive laws of Section IV, (36)-(60), one rule in scalar form.

Derived counterparts: the basis of ``derive.control.fbfn`` (unscaled inputs, as printed); the
exact expansion f_p = W* Phi* + eps*; the update laws solved from V_dot by
``derive_update_laws``; the sliding rates of ``derive.control.sliding``. Tilde quantities are
evaluated as ideal minus estimate (W~ = W* - W^, Phi~ = Phi* - Phi^).
"""

from __future__ import annotations

import sympy as sp

from ..control import fbfn as fb
from ..control.kinematic import Kinematic
from ..control.sliding import Sliding
from ..model import symbols as s
from ..model.forms import Model, grouping_values
from . import paper
from .control import CONTROL_SYMBOLS, derived_control
from .control import POOL as CONTROL_POOL
from .engine import Record, audit_items

FBFN_SYMBOLS: tuple[sp.Symbol, ...] = (
    fb.W_star, fb.W_hat, fb.Phi_star, fb.Phi_hat, fb.eps_star, fb.A_p, fb.B_p, fb.Delta_sym,
    fb.lam_W_sym, fb.lam_C_sym, fb.lam_w_sym, fb.C_tld, fb.w_tld, fb.h_rem,
    *paper.RULE_CENTRES, paper.RULE_WIDTH, paper.F_P, paper.FHAT_P,
)
POOL = (*CONTROL_POOL, *FBFN_SYMBOLS, fb.W_tld, fb.Phi_tld)
SECTION_INTRO = (
    "Section IV, the FBFN laws, for one rule in scalar form, against `derive/control/fbfn.py` "
    "(basis, exact error expansion, update laws solved from V_dot = 0 in W~, c~, omega~). The "
    "printed centre and width laws use W~ = W* - W^, which contains the unknown ideal "
    "weights; the derived laws, which we implement, use W^ (the W^ Phi~ term of the "
    "expansion is what c~ and omega~ enter through)."
)


def derived_adaptive(kin: Kinematic, sl: Sliding) -> dict[str, sp.Expr]:
    laws_p = fb.derive_update_laws(s.S1)
    laws_y = fb.derive_update_laws(s.S_eta, -(s.K_eta1 * s.sw_eta + s.K_eta2 * s.S_eta))
    Dp = sl.Delta_p
    c, w = paper.RULE_CENTRES, paper.RULE_WIDTH
    return {
        **derived_control(kin, sl),
        "ad:basis_p": fb.basis((s.alpha, s.omega_alpha, s.omega, s.dphi2), c[:4], w),
        "ad:basis_y": fb.basis((s.alpha, s.omega_alpha, s.omega, s.v, s.dphi3), c[:5], w),
        "ad:f_expansion": fb.W_star * fb.Phi_star + fb.eps_star,
        "ad:S1_rate_adaptive": Dp * (paper.F_P - paper.FHAT_P) - s.K_s1 * s.sw_1
        - s.K_s2 * s.S1,
        "ad:W_rate_p": laws_p.W_rate, "ad:C_rate_p": laws_p.C_rate,
        "ad:w_rate_p": laws_p.w_rate,
        # the printed (60) dots the tilde: W~_dot = -W^_dot (W* is constant)
        "ad:Wtilde_rate_y": -laws_y.W_rate, "ad:Ctilde_rate_y": -laws_y.C_rate,
        "ad:wtilde_rate_y": -laws_y.w_rate,
    }


def audit_adaptive(model: Model, kin: Kinematic, sl: Sliding) -> list[Record]:
    """One record per printed adaptive-law quantity, each with a computed verdict."""
    derived = derived_adaptive(kin, sl)
    return audit_items(paper.ADAPTIVE, lambda item: derived[item.derived],
                       {**grouping_values(model), **fb.TILDES}, POOL,
                       (*CONTROL_SYMBOLS, *FBFN_SYMBOLS))

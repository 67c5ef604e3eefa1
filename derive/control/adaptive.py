"""The FBFN-adaptive tracking controller of Section IV as one ``Program``.

fbfn(x[7], ref[7], p[13], gains[35], theta[13 n]) -> (u[2], theta_next[13 n],
diag[17]), p the controller's *nominal* model (it still needs Delta_p and G_alpha for the
switching gains, as (31)'s K_SS1 = K_s1 / Delta_p does), theta the stacked adapted parameters
[W_p, c_p, omega_p, W_y, c_y, omega_y] (``derive.control.fbfn``), n rules per network.

* C_theta (32) = -f_hat_p - (K_s1 sat(S1/phi_s) + K_s2 S1) / Delta_p, f_hat_p = W_p^T Phi_p
  (+ nominal_weight * f_p of the nominal model; 0, the paper's choice, by default).
* C_y = -f_hat_y - (G_alpha / (R b)) (K_eta1 sat(S_eta/phi_eta) + K_eta2 S_eta): this is (47)
  with f_y learned. (48) as printed drops the linear term and names the switching gain
  K6 + g_y with no value given; we keep (47)'s two gains so the sliding dynamics on S_eta are
  those of Section III.
* f_p and f_y are the model terms of the derived Section III laws with their sign flipped
  (C = -f - robust), computed from ``derive.control.sliding``, not written here.
* The update laws are the realisable (45), (60) of ``derive.control.fbfn``, one projected Euler
  step per control period.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..codegen.program import Arg, Out, Program
from ..functions import P, X
from ..model import symbols as s
from ..model.forms import T3, Model
from . import gain_rules, truncation
from .fbfn import Network, initial_theta, network_steps, paper_networks
from .kinematic import Kinematic, V_kin, reg_inv
from .laws import (
    DIAG_NAMES,
    REF,
    clip,
    kinematic_steps,
    model_steps,
    surface_steps,
    tau_l_raw,
    tau_r_raw,
)
from .sliding import Sliding, sat

FBFN_DIAG_NAMES = (*DIAG_NAMES, "fhat_p", "fhat_y", "f_p_nominal", "f_y_nominal", "Delta_p")
GAINS_FBFN = Arg("gains", (*s.GAIN_SYMBOLS, *s.FBFN_GAIN_SYMBOLS),
                 "gains: the sliding-mode gains then the FBFN gains (controllers.json)")

_Dp, _inv_Dp = sp.symbols("Delta_p invDelta_p", real=True)
_fp_nom, _fy_nom, _fhat_p, _fhat_y = sp.symbols("f_p_nom f_y_nom fhat_p fhat_y", real=True)


@dataclass(frozen=True)
class Adaptive:
    """The adaptive controller's Program and the data its users need."""

    program: Program
    networks: tuple[Network, Network]
    theta0: np.ndarray
    theta_names: tuple[str, ...]


def _split(law: sp.Expr, robust_gains: tuple[sp.Symbol, sp.Symbol]) -> tuple[sp.Expr, sp.Expr]:
    """law = model term + robust term (the terms carrying the switching gains)."""
    model_term = law.xreplace({g: 0 for g in robust_gains})
    return model_term, sp.expand(law - model_term)


def fbfn_program(model: Model, kin: Kinematic, sl: Sliding, n_rules: int = s.N_RULES,
                 name: str = "fbfn") -> Adaptive:
    """The FBFN-adaptive controller with ``n_rules`` rules per network."""
    net_p, net_y = paper_networks(n_rules)
    implemented = {s.sw_1: sat(s.S1 / s.phi_s), s.sw_eta: sat(s.S_eta / s.phi_eta)}
    # C_theta = model_p + robust_p over Delta_p; f_p = -model_p (derived).
    num, den = sp.fraction(sp.together(sl.C_theta))
    if sp.expand(den - sl.Delta_p) != 0:
        raise RuntimeError("C_theta's denominator is not Delta_p")
    model_p_num, robust_p_num = _split(sp.expand(num), (s.K_s1, s.K_s2))
    model_y, robust_y = _split(sp.expand(sl.C_y), (s.K_eta1, s.K_eta2))

    steps = kinematic_steps(kin) + surface_steps(sl) + model_steps(model)
    steps += [
        (_Dp, sl.Delta_p),
        (_inv_Dp, reg_inv(_Dp, s.eps_delta)),
        (_fp_nom, -model_p_num * _inv_Dp),
        (_fy_nom, -model_y),
    ]
    np_steps = network_steps(net_p, _Dp, s.S1, (s.lambda_Wp, s.lambda_Cp, s.lambda_wp))
    ny_steps = network_steps(net_y, s.G23, s.S_eta, (s.lambda_Wy, s.lambda_Cy, s.lambda_wy))
    steps += [*np_steps.steps, *ny_steps.steps]
    steps += [
        (_fhat_p, s.nominal_weight * _fp_nom + np_steps.output),
        (_fhat_y, s.nominal_weight * _fy_nom + ny_steps.output),
        (s.C_theta, -_fhat_p + robust_p_num.xreplace(implemented) * _inv_Dp),
        (s.C_y, -_fhat_y + robust_y.xreplace(implemented)),
    ]
    tau = T3 * sp.Matrix([s.C_theta, s.C_y])
    steps += [(tau_r_raw, tau[0]), (tau_l_raw, tau[1])]
    theta = Arg("theta", (*net_p.theta_symbols(), *net_y.theta_symbols()),
                "adapted parameters [W_p, c_p, omega_p, W_y, c_y, omega_y]")
    u = sp.Matrix([clip(tau_r_raw, s.tau_max), clip(tau_l_raw, s.tau_max)])
    diag = sp.Matrix([s.e1, s.e2, s.e3, V_kin, s.phi2, s.phi3, s.S_alpha, s.S_v, s.S1,
                      s.S_eta, s.C_theta, s.C_y, _fhat_p, _fhat_y, _fp_nom, _fy_nom, _Dp])
    theta0 = np.concatenate([initial_theta(net_p, s.W0_P), initial_theta(net_y, s.W0_Y)])
    program = Program(
        name,
        (X, REF, P, GAINS_FBFN, theta),
        (Out("u", u, "wheel torques [tau_r, tau_l] (N m), saturated"),
         Out("theta_next", sp.Matrix([*np_steps.theta_next, *ny_steps.theta_next]),
             "adapted parameters after one projected Euler step of (45), (60)"),
         Out("diag", diag, "[" + ", ".join(FBFN_DIAG_NAMES) + "]")),
        tuple(steps),
        doc=f"FBFN-adaptive tracking controller, Section IV, {n_rules} rules per network",
        source="derive/control/adaptive.py (fbfn_program), derive/control/fbfn.py",
        title="fuzzy basis function network adaptive controller (Section IV)",
        initial=(("theta", tuple(float(v) for v in theta0)),),
        relations=gain_rules.for_symbols(GAINS_FBFN.symbols),
        truncation=tuple((phi, s_i, truncation.threshold(n_rules))
                         for net in (np_steps, ny_steps) for phi, s_i in net.memberships),
    )
    return Adaptive(program, (net_p, net_y), theta0,
                    (*net_p.theta_names(), *net_y.theta_names()))

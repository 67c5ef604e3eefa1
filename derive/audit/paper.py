"""The paper's printed model expressions, transcribed literally, each with its equation number.

Nothing here is used to build the model or a controller: these are the inputs of the audit
(``derive.audit``), which compares each against its derived counterpart and computes a verdict.
Transcription rules: operator precedence as printed (a bracket the print leaves open stays
open), theta_dot is omega and alpha_dot is omega_alpha of the state (the print uses both), and the
groupings D_alpha, G_alpha, K_alpha, H_bar appear as the symbols the print uses. ``latex`` is the
printed form as it appears in the OCR'd text. ``marks`` flags what is garbled on the page itself.

``derived`` names the derived counterpart: "f2:<row>:<monomial>" for a term of f2 (the monomials
of ``derive.model.VELOCITY_MONOMIALS``), "g2:<i>,<j>", "grouping:<name>", "decoupled:<i>,<j>",
"f1:<i>".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from ..model import symbols as s
from ..model.symbols import (
    D_alpha,
    G_alpha,
    Iwa,
    Iwd,
    Ixx,
    Iyy,
    Izz,
    K_alpha,
    Mb,
    Mw,
    R,
    alpha,
    alpha_dot,
    b,
    cz,
    g,
    theta,
    theta_dot,
    v,
)

half = sp.Rational(1, 2)
sin, cos = sp.sin, sp.cos


@dataclass(frozen=True)
class Printed:
    """One printed quantity: where it is, what it says, and what it should be compared with."""

    equation: str
    quantity: str
    latex: str
    expr: sp.Expr
    derived: str
    marks: tuple[str, ...] = field(default_factory=tuple)


_g21 = (Mb * R**2 + 2 * Mw * R**2 + 2 * Iwa + Mb * cos(alpha) * cz * R) / D_alpha
_g22 = R / D_alpha * (Mb * cos(alpha) * cz * R + Iyy + Mb * cz**2)
_g23 = R * b / G_alpha
_G21_LATEX = r"\frac{1}{D_\alpha}(M_bR^2 + 2M_wR^2 + 2I_{wa} + M_b\cos(\alpha)c_zR)"
_NOTATION_G2 = (
    "(2) labels g2 as the 2x2 block [[g21, g22], [g23, g24]] but prints a 3x2 matrix; (4) and "
    "(6) use g21, g22, g23 for its three rows, which is the naming used here",
)

MODEL: tuple[Printed, ...] = (
    Printed("(2)", "f1", r"[v\cos\theta, v\sin\theta, \dot\theta, \dot\alpha]^T",
            sp.Matrix([v * cos(theta), v * sin(theta), theta_dot, alpha_dot]), "f1"),
    Printed("(2)", "f21 term 1", r"\frac{1}{D_\alpha}(\sin(2\alpha)\dot\theta\dot\alpha)",
            1 / D_alpha * (sin(2 * alpha) * theta_dot * alpha_dot), "f2:f21:omega^2",
            ("dimensionally meaningless as printed: 1/D_alpha times a rate squared",)),
    Printed("(2)", "f21 term 2",
            r"\frac{1}{2D_\alpha}(M_b^2 c_z^2 R^2 \sin(2\alpha)\dot\alpha^2)",
            1 / (2 * D_alpha) * (Mb**2 * cz**2 * R**2 * sin(2 * alpha) * alpha_dot**2),
            "f2:f21:omega_alpha^2"),
    Printed("(2)", "f21 term 3",
            r"\frac{1}{2D_\alpha}(-2M_b^2R^2c_z - 4I_{wa}M_bc_z - 4M_wR^2M_bc_z) g\sin(\alpha)",
            1 / (2 * D_alpha)
            * (-2 * Mb**2 * R**2 * cz - 4 * Iwa * Mb * cz - 4 * Mw * R**2 * Mb * cz)
            * g * sin(alpha),
            "f2:f21:gravity"),
    Printed("(2)", "f22 term 1", r"K_\alpha\dot\theta", K_alpha * theta_dot, "f2:f22:omega^2",
            ("dimensionally meaningless as printed: K_alpha is a length (m), f22 an "
             "acceleration (m/s^2)",)),
    Printed("(2)", "f22 term 2", r"\frac{1}{2D_\alpha}(M_b^2c_z^2R^2 g\sin(2\alpha))",
            1 / (2 * D_alpha) * (Mb**2 * cz**2 * R**2 * g * sin(2 * alpha)), "f2:f22:gravity"),
    Printed("(2)", "f22 term 3",
            r"\frac{1}{4D_\alpha}(-4I_{yy}M_bR^2c_z - 4R^2M_b^2c_z^3)\sin(\alpha)\dot\alpha^2",
            1 / (4 * D_alpha) * (-4 * Iyy * Mb * R**2 * cz - 4 * R**2 * Mb**2 * cz**3)
            * sin(alpha) * alpha_dot**2,
            "f2:f22:omega_alpha^2"),
    Printed("(2)", "f23 term 1",
            r"\frac{1}{G_\alpha}(-I_{xx} - I_{yy})R^2 - M_b c_z^2 R^2 \sin(2\alpha)\dot\alpha",
            1 / G_alpha * (-Ixx - Iyy) * R**2 - Mb * cz**2 * R**2 * sin(2 * alpha) * alpha_dot,
            "f2:f23:omega_alpha*omega",
            ("garbled on the page: a bracket is missing (1/G_alpha does not reach the second "
             "part), no theta_dot, I_yy where a yaw term needs I_zz",)),
    Printed("(2)", "f23 term 2",
            r"-\frac{1}{G_\alpha}(\sin(\alpha) R^2 M_b c_z \dot\alpha)",
            -1 / G_alpha * (sin(alpha) * R**2 * Mb * cz * alpha_dot), "f2:f23:v*omega"),
    Printed("(2)", "g2 (1,1)", _G21_LATEX, _g21, "g2:0,0", _NOTATION_G2),
    Printed("(2)", "g2 (1,2)", _G21_LATEX, _g21, "g2:0,1"),
    Printed("(2)", "g2 (2,1)", r"\frac{R}{D_\alpha}(M_b\cos(\alpha)c_zR + I_{yy} + M_bc_z^2)",
            _g22, "g2:1,0"),
    Printed("(2)", "g2 (2,2)", r"\frac{R}{D_\alpha}(M_b\cos(\alpha)c_zR + I_{yy} + M_bc_z^2)",
            _g22, "g2:1,1"),
    Printed("(2)", "g2 (3,1)", r"\frac{Rb}{G_\alpha}", _g23, "g2:2,0"),
    Printed("(2)", "g2 (3,2)", r"\frac{Rb}{G_\alpha}", _g23, "g2:2,1"),
    Printed("(2)", "D_alpha",
            r"M_b^2\cos^2(\alpha)c_z^2R^2 + ((-M_b^2 - 2M_wM_b)c_z^2 - 2I_{yy}M_w - I_{yy}M_b)R^2"
            r" - 2M_bc_z^2I_{wa} - 2I_{yy}I_{wa}",
            Mb**2 * cos(alpha) ** 2 * cz**2 * R**2
            + ((-(Mb**2) - 2 * Mw * Mb) * cz**2 - 2 * Iyy * Mw - Iyy * Mb) * R**2
            - 2 * Mb * cz**2 * Iwa - 2 * Iyy * Iwa,
            "grouping:D_alpha"),
    Printed("(2)", "G_alpha",
            r"(-M_bc_z^2 + I_{xx} - I_{zz})R^2\cos^2(\alpha) + (M_bc_z^2 + I_{xx} + 2I_{wd}"
            r" + 2b^2M_w)R^2 + 2b^2I_{wa}",
            (-Mb * cz**2 + Ixx - Izz) * R**2 * cos(alpha) ** 2
            + (Mb * cz**2 + Ixx + 2 * Iwd + 2 * b**2 * Mw) * R**2 + 2 * b**2 * Iwa,
            "grouping:G_alpha"),
    Printed("(2)", "K_alpha",
            r"K_\alpha(4D_\alpha) = (-4I_{yy}M_bR^2c_z - 3R^2M_b^2c_z^3 + M_bR^2c_z(I_{xx}"
            r" - I_{yy}))\sin(\alpha) + (M_bR^2c_z(I_{xx} - I_{zz}) + R^2M_b^2c_z^3)\sin(3\alpha)",
            ((-4 * Iyy * Mb * R**2 * cz - 3 * R**2 * Mb**2 * cz**3 + Mb * R**2 * cz * (Ixx - Iyy))
             * sin(alpha)
             + (Mb * R**2 * cz * (Ixx - Izz) + R**2 * Mb**2 * cz**3) * sin(3 * alpha))
            / (4 * D_alpha),
            "grouping:K_alpha"),
    Printed("(2)", "H_bar",
            r"\frac12 M_bR^2I_{zz} + I_{wa}I_{zz} - M_wR^2I_{xx} - I_{wa}I_{xx} - M_bc_z^2M_wR^2"
            r" - M_bc_z^2I_{wa} - \frac12 M_bR^2I_{xx} + M_wR^2I_{zz}",
            half * Mb * R**2 * Izz + Iwa * Izz - Mw * R**2 * Ixx - Iwa * Ixx
            - Mb * cz**2 * Mw * R**2 - Mb * cz**2 * Iwa - half * Mb * R**2 * Ixx + Mw * R**2 * Izz,
            "grouping:H_bar",
            ("defined but never used in the printed f2; it is the coefficient of "
             "sin(2 alpha) theta_dot^2 / D_alpha that f21 term 1 lacks",)),
    Printed("(6)", "(6) input (1,1)", "g_{21}(x)", _g21, "decoupled:0,0"),
    Printed("(6)", "(6) input (1,2)", "0", sp.Integer(0), "decoupled:0,1"),
    Printed("(6)", "(6) input (2,1)", "g_{22}(x)", _g22, "decoupled:1,0"),
    Printed("(6)", "(6) input (2,2)", "0", sp.Integer(0), "decoupled:1,1"),
    Printed("(6)", "(6) input (3,1)", "0", sp.Integer(0), "decoupled:2,0"),
    Printed("(6)", "(6) input (3,2)", "g_{23}(x)", _g23, "decoupled:2,1"),
)

# (3) as printed: [tau_l; tau_r] = T [C_theta; C_y]. Rewritten for u = [tau_r; tau_l] of (2).
EQ3_PRINTED_T = sp.Matrix([[half, half], [half, -half]])

# (6) as printed, the 3x2 input matrix for [C_theta; C_y] (g's from (2)).
EQ6_PRINTED = sp.Matrix([[_g21, 0], [_g22, 0], [0, _g23]])
G2_PRINTED = sp.Matrix([[_g21, _g21], [_g22, _g22], [_g23, _g23]])


# --- Section III: the tracking controller as printed ------------------------------------------

_sgn1, _sgnE = s.sw_1, s.sw_eta
_Dp = s.r1 * s.G22 + s.r2 * s.G21

CONTROL: tuple[Printed, ...] = (
    Printed("(12)", "e1_dot", r"\omega e_2 - v + v_r\cos e_3",
            s.omega * s.e2 - s.v + s.v_r * cos(s.e3), "kin:de1"),
    Printed("(12)", "e2_dot", r"-\omega e_1 + v_r\sin e_3",
            -s.omega * s.e1 + s.v_r * sin(s.e3), "kin:de2"),
    Printed("(12)", "e3_dot", r"\omega_r - \omega", s.omega_r - s.omega, "kin:de3"),
    Printed("(13)", "ebar3", r"e_3 + \alpha e_2", s.e3 + alpha * s.e2, "kin:ebar3",
            ("'alpha' here is not the tilt: (14) differentiates it with k3",)),
    Printed("(14)", "ebar3_dot", r"\omega_r - \omega + k_3(-\omega e_1 + v_r\sin e_3)",
            s.omega_r - s.omega + s.k3 * (-s.omega * s.e1 + s.v_r * sin(s.e3)), "kin:debar3"),
    Printed("(15)", "v = phi2", r"k_1 e_1 + v_r\cos e_3", s.k1 * s.e1 + s.v_r * cos(s.e3),
            "kin:phi2"),
    Printed("(15)", "omega = phi3",
            r"\frac{1}{1 + k_3 e_1}(k_2\bar e_3 + v_r\frac{\sin e_3}{\bar e_3}e_2"
            r" + \alpha v_r\sin e_3 + \omega_r)",
            1 / (1 + s.k3 * s.e1) * (s.k2 * s.ebar3 + s.v_r * sin(s.e3) / s.ebar3 * s.e2
                                     + alpha * s.v_r * sin(s.e3) + s.omega_r),
            "kin:phi3", ("'alpha' again stands for k3",)),
    Printed("(17)", "S_eta_dot", r"f_{23}(x) + (R b/G_\alpha) C_y - \dot\phi_3",
            s.F23 + (R * b / G_alpha) * s.C_y - s.dphi3, "sl:S_eta_rate"),
    Printed("(18)", "C_y",
            r"\frac{G_\alpha}{R b}[-f_{23}(x) + \dot\phi_3 - K_{\eta\omega1}\,sgn(S_\eta)"
            r" - K_{\eta\omega2} S_\eta]",
            G_alpha / (R * b) * (-s.F23 + s.dphi3 - s.K_eta1 * _sgnE - s.K_eta2 * s.S_eta),
            "sl:C_y"),
    Printed("(24)", "S_alpha_dot", r"f_{21}(x) + g_{21}(x)C_\theta + K_\alpha\dot\alpha",
            s.F21 + s.G21 * s.C_theta + s.k_alpha * alpha_dot, "sl:S_alpha_rate"),
    Printed("(25)", "S_v_dot", r"f_{22}(x) + g_{22}(x)C_\theta - \dot\phi_2",
            s.F22 + s.G22 * s.C_theta - s.dphi2, "sl:S_v_rate"),
    Printed("(27)", "S1_dot",
            r"r_1[f_{22} + g_{22}C_\theta - \dot\phi_2] + r_2[f_{21} + g_{21}C_\theta"
            r" + K_\alpha\dot\alpha]",
            s.r1 * (s.F22 + s.G22 * s.C_theta - s.dphi2)
            + s.r2 * (s.F21 + s.G21 * s.C_theta + s.k_alpha * alpha_dot), "sl:S1_rate"),
    Printed("(28)", "C_theta (tau_p)",
            r"\frac{1}{r_1 g_{21} + r_2 g_{22}}[-r_1 f_{21} - r_2 f_{22} - r_1 k_\alpha\dot\alpha"
            r" + r_2\dot\phi_2 - K_{s1}\,sgn(S_1) - K_{s2} S_1]",
            1 / (s.r1 * s.G21 + s.r2 * s.G22)
            * (-s.r1 * s.F21 - s.r2 * s.F22 - s.r1 * s.k_alpha * alpha_dot + s.r2 * s.dphi2
               - s.K_s1 * _sgn1 - s.K_s2 * s.S1),
            "sl:C_theta", ("printed as tau_p; it is the law for C_theta",)),
    Printed("(31)", "C_theta model term (-f_p)",
            r"-\hat f_p,\ f_p = \frac{1}{r_1 g_{22} + r_2 g_{21}}[-r_1 f_{22} - r_2 f_{21}"
            r" - r_2 K_\alpha\dot\alpha + r_1\dot\phi_2]",
            -(1 / _Dp) * (-s.r1 * s.F22 - s.r2 * s.F21 - s.r2 * s.k_alpha * alpha_dot
                          + s.r1 * s.dphi2),
            "sl:C_theta_model"),
    Printed("(31)", "C_theta robust term",
            r"-K_{SS1}\,sgn(S_1) - K_{SS2}S_1,\ K_{SSi} = \frac{K_{Si}}{r_1 g_{22} + r_2 g_{21}}",
            -(s.K_s1 / _Dp) * _sgn1 - (s.K_s2 / _Dp) * s.S1, "sl:C_theta_robust"),
)


# --- Section IV: the adaptive laws as printed (one rule, scalar form) --------------------------

from ..control import fbfn as _fb  # noqa: E402

# One rule's centres and width, f_p of (31) and its estimate: shared with the derived side of
# the adaptive audit (``audit_adaptive``); _c, _wi are their short names in the formulas below.
RULE_CENTRES = sp.symbols("c_1:6", real=True)
RULE_WIDTH = sp.Symbol("omegahat_i", positive=True)
_c, _wi = RULE_CENTRES, RULE_WIDTH
F_P, FHAT_P, _fy, _fhy = sp.symbols("f_p fhat_p f_y fhat_y", real=True)
_Dp_s, _Dy_s = _fb.Delta_sym, _fb.Delta_sym
_KSS1, _KSS2 = s.K_s1 / _Dp, s.K_s2 / _Dp

ADAPTIVE: tuple[Printed, ...] = (
    Printed("(36)", "Phi_p (rule i)",
            r"\exp\{-[(\alpha - c_1)^2 + (\omega_\alpha - c_2)^2 + (\dot\theta - c_3)^2"
            r" + (\dot\phi_2 - c_4)^2]\hat\omega_i\}",
            sp.exp(-((alpha - _c[0]) ** 2 + (s.omega_alpha - _c[1]) ** 2
                     + (theta_dot - _c[2]) ** 2 + (s.dphi2 - _c[3]) ** 2) * _wi),
            "ad:basis_p",
            ("one width for inputs of different units: the implementation divides each input "
             "by a scale sigma (a gain) first",)),
    Printed("(52)", "Phi_y (rule i)",
            r"\exp\{-(\alpha - c_1)^2 + (\omega_\alpha - c_2)^2 + (\theta - c_3)^2 + (v - c_4)^2"
            r" + (\dot\phi_3 - c_5)^2\}\hat\omega_i",
            sp.exp(-(alpha - _c[0]) ** 2 + (s.omega_alpha - _c[1]) ** 2 + (theta - _c[2]) ** 2
                   + (v - _c[3]) ** 2 + (s.dphi3 - _c[4]) ** 2) * _wi,
            "ad:basis_y",
            ("bracket misplaced (only the first square is negated, the width multiplies the "
             "exponential); theta where f_y depends on theta_dot",)),
    Printed("(37)", "f_p expansion",
            r"\tilde W\hat\Phi + \hat W\tilde\Phi + \tilde W\Phi^* + \tilde W\tilde\Phi"
            r" + \epsilon^*",
            _fb.W_tld * _fb.Phi_hat + _fb.W_hat * _fb.Phi_tld + _fb.W_tld * _fb.Phi_star
            + _fb.W_tld * _fb.Phi_tld + _fb.eps_star,
            "ad:f_expansion", ("printed as f-hat_p; the identity is for f_p",)),
    Printed("(40)", "S1_dot (first line)",
            r"\Delta_p[C_p + \frac{r_1 f_{22} + r_2 f_{21}}{\Delta_p} + \frac{r_1 K_\alpha\alpha"
            r" - r_1\dot\phi_3}{\Delta_p}]",
            _Dp * (s.C_theta + (s.r1 * s.F22 + s.r2 * s.F21) / _Dp
                   + (s.r1 * s.k_alpha * alpha - s.r1 * s.dphi3) / _Dp),
            "sl:S1_rate"),
    Printed("(40)", "S1_dot under (32)",
            r"\Delta_p[-\hat f_p - K_{SS1}\,sgn(S_1) - K_{SS2}S_1 + f_p]",
            _Dp * (-FHAT_P - _KSS1 * s.sw_1 - _KSS2 * s.S1 + F_P), "ad:S1_rate_adaptive"),
    Printed("(45)", "W_p rate", r"\lambda_{W_p}\Delta_p\hat\Phi_p S_1",
            _fb.lam_W_sym * _Dp_s * _fb.Phi_hat * s.S1, "ad:W_rate_p"),
    Printed("(45)", "c_p rate", r"\lambda_{C_p}A_p^T\tilde W_p S_1\Delta_p",
            _fb.lam_C_sym * _fb.A_p * _fb.W_tld * s.S1 * _Dp_s, "ad:C_rate_p",
            ("W-tilde = W* - W-hat contains the unknown ideal weights: not implementable",)),
    Printed("(45)", "omega_p rate", r"\lambda_{\omega_p}B_p^T\tilde W_p S_1\Delta_p",
            _fb.lam_w_sym * _fb.B_p * _fb.W_tld * s.S1 * _Dp_s, "ad:w_rate_p",
            ("W-tilde again",)),
    Printed("(47)", "C_y",
            r"-f_y - \frac{G_\alpha K_{\eta\omega1}}{R b}sgn(S_\eta) - \frac{G_\alpha"
            r" K_{\eta\omega2}}{R b}S_\eta,\ f_y = \frac{G_\alpha f_{23}}{R b}"
            r" - \frac{G_\alpha\dot\phi_3}{R b}",
            -(G_alpha * s.F23 / (R * b) - G_alpha * s.dphi3 / (R * b))
            - G_alpha * s.K_eta1 / (R * b) * s.sw_eta - G_alpha * s.K_eta2 / (R * b) * s.S_eta,
            "sl:C_y"),
    Printed("(56)", "S_eta_dot", r"\frac{R b}{G_\alpha}[C_y + f_y]",
            R * b / G_alpha * (s.C_y + (G_alpha * s.F23 / (R * b) - G_alpha * s.dphi3
                                        / (R * b))), "sl:S_eta_rate"),
    Printed("(60)", "W_y rate", r"\dot{\tilde W}_y = \lambda_{W_y}\Delta_y\hat\Phi_y S_\eta",
            _fb.lam_W_sym * _Dy_s * _fb.Phi_hat * s.S_eta, "ad:Wtilde_rate_y",
            ("the dot sits on W-tilde; read as the rate of W-hat it matches",)),
    Printed("(60)", "c_y rate", r"\dot{\tilde C}_y = \lambda_{C_y}A_y^T\tilde W_y\Delta_y S_\eta",
            _fb.lam_C_sym * _fb.A_p * _fb.W_tld * _Dy_s * s.S_eta, "ad:Ctilde_rate_y"),
    Printed("(60)", "omega_y rate",
            r"\dot{\tilde\omega}_y = \lambda_{\omega_y}B_y^T\tilde W_y\Delta_y S_\eta",
            _fb.lam_w_sym * _fb.B_p * _fb.W_tld * _Dy_s * s.S_eta, "ad:wtilde_rate_y"),
)

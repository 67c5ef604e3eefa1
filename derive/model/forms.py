"""The derived model in the paper's form (2), its groupings and the decomposition (3)-(6).

Form (2): x_dot = f(x) + g(x) u with x = [x, y, theta, alpha, omega_alpha, v, omega] and
u = [tau_r, tau_l]. f1 = [v cos theta, v sin theta, omega, omega_alpha] comes from the null-space
speeds of ``derive.model.mechanics``; f2 and g2 from solving its 3x3 mass-matrix system.

Groupings, as they fall out of the derivation (each computed, none copied):

* D_alpha = -R^2 det(M_planar), M_planar the 2x2 pitch/forward block of the mass matrix. The
  factor -R^2 is the scaling at which g21's numerator is a polynomial with the terms
  Mb R^2 + 2 Mw R^2 + 2 Iwa + Mb c_z R cos(alpha), as the paper writes it; D_alpha < 0.
* G_alpha = R^2 J(alpha), J the yaw inertia (the 1x1 yaw block), so that g23 = R b / G_alpha.
* K_alpha: the coefficient of omega^2 in f22 (a length, m).
* H_bar: the coefficient of sin(2 alpha) omega^2 / D_alpha in f21 (independent of alpha).

Decomposition (3): we read (3) as [tau_r; tau_l] = [[1/2, 1/2], [1/2, -1/2]] [C_theta; C_y],
i.e. C_theta = tau_r + tau_l (common torque) and C_y = tau_r - tau_l (differential torque). The
print puts [tau_l; tau_r] on the left of (3) while (2) defines u = [tau_r; tau_l]; taking (3)
literally gives omega_dot = f23 - (R b / G_alpha) C_y, contradicting (4), (6), (17), (18) and the
claim Delta_y = R b / G_alpha > 0 of (56). Our reading keeps all of those.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import symbols as s
from .mechanics import Mechanics

# The velocity monomials the terms of f2 are split by; each derived term is coeff(alpha) * m.
VELOCITY_MONOMIALS: tuple[tuple[str, sp.Expr], ...] = (
    ("omega^2", s.omega**2),
    ("omega_alpha^2", s.omega_alpha**2),
    ("omega_alpha*omega", s.omega_alpha * s.omega),
    ("v*omega", s.v * s.omega),
    ("gravity", sp.Integer(1)),
)

# (3), our reading: [tau_r; tau_l] = T3 [C_theta; C_y].
T3 = sp.Matrix([[sp.Rational(1, 2), sp.Rational(1, 2)], [sp.Rational(1, 2), -sp.Rational(1, 2)]])


@dataclass(frozen=True)
class Model:
    """Form (2) and its pieces, all in plain symbols of ``derive.model.symbols``."""

    f: sp.Matrix  # 7x1
    g: sp.Matrix  # 7x2
    f2: sp.Matrix  # 3x1: f21, f22, f23
    g2: sp.Matrix  # 3x2
    groupings: dict[str, sp.Expr]  # D_alpha, G_alpha, K_alpha, H_bar
    f2_terms: dict[str, dict[str, sp.Expr]]  # "f21" -> monomial name -> term
    numerators: dict[str, tuple[sp.Expr, str]]  # "f21", "g22_r", ... -> (numerator, denominator)
    decoupled_input: sp.Matrix  # 3x2 input matrix of (6) for [C_theta; C_y]
    energy: sp.Expr
    mass: sp.Matrix  # 3x3 reduced mass matrix of derive.mechanics
    forcing: sp.Matrix  # 3x1 reduced forcing (with the torques)
    wheel_rates_relative: tuple[sp.Expr, sp.Expr]



def _split_terms(expr: sp.Expr) -> dict[str, sp.Expr]:
    """Split a function of (alpha, nu) into coeff(alpha) * velocity monomial terms."""
    poly = sp.Poly(sp.expand(expr), s.omega_alpha, s.v, s.omega)
    terms: dict[str, sp.Expr] = {}
    rest = sp.expand(expr)
    for name, mono in VELOCITY_MONOMIALS:
        exps = sp.Poly(mono, s.omega_alpha, s.v, s.omega).monoms()[0]
        coeff = poly.coeff_monomial(exps)
        if coeff != 0:
            terms[name] = coeff * mono
            rest -= coeff * mono
    if sp.expand(rest) != 0:
        raise RuntimeError(f"f2 has terms outside the expected monomials: {rest}")
    return terms


def build_model(mech: Mechanics, groupings: bool = True) -> Model:
    """Bring the reduced dynamics to form (2) and compute the groupings (derived).

    ``groupings=False``: skip D_alpha, ..., H_bar and the term split (the paper's groupings,
    for the audit of the printed model; the model with the rotors, ``derive.model.actuators.
    rotor_mechanics``, has terms the print's groupings do not, and is audited with J_m = 0).
    """
    M = mech.mass
    if M[0, 2] != 0 or M[1, 2] != 0 or M[2, 0] != 0 or M[2, 1] != 0:
        raise RuntimeError("mass matrix is not block diagonal: yaw couples to pitch/forward")
    Mp = M[:2, :2]
    det = sp.expand(Mp.det())
    J = M[2, 2]
    u = sp.Matrix(s.INPUT)
    Fu = mech.forcing.jacobian(u)
    F0 = mech.forcing.xreplace({s.tau_r: 0, s.tau_l: 0})

    D = sp.expand(-(s.R**2) * det)
    G = sp.expand(s.R**2 * J)

    # Numerators over D_alpha (pitch, forward) and G_alpha (yaw): f2i = N2i / denominator.
    num_p = (-(s.R**2) * Mp.adjugate() * F0[:2, 0]).applyfunc(sp.expand)
    num_gp = (-(s.R**2) * Mp.adjugate() * Fu[:2, :]).applyfunc(sp.expand)
    num_y = sp.expand(s.R**2 * F0[2])
    f21 = num_p[0] / D
    f22 = num_p[1] / D
    f23 = num_y / G
    f2 = sp.Matrix([f21, f22, f23])
    num_gy = (s.R**2 * Fu[2:, :]).applyfunc(sp.expand)
    g2 = sp.Matrix.vstack(num_gp / D, num_gy / G)
    numerators = {"f21": (num_p[0], "D_alpha"), "f22": (num_p[1], "D_alpha"),
                  "f23": (num_y, "G_alpha")}
    for i, row in enumerate(("g21", "g22")):
        for j, wheel in enumerate(("r", "l")):
            numerators[f"{row}_{wheel}"] = (num_gp[i, j], "D_alpha")
    numerators["g23_r"], numerators["g23_l"] = (num_gy[0], "G_alpha"), (num_gy[1], "G_alpha")

    f1 = sp.Matrix([mech.speeds[0], mech.speeds[1], mech.speeds[2], mech.speeds[3]])
    f = sp.Matrix.vstack(f1, f2)
    g = sp.Matrix.vstack(sp.zeros(4, 2), g2)
    decoupled = g2 * T3
    found: dict[str, sp.Expr] = {}
    terms: dict[str, dict[str, sp.Expr]] = {}
    if groupings:
        K_alpha = sp.factor(sp.diff(num_p[1], s.omega, 2) / 2) / D
        H_bar = sp.simplify(sp.diff(num_p[0], s.omega, 2) / 2 / sp.sin(2 * s.alpha))
        if H_bar.has(s.alpha):
            raise RuntimeError(f"H_bar depends on alpha: {H_bar}")
        found = {"D_alpha": D, "G_alpha": G, "K_alpha": K_alpha, "H_bar": sp.expand(H_bar)}
        dens = {"D_alpha": D, "G_alpha": G}
        terms = {name: {k: t / dens[den] for k, t in _split_terms(num).items()}
                 for name, (num, den) in numerators.items() if name.startswith("f")}
    return Model(
        f=f,
        g=g,
        f2=f2,
        g2=g2,
        groupings=found,
        f2_terms=terms,
        numerators=numerators,
        decoupled_input=decoupled,
        energy=mech.kinetic + mech.potential,
        mass=mech.mass,
        forcing=mech.forcing,
        wheel_rates_relative=mech.wheel_rates_relative,
    )


def grouped_terms(model: Model) -> dict[str, dict[str, sp.Expr]]:
    """Each term of f2 over the grouping symbols D_alpha, G_alpha, with K_alpha and H_bar.

    "f21" -> monomial name -> term; "g21_r", ... -> {"": entry}. Substituting the derived
    groupings back gives the derived f2 and g2 exactly (tested).
    """
    special = {
        ("f21", "omega^2"): s.H_bar * sp.sin(2 * s.alpha) * s.omega**2 / s.D_alpha,
        ("f22", "omega^2"): s.K_alpha * s.omega**2,
    }
    out: dict[str, dict[str, sp.Expr]] = {}
    for name, (num, den) in model.numerators.items():
        dsym = s.G_alpha if den == "G_alpha" else s.D_alpha
        if name.startswith("f"):
            out[name] = {
                k: special.get((name, k), sp.factor(t) / dsym)
                for k, t in _split_terms(num).items()
            }
        else:
            out[name] = {"": sp.factor(num) / dsym}
    return out


def grouped_forms(model: Model) -> dict[str, sp.Expr]:
    """f21, f22, f23 and the g2 entries ("g21_r", ...) written with the grouping symbols."""
    return {name: sp.Add(*terms.values()) for name, terms in grouped_terms(model).items()}


def grouping_forms(model: Model) -> dict[str, sp.Expr]:
    """The groupings as they are best compared with the print: K_alpha over the symbol D_alpha."""
    num_k = sp.factor(sp.diff(model.numerators["f22"][0], s.omega, 2) / 2)
    return {
        "D_alpha": model.groupings["D_alpha"],
        "G_alpha": model.groupings["G_alpha"],
        "K_alpha": num_k / s.D_alpha,
        "H_bar": model.groupings["H_bar"],
    }


def grouping_values(model: Model) -> dict[sp.Symbol, sp.Expr]:
    """Grouping symbol -> derived expression in parameters and state only."""
    return {
        s.D_alpha: model.groupings["D_alpha"],
        s.G_alpha: model.groupings["G_alpha"],
        s.K_alpha: model.groupings["K_alpha"],
        s.H_bar: model.groupings["H_bar"],
    }

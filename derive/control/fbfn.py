"""Fuzzy basis function networks (29)-(30), (36), (52) and their update laws (45), (60).

Basis (36), one scalar width per rule: Phi_i(z) = exp(-omega_i * sum_j (z_j - c_ij)^2), output
f_hat = sum_i W_i Phi_i. The inputs are scaled, z_j = input_j / sigma_j (sigma a gain), so that
one width per rule means the same spread along every input; centres are in scaled units.

The networks:

* f_p with inputs (alpha, omega_alpha, theta_dot, phi2_dot) as (36): in place of the model term
  of the C_theta law. f_p is defined with the sign that makes (32) the derived law,
  f_p = (r1 f22 + r2 f21 + r2 k_alpha omega_alpha - r1 phi2_dot) / Delta_p (the print's (31)
  has the opposite sign; see the audit).
* f_y with inputs (alpha, omega_alpha, theta_dot, v, phi3_dot): (51)-(52) print theta where
  theta_dot belongs: f_y = G_alpha (f23 - phi3_dot) / (R b) depends on alpha (through G_alpha
  and f23), omega_alpha, v and omega = theta_dot (f23) and phi3_dot, and on nothing of the yaw
  angle theta itself (the dynamics are invariant under a rotation of the plane).

Update laws. The sliding dynamics are S1_dot = Delta_p (f_p - f_hat_p) - (K_s1 sat + K_s2 S1)
and S_eta_dot = Delta_y (f_y - f_hat_y) - (K_eta1 sat + K_eta2 S_eta) (Delta_y = R b / G_alpha).
With the ideal network W*, c*, omega* (f_p = W*^T Phi* + eps*), W~ = W* - W^, and the Taylor
expansion Phi~ = A c~ + B omega~ + h (A = dPhi/dc, B = dPhi/domega, derived here by
differentiation),

    f_p - f_hat_p = W~^T Phi^ + W^^T (A c~ + B omega~) + eps,
    eps = W^^T h + W~^T Phi~ + eps*   (bounded while the parameters are),

and V1 = S1^2/2 + W~^T W~/(2 lambda_W) + c~^T c~/(2 lambda_C) + omega~^T omega~/(2 lambda_omega)
has V1_dot = -S1 (K_s1 sat + K_s2 S1) + Delta_p S1 eps once

    W^_dot = lambda_W Delta_p S1 Phi^,   c^_dot = lambda_C Delta_p S1 A^T W^,
    omega^_dot = lambda_omega Delta_p S1 B^T W^.

The printed (45) and (60) write W~ in the centre and width laws: W~ contains the unknown W*,
so they cannot be implemented. The term that the c~, omega~ parts of V1_dot cancel is
W^^T (A c~ + B omega~) (it is the W^^T Phi~ part of the expansion), hence W^ in the realisable
laws above; the cross term W~^T Phi~ joins eps. Outside the boundary layer V1_dot < 0 when
K_s1 > |Delta_p| sup|eps|, which the laws do not need the sign of Delta_p for (they carry
Delta_p itself); on the derived model Delta_p < 0 for |alpha| < 2 rad, as (40)-(42) assume.

Discretisation at the control rate (explicit Euler, period ``dt``) followed by projection on a
box: |W_i| <= W_max, |c_ij| <= c_max, width_min <= omega_i <= width_max with width_min > 0. The
projection of the Euler step onto a convex box containing the ideal parameters never increases
the distance to them, so it keeps the Lyapunov argument and bounds every parameter (widths
stay positive).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..codegen.program import Arg, Clip, Out, Program
from ..functions import P
from ..model import symbols as s


@dataclass(frozen=True)
class Network:
    """One FBFN: its inputs, scales, and the symbols of its adapted parameters."""

    name: str  # "p" or "y"
    inputs: tuple[sp.Expr, ...]  # expressions in the controller's symbols
    input_names: tuple[str, ...]
    scales: tuple[sp.Symbol, ...]  # sigma gains
    n_rules: int
    W: tuple[sp.Symbol, ...]  # (n,)
    C: tuple[tuple[sp.Symbol, ...], ...]  # (n, d)
    w: tuple[sp.Symbol, ...]  # (n,) widths

    @property
    def d(self) -> int:
        return len(self.inputs)

    def theta_symbols(self) -> tuple[sp.Symbol, ...]:
        """Layout within theta: W (n), then C row by row (n*d), then widths (n)."""
        return (*self.W, *(c for row in self.C for c in row), *self.w)

    def theta_names(self) -> tuple[str, ...]:
        n = self.name
        return (*(f"W_{n}[{i}]" for i in range(self.n_rules)),
                *(f"c_{n}[{i},{self.input_names[j]}]" for i in range(self.n_rules)
                  for j in range(self.d)),
                *(f"omega_{n}[{i}]" for i in range(self.n_rules)))


def make_network(name: str, inputs: tuple[sp.Expr, ...], input_names: tuple[str, ...],
                 scales: tuple[sp.Symbol, ...], n_rules: int) -> Network:
    d = len(inputs)
    W = tuple(sp.Symbol(f"W_{name}{i}", real=True) for i in range(n_rules))
    C = tuple(tuple(sp.Symbol(f"c_{name}{i}_{j}", real=True) for j in range(d))
              for i in range(n_rules))
    w = tuple(sp.Symbol(f"omega_{name}{i}", real=True) for i in range(n_rules))
    return Network(name, inputs, input_names, scales, n_rules, W, C, w)


def basis(z: tuple[sp.Expr, ...], c: tuple[sp.Expr, ...], width: sp.Expr) -> sp.Expr:
    """(36): exp(-width * sum_j (z_j - c_j)^2)."""
    return sp.exp(-width * sp.Add(*((zj - cj) ** 2 for zj, cj in zip(z, c, strict=True))))


def jacobians(phi: sp.Expr, c: tuple[sp.Symbol, ...], width: sp.Symbol
              ) -> tuple[tuple[sp.Expr, ...], sp.Expr]:
    """A_i = dPhi_i/dc_i (one row) and B_i = dPhi_i/domega_i, by differentiation."""
    return tuple(sp.diff(phi, cj) for cj in c), sp.diff(phi, width)


def paper_networks(n_rules: int = s.N_RULES) -> tuple[Network, Network]:
    """f_p with the inputs of (36), f_y with those of (52) (theta_dot for the printed theta)."""
    net_p = make_network("p", (s.alpha, s.omega_alpha, s.omega, s.dphi2),
                         ("alpha", "omega_alpha", "theta_dot", "phi2_dot"), s.SIGMA_P, n_rules)
    net_y = make_network("y", (s.alpha, s.omega_alpha, s.omega, s.v, s.dphi3),
                         ("alpha", "omega_alpha", "theta_dot", "v", "phi3_dot"), s.SIGMA_Y,
                         n_rules)
    return net_p, net_y


@dataclass(frozen=True)
class NetworkSteps:
    """Assignments computing one network's output and its updated parameters."""

    steps: tuple[tuple[sp.Symbol, sp.Expr], ...]
    output: sp.Symbol  # f_hat
    theta_next: tuple[sp.Expr, ...]  # in the layout of Network.theta_symbols
    #: Per rule (Phi_i, s_i = omega_i d2_i): the membership and its exponent, which a target
    #: may truncate (``truncation``).
    memberships: tuple[tuple[sp.Symbol, sp.Symbol], ...] = ()


def _clip(z: sp.Expr, lo: sp.Expr, hi: sp.Expr) -> sp.Expr:
    return Clip(z, lo, hi)


def network_steps(net: Network, delta: sp.Expr, surface: sp.Symbol,
                  rates: tuple[sp.Symbol, sp.Symbol, sp.Symbol]) -> NetworkSteps:
    """Basis values, output, and the projected Euler step of the realisable laws.

    delta: Delta_p (or Delta_y); surface: S1 (or S_eta); rates: (lambda_W, lambda_C, lambda_w).
    """
    lam_W, lam_C, lam_w = rates
    z_syms = tuple(sp.Symbol(f"z_{net.name}{j}", real=True) for j in range(net.d))
    steps: list[tuple[sp.Symbol, sp.Expr]] = [
        (zs, inp / sc) for zs, inp, sc in zip(z_syms, net.inputs, net.scales, strict=True)
    ]
    gain = sp.Symbol(f"adapt_{net.name}", real=True)
    steps.append((gain, s.T_s * delta * surface))
    # One generic rule, differentiated once: A and B are Phi times a polynomial in (z - c);
    # B/Phi is minus the squared distance, which the basis computes anyway (a step of its own).
    c_gen = tuple(sp.Symbol(f"cgen_{j}", real=True) for j in range(net.d))
    w_gen = sp.Symbol("wgen", positive=True)
    dist2 = sp.Add(*((zj - cj) ** 2 for zj, cj in zip(z_syms, c_gen, strict=True)))
    phi_gen = basis(z_syms, c_gen, w_gen)
    A_gen, B_gen = jacobians(phi_gen, c_gen, w_gen)
    A_gen = tuple(sp.simplify(a / phi_gen) for a in A_gen)
    B_gen = sp.simplify(B_gen / phi_gen)
    if sp.expand(B_gen + dist2) != 0:
        raise RuntimeError(f"dPhi/domega / Phi is not minus the squared distance: {B_gen}")
    phis, memberships = [], []
    theta_W, theta_C, theta_w = [], [], []
    for i in range(net.n_rules):
        rule = {**dict(zip(c_gen, net.C[i], strict=True)), w_gen: net.w[i]}
        phi_sym = sp.Symbol(f"Phi_{net.name}{i}", real=True)
        d2_sym = sp.Symbol(f"d2_{net.name}{i}", real=True)
        s_sym = sp.Symbol(f"s_{net.name}{i}", real=True)
        steps.append((d2_sym, dist2.xreplace(rule)))
        steps.append((s_sym, net.w[i] * d2_sym))  # the exponent a truncation tests
        steps.append((phi_sym, sp.exp(-s_sym)))
        phis.append(phi_sym)
        memberships.append((phi_sym, s_sym))
        A_i = tuple(a.xreplace(rule) * phi_sym for a in A_gen)
        B_i = -d2_sym * phi_sym
        # Each rule's updates are steps right after its basis value, so code generators can
        # finish one rule before starting the next (short live ranges on a microcontroller).
        new_W = sp.Symbol(f"Wnext_{net.name}{i}", real=True)
        new_C = tuple(sp.Symbol(f"cnext_{net.name}{i}_{j}", real=True) for j in range(net.d))
        new_w = sp.Symbol(f"wnext_{net.name}{i}", real=True)
        steps.append((new_W, _clip(net.W[i] + lam_W * gain * phi_sym, -s.W_max, s.W_max)))
        steps.extend((nc, _clip(c + lam_C * gain * net.W[i] * a, -s.c_max, s.c_max))
                     for nc, c, a in zip(new_C, net.C[i], A_i, strict=True))
        steps.append((new_w, _clip(net.w[i] + lam_w * gain * net.W[i] * B_i, s.width_min,
                                   s.width_max)))
        theta_W.append(new_W)
        theta_C.extend(new_C)
        theta_w.append(new_w)
    out = sp.Symbol(f"fhat_{net.name}_net", real=True)
    steps.append((out, sp.Add(*(W * ph for W, ph in zip(net.W, phis, strict=True)))))
    return NetworkSteps(tuple(steps), out, (*theta_W, *theta_C, *theta_w), tuple(memberships))


def halton(n: int, d: int) -> np.ndarray:
    """The first n points (skipping 0) of the Halton sequence in [-1, 1]^d, shape (n, d)."""
    primes = (2, 3, 5, 7, 11, 13, 17, 19)[:d]
    out = np.zeros((n, d))
    for j, base in enumerate(primes):
        for i in range(n):
            k, f, r = i + 1, 1.0, 0.0
            while k > 0:
                f /= base
                r += f * (k % base)
                k //= base
            out[i, j] = r
    return 2.0 * out - 1.0


def initial_theta(net: Network, weight0: float) -> np.ndarray:
    """Initial parameters: weights as the paper, centres a Halton set over [-1, 1]^d of the
    scaled inputs (an even cover for any rule count; a full grid would need m^d rules, 3^5 = 243
    for the yaw network), widths 1/h^2 with h = 2 n^(-1/d) the typical spacing, so that
    neighbouring rules overlap at exp(-1)."""
    n, d = net.n_rules, net.d
    centres = halton(n, d)
    h = 2.0 * n ** (-1.0 / d)
    return np.concatenate([np.full(n, weight0), centres.ravel(), np.full(n, 1.0 / h**2)])


# --- The update laws, derived from the Lyapunov function (one rule, scalar form) -------------

W_star, W_hat, W_tld = sp.symbols("W^* W_hat W_tilde", real=True)
Phi_star, Phi_hat, Phi_tld = sp.symbols("Phi^* Phi_hat Phi_tilde", real=True)
C_tld, w_tld, h_rem, eps_star = sp.symbols("c_tilde omega_tilde h_p epsilon^*", real=True)
A_p, B_p = sp.symbols("A_p B_p", real=True)
Delta_sym, lam_W_sym, lam_C_sym, lam_w_sym = sp.symbols("Delta lambda_W lambda_C lambda_omega",
                                                         real=True)
f_true, f_hat = sp.symbols("f_p fhat_p", real=True)
W_hat_dot, C_hat_dot, w_hat_dot = sp.symbols("What_dot Chat_dot omegahat_dot", real=True)

# Tilde quantities are ideal minus estimate; the probe of the audit evaluates them so.
TILDES = {W_tld: W_star - W_hat, Phi_tld: Phi_star - Phi_hat}


@dataclass(frozen=True)
class UpdateLaws:
    """The realisable laws (45)/(60) for one rule, solved from V_dot, and the pieces."""

    error_expansion: sp.Expr  # f - f_hat in W~, W^, A c~, B omega~, eps
    W_rate: sp.Expr
    C_rate: sp.Expr
    w_rate: sp.Expr
    V_dot: sp.Expr  # what is left of V_dot under the laws


def derive_update_laws(surface: sp.Symbol = s.S1, robust: sp.Expr | None = None) -> UpdateLaws:
    """Solve V_dot's W~, c~, omega~ terms to zero for the estimate rates (one rule).

    f - f_hat = W* Phi* - W^ Phi^ = W~ Phi^ + W^ Phi~ + W~ Phi~ (exact), Phi~ = A c~ + B omega~
    + h; the W~ Phi~ and W^ h parts are lumped into eps (bounded), leaving the terms the
    estimates can cancel.
    """
    exact = sp.expand((W_tld * Phi_hat + W_hat * Phi_tld + W_tld * Phi_tld).xreplace(TILDES))
    if sp.expand(exact - (W_star * Phi_star - W_hat * Phi_hat)) != 0:
        raise RuntimeError("the FBFN error expansion is not an identity")
    err = W_tld * Phi_hat + W_hat * (A_p * C_tld + B_p * w_tld) + eps_star
    robust = -(s.K_s1 * s.sw_1 + s.K_s2 * surface) if robust is None else robust
    S_dot = Delta_sym * err + robust
    V_dot = (surface * S_dot - W_tld * W_hat_dot / lam_W_sym - C_tld * C_hat_dot / lam_C_sym
             - w_tld * w_hat_dot / lam_w_sym)
    V_dot = sp.expand(V_dot)
    sol = {}
    for tld, rate in ((W_tld, W_hat_dot), (C_tld, C_hat_dot), (w_tld, w_hat_dot)):
        sol[rate] = sp.solve(V_dot.coeff(tld), rate)[0]
    rest = sp.expand(V_dot.xreplace(sol))
    return UpdateLaws(err, sol[W_hat_dot], sol[C_hat_dot], sol[w_hat_dot], rest)


# --- Learning rates that carry over between robots (issue #11, item 4) ------------------------
#
# Linearise the sliding dynamics under the realisable laws about a frozen operating point
# (Phi, A, B, W^ and Delta held; one rule, scalar form as above; the ideal parameters constant,
# so W~_dot = -W^_dot):
#
#     S_dot  = -K S + Delta (Phi W~ + W^ A c~ + W^ B omega~),
#     W~_dot = -lambda_W Delta Phi S,  c~_dot = -lambda_C Delta W^ A S,
#     omega~_dot = -lambda_omega Delta W^ B S,
#
# K the slope of the robust term (K_s2 + K_s1/phi_s inside the boundary layer). Its
# characteristic polynomial is s^2 (s^2 + K s + kappa) with the adaptation stiffness
#
#     kappa = Delta^2 (lambda_W Phi^2 + lambda_C W^2 A^2 + lambda_omega W^2 B^2)   [1/s^2]:
#
# the learning rates reach the loop only through lambda_W Delta^2 and lambda_C (Delta W)^2,
# lambda_omega (Delta W)^2. Phi, A, B are functions of the scaled inputs z = input/sigma and of
# the centres and widths in scaled units: dimensionless, O(1), the same on every robot for the
# same sigma-relative operating range (the sigma only decide where the rules sit, they do not
# multiply a rate). Delta (Delta_p = r1 g22 + r2 g21 for the posture network, the yaw gain
# Delta_y = g23 = R b / G_alpha for the yaw network) is robot-dependent: about the inverse of the
# robot's inertia, 1/(kg m^2), so lambda_W Delta^2 differs by (Delta_1/Delta_2)^2 between two
# robots for the same printed lambda_W. W^ ~ F, the network's output scale (the magnitude of f it
# models, N m), and Delta F = a is an acceleration of the surface (rad/s^2).
#
# Robot-invariant rates (1/s^2): rho_W = lambda_W Delta_0^2, rho_C = lambda_C a^2, rho_omega =
# lambda_omega a^2, with Delta_0 = Delta at the upright rest (alpha = 0) of the controller's
# nominal model, and a = |grad(Delta f)| . sigma at the upright rest: the change of the surface's
# model acceleration over one input scale, sqrt(sum_j (sigma_j d(Delta f)/d input_j)^2)
# (for the yaw network a = sigma_y5, the phi3_dot scale; for the posture network the gravity
# term of f21, f22 enters). ``fbfn_rates`` turns rho into lambda for a given nominal model;
# constant in time (Delta_0, a at the upright), so V1 of the update laws is unchanged.

@dataclass(frozen=True)
class RateScaling:
    """The linearised adaptation loop and the rates it depends on (derived)."""

    matrix: sp.Matrix  # 4x4, state [S, W~, c~, omega~]
    characteristic: sp.Expr  # in the Laplace variable s_lap
    stiffness: sp.Expr  # kappa


s_lap = sp.Symbol("s", complex=True)
K_lin = sp.Symbol("K", positive=True)


def derive_rate_scaling() -> RateScaling:
    """The characteristic polynomial of the linearised (S, W~, c~, omega~) loop and its
    stiffness kappa (see the comment above); raises if it is not s^2 (s^2 + K s + kappa)."""
    d, lw, lc, lo = Delta_sym, lam_W_sym, lam_C_sym, lam_w_sym
    Amat = sp.Matrix([
        [-K_lin, d * Phi_hat, d * W_hat * A_p, d * W_hat * B_p],
        [-lw * d * Phi_hat, 0, 0, 0],
        [-lc * d * W_hat * A_p, 0, 0, 0],
        [-lo * d * W_hat * B_p, 0, 0, 0],
    ])
    det = (s_lap * sp.eye(4) - Amat).det()
    kappa = d**2 * (lw * Phi_hat**2 + lc * W_hat**2 * A_p**2 + lo * W_hat**2 * B_p**2)
    # the factored form written out and proved equal by expansion, not found by sp.factor:
    # its multivariate factoring picks random evaluation points and, now and then, takes
    # minutes (measured: 0.01 s in most runs, 1-2 s in one of eight, 250 s once in make test)
    char = s_lap**2 * (s_lap**2 + K_lin * s_lap + sp.expand(kappa))
    if sp.expand(det - char) != 0:
        raise RuntimeError(f"adaptation loop is not s^2 (s^2 + K s + kappa): {sp.expand(det)}")
    return RateScaling(Amat, char, kappa)


# The proposed robot-invariant default (1/s^2, all six rates): adaptation frequency
# sqrt(rho) = 15.8 rad/s, above the loop's K_s2 = 10 1/s and far below 1/T_s; measured on
# Table I's robot and the hobby robot by ``python -m bench.study_rates``.
RHO_PROPOSED = 250.0
OUTPUT_SCALED = (
    "The initial weights and the weight bound are torques: in units of the output scale F = a / "
    "|Delta_0| they mean the same on every robot (the paper's W0 = 0.0012, 0.0077 N m are "
    "7.8e-5 F_p and 0.0104 F_y on Table I's robot, but 0.036 F_p and 10 F_y on the hobby "
    "robot, where the yaw network then starts with a spurious torque ten times its scale).")

# The robot-invariant rates (1/s^2), in the order of the six lambda gains.
RHO_NAMES = ("rho_Wp", "rho_Cp", "rho_wp", "rho_Wy", "rho_Cy", "rho_wy")
LAMBDA_NAMES = ("lambda_Wp", "lambda_Cp", "lambda_wp", "lambda_Wy", "lambda_Cy", "lambda_wy")
#: The entries of ``fbfn_rates``' output ``scales``: per network Delta_0, a and F = a / |Delta_0|.
SCALE_NAMES = ("Delta_p0", "a_p", "F_p", "Delta_y0", "a_y", "F_y")
RHO = tuple(sp.Symbol(n, positive=True) for n in RHO_NAMES)


def rate_scales(model_rest: dict[str, sp.Expr]) -> dict[str, sp.Expr]:
    """Delta_0 and a of both networks from the model terms at the upright rest.

    model_rest: "Delta_p", "Delta_y" (at alpha = 0) and "grad_p", "grad_y" (the gradients of
    Delta f with respect to each network's inputs at the upright rest, in input order).
    """
    net_p, net_y = paper_networks(1)
    a_p = sp.sqrt(sp.Add(*((sg * gd) ** 2 for sg, gd in zip(net_p.scales, model_rest["grad_p"],
                                                             strict=True))))
    a_y = sp.sqrt(sp.Add(*((sg * gd) ** 2 for sg, gd in zip(net_y.scales, model_rest["grad_y"],
                                                             strict=True))))
    return {"Delta_p0": model_rest["Delta_p"], "a_p": a_p, "Delta_y0": model_rest["Delta_y"],
            "a_y": a_y}


def lambdas_from_rho(scales: dict[str, sp.Expr]) -> tuple[sp.Expr, ...]:
    """lambda_W = rho_W / Delta_0^2, lambda_C = rho_C / a^2, lambda_omega = rho_omega / a^2."""
    dp2, ap2 = scales["Delta_p0"] ** 2, scales["a_p"] ** 2
    dy2, ay2 = scales["Delta_y0"] ** 2, scales["a_y"] ** 2
    return (RHO[0] / dp2, RHO[1] / ap2, RHO[2] / ap2, RHO[3] / dy2, RHO[4] / ay2, RHO[5] / ay2)


def rest_terms(model, sl) -> dict[str, object]:
    """Delta and grad(Delta f) of both networks at the upright rest, in the nominal model's
    parameters and the gains (``rate_scales``' input); model: ``derive.model.Model``, sl:
    ``derive.control.sliding.Sliding``."""
    num, den = sp.fraction(sp.together(sl.C_theta))
    if sp.expand(den - sl.Delta_p) != 0:
        raise RuntimeError("C_theta's denominator is not Delta_p")
    model_p_num = sp.expand(num).xreplace({s.K_s1: 0, s.K_s2: 0})
    model_y = sp.expand(sl.C_y).xreplace({s.K_eta1: 0, s.K_eta2: 0})
    B = model.decoupled_input
    entries = {s.F21: model.f2[0], s.F22: model.f2[1], s.F23: model.f2[2],
               s.G21: B[0, 0], s.G22: B[1, 0], s.G23: B[2, 1]}
    rest = {q: 0 for q in s.STATE}
    net_p, net_y = paper_networks(1)
    dfp = (-model_p_num).xreplace(entries)  # Delta_p f_p
    dfy = sp.expand(-B[2, 1] * model_y.xreplace(entries))  # Delta_y f_y = f23 - phi3_dot

    def at_rest(e: sp.Expr) -> sp.Expr:
        return sp.simplify(e.xreplace(rest))

    return {
        "Delta_p": at_rest(sl.Delta_p.xreplace(entries)),
        "Delta_y": at_rest(B[2, 1]),
        "grad_p": [at_rest(sp.diff(dfp, q)) for q in net_p.inputs],
        "grad_y": [at_rest(sp.diff(dfy, q)) for q in net_y.inputs],
    }


def rates_program(model, sl):
    """fbfn_rates(p, gains, rho) -> (lambda, scales): the robot-invariant
    rates rho (1/s^2) as the six lambda gains for a nominal model p and gains (r1, r2, k_alpha,
    sigma); scales = [Delta_p0, a_p, F_p, Delta_y0, a_y, F_y], F = a / |Delta_0| the networks'
    output scales (N m), the unit for their initial weights and bound (``OUTPUT_SCALED``)."""

    scales = rate_scales(rest_terms(model, sl))
    gains = Arg("gains", (*s.GAIN_SYMBOLS, *s.FBFN_GAIN_SYMBOLS),
                "gains: the sliding-mode gains then the FBFN gains (controllers.json)")
    rho = Arg("rho", RHO, "robot-invariant rates [" + ", ".join(RHO_NAMES) + "] (1/s^2)")
    return Program(
        "fbfn_rates", (P, gains, rho),
        (Out("lambda", sp.Matrix(lambdas_from_rho(scales)),
             "[" + ", ".join(LAMBDA_NAMES) + "] for these rho on this model"),
         Out("scales", sp.Matrix([scales["Delta_p0"], scales["a_p"],
                                  scales["a_p"] / sp.Abs(scales["Delta_p0"]), scales["Delta_y0"],
                                  scales["a_y"], scales["a_y"] / sp.Abs(scales["Delta_y0"])]),
             "[Delta_p0 (1/(kg m^2)), a_p (rad/s^2), F_p (N m), Delta_y0 (1/(kg m^2)), "
             "a_y (rad/s^2), F_y (N m)]")),
        doc="learning rates lambda from robot-invariant rates rho (derive.control.fbfn)",
    )


RATE_DERIVATION = """\
Linearised about a frozen operating point (Phi, A = dPhi/dc, B = dPhi/domega, W^ and Delta
held; the ideal parameters constant), the sliding dynamics under the realisable laws (45), (60)
are

    S_dot = -K S + Delta (Phi W~ + W^ A c~ + W^ B omega~),
    W~_dot = -lambda_W Delta Phi S,  c~_dot = -lambda_C Delta W^ A S,
    omega~_dot = -lambda_omega Delta W^ B S,

K the slope of the robust term (K_s2 + K_s1/phi_s inside the boundary layer). The characteristic
polynomial (derived: `derive.control.fbfn.derive_rate_scaling`) is s^2 (s^2 + K s + kappa) with
the adaptation stiffness kappa = Delta^2 (lambda_W Phi^2 + lambda_C W^2 A^2 + lambda_omega
W^2 B^2) [1/s^2]. Phi, A, B are dimensionless functions of the scaled inputs (z = input/sigma,
centres in scaled units): the input scales place the rules but multiply no rate. The robot enters
through Delta (Delta_p = r1 g22 + r2 g21 for the posture network, the yaw gain Delta_y = g23 =
R b / G_alpha for the yaw network, about 1/inertia) and through W^ ~ F, the network's output
scale (its target's magnitude, N m), with Delta F = a an acceleration of the surface. So the
robot-invariant rates (1/s^2) are

    rho_W = lambda_W Delta_0^2,   rho_C = lambda_C a^2,   rho_omega = lambda_omega a^2,

Delta_0 = Delta at the upright rest of the controller's nominal model, a = sqrt(sum_j (sigma_j
d(Delta f)/d input_j)^2) at the upright rest (the change of the surface's model acceleration over
one input scale; a_y = sigma_y5 for the yaw network). `fbfn_rates(p, gains, rho) -> (lambda,
scales)` converts rho into the six lambda gains once for a nominal model (constant in time, so the
Lyapunov function of the update laws is unchanged). sqrt(rho_W) |Phi| is the weights' adaptation
frequency (rad/s); it must stay below the loop's K (kappa < K^2/4 for a damped loop) and well
below 1/T_s for the explicit Euler update.
"""


def rates_payload(model, sl, signature: str) -> dict[str, object]:
    """The derivation and Table I's figures for generated/learning_rates.json; ``signature``
    that of the generated ``fbfn_rates`` (``rates_program``, built once by the pipeline)."""
    rs = derive_rate_scaling()
    terms = rest_terms(model, sl)
    scales = rate_scales(terms)
    vals = {**s.TABLE_I, **{gn.symbol: gn.default for gn in (*s.GAINS, *s.FBFN_GAINS)}}
    table1 = {k: float(v.xreplace(vals)) for k, v in scales.items()}
    lam = {gn.name: gn.default for gn in s.FBFN_GAINS if gn.name in LAMBDA_NAMES}
    sq = (table1["Delta_p0"] ** 2, table1["a_p"] ** 2, table1["a_p"] ** 2,
          table1["Delta_y0"] ** 2, table1["a_y"] ** 2, table1["a_y"] ** 2)
    return {
        "derivation": RATE_DERIVATION,
        "characteristic_polynomial": str(rs.characteristic),
        "stiffness": str(rs.stiffness),
        "invariants": {"rho_W": "lambda_W * Delta_0**2", "rho_C": "lambda_C * a**2",
                       "rho_omega": "lambda_omega * a**2"},
        "scales": {k: str(v) for k, v in scales.items()},
        "rho_names": list(RHO_NAMES),
        "function": signature,
        "lambda_names": list(LAMBDA_NAMES),
        "scale_names": list(SCALE_NAMES),
        "proposal": {
            "rho": RHO_PROPOSED,
            "initial_weights_in_F": {"p": s.W0_P / (table1["a_p"] / abs(table1["Delta_p0"])),
                                     "y": s.W0_Y / (table1["a_y"] / abs(table1["Delta_y0"]))},
            "W_max_in_F_p": 1000.0 / (table1["a_p"] / abs(table1["Delta_p0"])),
            "why": OUTPUT_SCALED,
            "evidence": "python -m bench.study_rates (bench/studies/rates.md)",
        },
        "table1": {
            "scales": table1,
            "paper_rates_as_rho": {r: lam[n] * q for r, n, q in zip(RHO_NAMES, LAMBDA_NAMES, sq,
                                                                     strict=True)},
        },
    }

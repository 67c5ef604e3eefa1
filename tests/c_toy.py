"""A small synthetic adaptive controller Program, to test the C backend's adaptive path on its
own (independent of the FBFN controller's derivation).

toy_adaptive(x[7], ref[7], p[13], gains[4], theta[6]) -> (u[2], theta_next[6], diag[2]):
three Gaussian rules in alpha, weights w_i and centres c_i adapted by one Euler step,

    Phi_i = exp(-(alpha - c_i)^2),  fhat = sum_i w_i Phi_i,  S = omega_alpha + alpha,
    w_i' = w_i + dt gamma S Phi_i,   c_i' = clip(c_i + dt gamma S w_i dPhi_i/dc_i, -1, 1),
    tau = clip(-(Mb / R) (fhat + k S) / 2, tau_max) on both wheels.

The updates are the two forms the C accumulates with compensation (plain and projected Euler
steps); the torque saturation is written with Min/Max (fmin/fmax), and the pre-saturation torque
is deliberately not in diag, so only the guard on the fmin/fmax operands can report its
overflow. ``ref`` is deliberately unused, and one step is dead.
"""

from __future__ import annotations

from pathlib import Path

import sympy as sp
from sbtwr.derive.codegen.c import backend as c_backend
from sbtwr.derive.codegen.c.config import CConfig, CUnit
from sbtwr.derive.codegen.c.render import SymbolInfo
from sbtwr.derive.codegen.program import Arg, Clip, Out, Program
from sbtwr.derive.functions import P, X
from sbtwr.derive.model import symbols as s
from sbtwr.derive.output import Writer

N_RULES = 3
gamma, dt, k, tau_max = sp.symbols("gamma_toy dt_toy k_toy tau_max_toy", real=True)
W = sp.symbols(f"w0:{N_RULES}", real=True)
C = sp.symbols(f"c0:{N_RULES}", real=True)
PHI = sp.symbols(f"Phi0:{N_RULES}", real=True)
S_SYM, FHAT = sp.symbols("S_toy fhat_toy", real=True)

SYMBOL_INFO = {
    gamma: SymbolInfo("gamma", "1", True, 0.5, "adaptation rate"),
    dt: SymbolInfo("dt", "s", True, 1e-3, "control period"),
    k: SymbolInfo("k", "1/s", False, 2.0, "surface gain (any sign)"),
    tau_max: SymbolInfo("tau_max", "N m", True, 20.0, "torque limit"),
}
THETA0 = (0.1, -0.2, 0.3, -0.5, 0.0, 0.5)  # w0..w2, c0..c2
GAINS0 = (0.5, 1e-3, 2.0, 20.0)
CONFIG = CConfig(prefixes={"toy_adaptive": "toy"},
                 units=(CUnit("sbtwr_controller", "controller", ("toy_adaptive",),
                              "controllers"),))


def _clip(z: sp.Expr, lo: sp.Expr, hi: sp.Expr) -> sp.Expr:
    return sp.Min(hi, sp.Max(lo, z, evaluate=False), evaluate=False)


def toy_program() -> Program:
    a, om_a = s.alpha, s.omega_alpha
    steps: list[tuple[sp.Symbol, sp.Expr]] = [(S_SYM, om_a + a)]
    steps += [(PHI[i], sp.exp(-(a - C[i]) ** 2)) for i in range(N_RULES)]
    steps.append((FHAT, sp.Add(*(W[i] * PHI[i] for i in range(N_RULES)))))
    unused = sp.Symbol("unused_toy", real=True)
    steps.append((unused, sp.log(s.x_r)))  # not needed by any output: must not be emitted
    w_next = [W[i] + dt * gamma * S_SYM * PHI[i] for i in range(N_RULES)]
    c_next = [Clip(C[i] + dt * gamma * S_SYM * W[i] * sp.diff(sp.exp(-(a - C[i]) ** 2), C[i])
                   .xreplace({sp.exp(-(a - C[i]) ** 2): PHI[i]}), -1, 1)
              for i in range(N_RULES)]
    tau = -(s.Mb / s.R) * (FHAT + k * S_SYM) / 2
    u = sp.Matrix([_clip(tau, -tau_max, tau_max)] * 2)
    return Program(
        "toy_adaptive",
        (X, Arg("ref", s.REF, "reference"), P,
         Arg("gains", (gamma, dt, k, tau_max), "gains [gamma, dt, k, tau_max]"),
         Arg("theta", (*W, *C), "adapted [w0, w1, w2, c0, c1, c2]")),
        (Out("u", u, "torques"),
         Out("theta_next", sp.Matrix([*w_next, *c_next]), "theta after one Euler step"),
         Out("diag", sp.Matrix([S_SYM, FHAT]), "[S, fhat]")),
        tuple(steps),
        doc="toy adaptive controller for the backend tests",
        source="tests/c_toy.py (toy_program)",
        title="toy adaptive controller (tests)",
    )


def render_files() -> dict[str, str]:
    """sbtwr_controller.h/.c of the toy controller alone, and the shared sbtwr_common.h."""
    specs = c_backend.controller_specs([toy_program()], CONFIG, {"toy_adaptive": THETA0},
                                       SYMBOL_INFO)
    return {**c_backend.render_common(CONFIG), **c_backend.render_controllers(specs, CONFIG)}


def write(directory: Path) -> Path:
    """The toy's C library and API manifest in ``directory`` (what runtime.cctl binds to)."""
    specs = c_backend.controller_specs([toy_program()], CONFIG, {"toy_adaptive": THETA0},
                                       SYMBOL_INFO)
    writer = Writer(directory)
    for name, text in render_files().items():
        writer.c_source(name, text)
    writer.json("sbtwr_c.json", c_backend.api_manifest(specs, [], CONFIG), "tests/c_toy.py")
    return directory

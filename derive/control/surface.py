"""Sliding-surface check: the zero dynamics of the planar subsystem on S1 = 0 (derived).

Linearise (21) at alpha = omega_alpha = 0, omega = 0 (any v): z = [alpha, omega_alpha, v],
z_dot = A z + B C_theta, S1 = C z with C = [r2 k_alpha, r2, r1] (v measured from a constant
phi2). With C B = Delta_p != 0 the equivalent control C_theta = -(C A z)/(C B) keeps S1 = 0 and
the motion on the surface obeys (I - B C / (C B)) A restricted to ker C: its two eigenvalues are
the zero dynamics. Both must have negative real parts for r1, r2 to give a stable surface.
``runtime.surface`` computes the same from the generated functions for any gains and
parameters; this module evaluates it for the report, on the derived model and on the print.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import sympy as sp

from ..model import symbols as s


def zero_dynamics(f21: sp.Expr, f22: sp.Expr, g21: sp.Expr, g22: sp.Expr,
                  values: Mapping[sp.Symbol, float], v0: float = 0.0) -> np.ndarray:
    """Eigenvalues (2,) of the zero dynamics on S1 = 0 for the given model entries.

    ``values`` maps every parameter, gain and grouping symbol the entries use to a number.
    """
    z = (s.alpha, s.omega_alpha, s.v)
    rhs = sp.Matrix([s.omega_alpha, f21, f22])
    at = {s.alpha: 0, s.omega_alpha: 0, s.v: v0, s.omega: 0, s.theta: 0}
    vals = {k: sp.Float(v, 30) for k, v in values.items()}

    def num(e: sp.Expr) -> float:
        return float(sp.N(sp.sympify(e).xreplace(at).xreplace(vals).xreplace(at), 20))

    A = np.array([[num(sp.diff(rhs[i], zj)) for zj in z] for i in range(3)])
    B = np.array([0.0, num(g21), num(g22)])
    C = np.array([num(s.r2 * s.k_alpha), num(s.r2), num(s.r1)])
    return zero_dynamics_numeric(A, B, C)


def zero_dynamics_numeric(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Eigenvalues of (I - B C/(C B)) A on ker C, sorted by real part."""
    cb = float(C @ B)
    if abs(cb) < 1e-14:
        raise ValueError(f"C B = {cb!r}: S1 has no relative degree one here")
    Acl = (np.eye(3) - np.outer(B, C) / cb) @ A
    _, _, vt = np.linalg.svd(C.reshape(1, 3))
    N = vt[1:].T  # orthonormal basis of ker C
    eig = np.linalg.eigvals(N.T @ Acl @ N)
    return eig[np.argsort(eig.real)]

"""Does (r1, r2) give a stable sliding surface? Zero dynamics of the planar subsystem on S1 = 0.

Linearises the generated ``decoupled`` model (6) at alpha = omega_alpha = 0, omega = 0 and
speed v0, and returns the eigenvalues of the motion on S1 = r1 S_v + r2 S_alpha = 0 under the
equivalent control (see ``derive/control/surface.py`` for the derivation). Numeric only: any
parameter set and gains.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..core import artifacts, layout


@dataclass(frozen=True)
class SurfaceCheck:
    """Zero-dynamics eigenvalues [1/s] and whether the surface is stable."""

    eigenvalues: np.ndarray
    delta_p: float  # C B = r1 g22 + r2 g21 at the linearisation point [1/(kg m^2)]

    @property
    def stable(self) -> bool:
        return bool(np.all(self.eigenvalues.real < 0))


def zero_dynamics(p: np.ndarray, r1: float, r2: float, k_alpha: float,
                  v0: float = 0.0) -> SurfaceCheck:
    """Zero dynamics on S1 = 0 for parameters p (n_params,) and the surface gains r1, r2,
    k_alpha."""
    dec = artifacts.function("decoupled")
    zs = ca.SX.sym("z", 3)  # alpha, omega_alpha, v
    names = layout.state().names
    planar = dict(zip(("alpha", "omega_alpha", "v"), ca.vertsplit(zs), strict=True))
    x = ca.vertcat(*(planar.get(n, 0) for n in names))
    f2, Bm = dec(x, p)
    rhs = ca.vertcat(zs[1], f2[0], f2[1])
    lin = ca.Function("lin", [zs], [ca.jacobian(rhs, zs), ca.vertcat(0, Bm[0, 0], Bm[1, 0])])
    A, B = (np.asarray(m, dtype=float) for m in lin(np.array([0.0, 0.0, v0])))
    B = B.ravel()
    C = np.array([r2 * k_alpha, r2, r1])
    cb = float(C @ B)
    if abs(cb) < 1e-14:
        raise ValueError(f"r1 g22 + r2 g21 = {cb!r}: S1 has no relative degree one")
    Acl = (np.eye(3) - np.outer(B, C) / cb) @ A
    _, _, vt = np.linalg.svd(C.reshape(1, 3))
    N = vt[1:].T
    eig = np.linalg.eigvals(N.T @ Acl @ N)
    return SurfaceCheck(eig[np.argsort(eig.real)], cb)

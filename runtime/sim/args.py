"""The checked arguments of one run (``RunArgs``), shared by every loop backend: the compiled
loop (``sbtwr.sim.loop.ClosedLoop``) and the SIL loop (``sbtwr.host_c.sil.SilLoop``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..control.controllers import PERIOD_GAIN
from ..core import layout
from .config import SimulationError, finite, vector
from .dither import Dither


@dataclass(frozen=True)
class RunArgs:
    """Validated arguments of a run (shared by ClosedLoop and sbtwr.host_c.sil.SilLoop)."""

    x0: np.ndarray  # (n_state,)
    ref: np.ndarray  # (n+1, n_ref)
    pp: np.ndarray  # (n_params,) or (n, n_params), C-contiguous
    pc: np.ndarray  # (n_params,) or (n, n_params), C-contiguous
    gains: np.ndarray
    theta0: np.ndarray  # (n_theta,), empty if not adaptive
    theta_every: int
    dither: Dither | None = None  # the torque dither stage's block (``sbtwr.sim.dither``)

    @property
    def n(self) -> int:
        return self.ref.shape[0] - 1


def check_run_args(name: str, gain_names: Sequence[str], n_theta: int, x0: np.ndarray,
                   ref: np.ndarray, p_plant: np.ndarray, p_ctrl: np.ndarray, gains: np.ndarray,
                   theta0: np.ndarray | None, theta_every: int,
                   dt: float | None = None) -> RunArgs:
    """Shapes and finiteness of a run's inputs, and (given ``dt``, the control period [s])
    that an adaptive controller's ``PERIOD_GAIN`` equals it; SimulationError names the bad
    one."""
    nx, nr = len(layout.state()), len(layout.reference())
    x0 = vector("x0", x0, nx)
    ref = np.asarray(ref, dtype=float)
    if ref.ndim != 2 or ref.shape[1] != nr or ref.shape[0] < 2:
        raise SimulationError(f"ref must have shape (n+1, {nr}), n >= 1; got {ref.shape}")
    finite("ref", ref)
    n = ref.shape[0] - 1
    pp = schedule("p_plant", p_plant, n)
    pc = schedule("p_ctrl", p_ctrl, n)
    g = vector("gains", gains, len(gain_names))
    if dt is not None and PERIOD_GAIN in gain_names:
        g_dt = float(g[list(gain_names).index(PERIOD_GAIN)])
        if not math.isclose(g_dt, dt, rel_tol=1e-12):
            raise SimulationError(
                f"gains: {PERIOD_GAIN} = {g_dt!r}: {name}'s update laws are discretised at the "
                f"control period, SimConfig.dt = {dt!r} s; they must be equal "
                f"(Controller.gains(dt=...) sets it)")
    if not isinstance(theta_every, int) or theta_every < 1:
        raise SimulationError(f"theta_every = {theta_every!r} must be a positive integer")
    if n_theta:
        if theta0 is None:
            raise SimulationError(f"{name} is adaptive: theta0 ({n_theta},) is required")
        th0 = vector("theta0", theta0, n_theta)
    else:
        th0 = np.zeros(0)
    return RunArgs(x0, ref, pp, pc, g, th0, theta_every)


def schedule(name: str, val: np.ndarray, n: int) -> np.ndarray:
    """(n_params,) constant, or (n, n_params) one row per period; C-contiguous."""
    npar = len(layout.parameters())
    arr = np.asarray(val, dtype=float)
    if arr.ndim == 2 and arr.shape[0] == n and np.all(arr == arr[0]):
        arr = arr[0]
    if arr.shape not in ((npar,), (n, npar)):
        raise SimulationError(f"{name} must have shape ({npar},) or ({n}, {npar}); "
                              f"got {arr.shape}")
    finite(name, arr)
    return np.ascontiguousarray(arr)

"""The drive and currents of a simulated run as the log contract states them (``logs``).

The simulator logs the command computed at t_k; the plant gets it ``delay`` later. The log's
row k holds what acts over [t_k, t_k+1), and the current just after it is applied.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core import artifacts


def applied_drive(res: Any, delay_rows: int) -> tuple[np.ndarray, str]:
    """((n, 2) drive over each period, "voltage" or "torque"). Voltage output: the motor
    series' voltages (after the output stage's clipping) shifted by the delay, 0 before the
    first command arrives (the loop's queue starts at 0). Torque output: ``u`` as applied."""
    motor = res.sim.motor
    if motor is None:
        return np.asarray(res.sim.u, dtype=float).copy(), "torque"
    V = np.asarray(motor[:, :2], dtype=float)
    out = np.zeros_like(V)
    out[delay_rows:] = V[:V.shape[0] - delay_rows]
    return out, "voltage"


def currents_at_rows(res: Any, drive: np.ndarray) -> np.ndarray:
    """(n, 2) currents at t_k just after row k's voltage: with inductance the motor state at
    t_k (the motor series' current at the end of period k - 1, 0 at the start), else the
    algebraic current of the generated ``dynamics_motors_l0`` at the true state and row k's
    voltage."""
    sc = res.scenario
    n = drive.shape[0]
    if sc.sim.inductive:
        cur = np.zeros((n, 2))
        cur[1:] = res.sim.motor[:n - 1, 4:6]
        return cur
    sched = sc.plant_schedule()
    m = sc.plant.motors.vector()
    fn = artifacts.function("dynamics_motors_l0").map(n)
    p = sched.T[:, :n] if sched.ndim == 2 else np.repeat(sched[:, None], n, axis=1)
    x = res.x[:n].T
    return np.asarray(fn(x, drive.T, p, np.repeat(m[:, None], n, axis=1))[1]).T

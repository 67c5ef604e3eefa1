"""The phase-1 motor loop API of the issue #11 studies, now a thin adapter over the user-facing
loop (``sbtwr.sim.loop.ClosedLoop`` with ``SimConfig(output="voltage")`` and a ``MotorDrive``):
one control period is the generated controller, the generated ``output_stage`` (the measured
relative wheel rates, the motor vector m, the supply) and the plant with motors
(``dynamics_motors`` or ``dynamics_motors_l0``) by RK4 with the voltages held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sbtwr.control import controllers
from sbtwr.sim.loop import STATUS_COMPLETED, ClosedLoop, MotorDrive, SimConfig


@dataclass(frozen=True)
class LoopConfig:
    dt: float = 1e-3
    substeps: int = 4
    fall_angle: float = 1.0
    inductive: bool = False  # True: dynamics_motors (needs inductance > 0)


@dataclass
class MotorRun:
    t: np.ndarray  # (n+1,)
    x: np.ndarray  # (n+1, 7)
    ref: np.ndarray  # (n+1, 7)
    u: np.ndarray  # (n, 2) torque commands
    V: np.ndarray  # (n, 2)
    i: np.ndarray  # (n, 2)
    tau: np.ndarray  # (n, 2) motor torque at the wheel at the end of each period
    diag: np.ndarray
    status: str
    theta_final: np.ndarray | None

    @property
    def fell(self) -> bool:
        return self.status != STATUS_COMPLETED


def run(ctl: controllers.Controller, cfg: LoopConfig, x0: np.ndarray, ref: np.ndarray,
        p_plant: np.ndarray, p_ctrl: np.ndarray, gains: np.ndarray, m: np.ndarray,
        supply: float, friction_compensation: float = 1.0,
        theta0: np.ndarray | None = None) -> MotorRun:
    """Simulate len(ref) - 1 periods from x0 (currents start at 0); m is the plant's and the
    output stage's motor vector."""
    sim = SimConfig(dt=cfg.dt, substeps=cfg.substeps, fall_angle=cfg.fall_angle,
                    output="voltage", inductive=cfg.inductive)
    res = ClosedLoop(ctl, sim).run(x0, ref, p_plant, p_ctrl, gains, theta0,
                                   drive=MotorDrive(m, m, supply, friction_compensation))
    mo = res.motor
    return MotorRun(t=res.t, x=res.x, ref=res.ref, u=res.u, V=mo[:, 0:2], i=mo[:, 4:6],
                    tau=mo[:, 6:8], diag=res.diag, status=res.status,
                    theta_final=(res.theta[-1].copy() if res.theta is not None
                                 and not res.fell else None))

"""The host's half of a processor-in-the-loop run: the plant with its motors and the sensor
models, in double, one control period at a time (the firmware is the other half).

The semantics are those of the measured loop (``sbtwr.sim.step.build_step`` with sensors): at t_k
the sensors read the true state under the actuation in effect just before t_k (the generated
``readings``, every entry of the measurement vector z in the registry's layout,
``sbtwr.estimation.measurement``), the run's errors are added, the counters (encoders)
truncate to counts; the firmware's actuation of period k
(clipped torques, or the output stage's voltages) reaches the plant ``delay`` later; RK4
substeps integrate the state, the currents (inductive motors) and the absolute wheel angles.
The two functions are generated as C by CasADi and compiled (CasADi's VM without a compiler).

plant state zp = [x; currents (inductive); phi; queue], the queue holding the last d + 2
actuations (d = delay // substeps), each [tau] (torque output) or [tau_expected; V] (voltage).
"""

from __future__ import annotations

import ctypes
import functools
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..core import artifacts, cbuild, layout
from ..estimation import measurement
from ..estimation.sensors import count_resolution
from ..robot import motors
from ..sim.config import SimConfig, n_motor
from ..sim.step import (
    held_input,
    motor_friction,
    n_voltage,
    plant_rate,
    rk4,
    sample_currents,
)


@dataclass(frozen=True)
class Plant:
    """``sense(zp, p, m, err, consts) -> (z, counts)``: err the run's error row
    (``measurement.error_columns``), consts = [mount, counts_per_rev]; z the measurement
    vector with the errors (a counter's entries 0: the firmware forms its increments), counts
    every counter's counts in z's order; ``advance(zp, act, p, m) -> (zp_next, u_applied,
    i_end, tau_motor)``."""

    sense: ca.Function
    advance: ca.Function
    n_z: int
    n_q: int
    L: int


def _motor_torque(xn: ca.SX, i_end: ca.SX, pp: ca.SX, m_p: ca.SX) -> ca.SX:
    """The motors' torque at the wheels at the period's end (the motor series' tau_motor,
    sbtwr.sim.step.motor_log): |N| k_t i - gearbox friction (the wheel-side gear factor,
    derived: derive.model.actuators.N_e)."""
    k_t = m_p[[str(r["name"]) for r in motors.layout()].index("torque_constant")]
    ratio = ca.fabs(pp[layout.parameters().index("gear_ratio")])
    return ratio * k_t * i_end - motor_friction(artifacts.function("wheel_rates")(xn, pp), m_p)


def _sense(cfg: SimConfig, zp: ca.SX, pp: ca.SX, m_p: ca.SX, x: ca.SX, phi: ca.SX,
           q: ca.SX) -> ca.Function:
    """``pil_sense`` (``Plant``): the generated ``readings`` at t_k under queue entry q (the
    one in effect just before t_k), generically over the registry's z."""
    readings = artifacts.function("readings")
    n_m, nx = readings.size1_in(3), len(layout.state())
    cols = measurement.error_columns()
    err, consts = ca.SX.sym("err", measurement.n_errors()), ca.SX.sym("consts", n_m + 1)
    s = zp[:nx + cfg.n_current]
    xdot = plant_rate(cfg, pp, m_p, s, held_input(cfg, pp, s, q))[:nx]
    reading = readings(x, xdot, pp, consts[:n_m], phi, sample_currents(cfg, pp, m_p, s, q))
    count = count_resolution(consts[n_m])
    z, counts = [], []
    for e in measurement.z_entries():
        if e.counter:
            counts.append(ca.floor(reading[e.slice] / count))
            z.append(ca.SX.zeros(e.size))
        else:
            z.append(reading[e.slice] + err[cols[e.name]])
    return ca.Function("pil_sense", [zp, pp, m_p, err, consts],
                       [ca.vertcat(*z), ca.vertcat(*counts)])


def build(cfg: SimConfig, delay_steps: int) -> Plant:
    """The plant's two functions for one SimConfig and delay (in plant steps); the rates,
    the held input and the RK4 step are the closed loop's (sbtwr.sim.step)."""
    nx, nu, npar = len(layout.state()), len(layout.inputs()), len(layout.parameters())
    nc = cfg.n_current
    nq = nu + (n_voltage() if cfg.voltage else 0)
    n_w = artifacts.function("spin_rates").size1_out(0)
    S = cfg.substeps
    d, r = divmod(delay_steps, S)
    L = d + 2
    nz = nx + nc + n_w + L * nq
    zp, pp = ca.SX.sym("zp", nz), ca.SX.sym("p", npar)
    m_p, act = ca.SX.sym("m", n_motor()), ca.SX.sym("act", nq)
    x, phi = zp[:nx], zp[nx + nc:nx + nc + n_w]
    queue = [zp[nx + nc + n_w + i * nq:nx + nc + n_w + (i + 1) * nq] for i in range(L)]

    sense = _sense(cfg, zp, pp, m_p, x, phi, queue[1])

    ext = [*queue, act]
    spin = artifacts.function("spin_rates")
    zn = zp[:nx + nc + n_w]
    for j in range(S):
        held = held_input(cfg, pp, zn[:nx], ext[1] if j < r else ext[2])
        zn = rk4(lambda zz, held=held: ca.vertcat(plant_rate(cfg, pp, m_p, zz[:nx + nc], held),
                                                  spin(zz[:nx], pp)), zn, cfg.h)
    xn = zn[:nx]
    if cfg.voltage:
        i_end = zn[nx:nx + nc] if cfg.inductive else artifacts.function("dynamics_motors_l0")(
            xn, ext[2][nu:], pp, m_p)[1]
        tau_m, u_applied = _motor_torque(xn, i_end, pp, m_p), ca.SX.zeros(nu)
    else:
        i_end, tau_m = ca.SX.zeros(2), ca.SX.zeros(2)
        u_applied = (r * ext[1] + (S - r) * ext[2]) / S
    advance = ca.Function("pil_advance", [zp, act, pp, m_p],
                          [ca.vertcat(zn, *ext[1:]), u_applied, i_end, tau_m])
    return Plant(sense, advance, nz, nq, L)


class CompiledPlant:
    """``Plant`` compiled, called through ``pil/pil_plant_glue.c`` (ctypes) on buffers it
    owns (their pointers are taken once: ctypes' conversions would cost more than the plant).
    Write the inputs into the buffers (``zp``, ``act``, ``p``, ``m``, ``err``, ``consts``),
    call ``sense`` / ``advance``, read ``z``, ``counts`` / ``zn``,
    ``u_applied``, ``i_end``, ``tau_motor``."""

    def __init__(self, plant: Plant, so: Path) -> None:
        self.plant = plant
        lib = self.lib = ctypes.CDLL(str(so))
        dp = ctypes.POINTER(ctypes.c_double)
        lib.pil_plant_sense.argtypes = [dp] * 7
        lib.pil_plant_advance.argtypes = [dp] * 8
        for fn in (lib.pil_plant_sense, lib.pil_plant_advance):
            fn.restype = ctypes.c_int
        sizes = {"zp": plant.n_z, "act": plant.n_q, "p": len(layout.parameters()),
                 "m": n_motor(), "err": plant.sense.size1_in(3),
                 "consts": plant.sense.size1_in(4), "z": plant.sense.size1_out(0),
                 "counts": plant.sense.size1_out(1),
                 "zn": plant.n_z, "u_applied": len(layout.inputs()), "i_end": 2,
                 "tau_motor": 2}
        for name, n in sizes.items():
            setattr(self, name, np.zeros(n))

        def ptrs(*names: str) -> list[Any]:
            return [getattr(self, n).ctypes.data_as(dp) for n in names]

        self._sense = functools.partial(lib.pil_plant_sense, *ptrs(
            "zp", "p", "m", "err", "consts", "z", "counts"))
        self._advance = functools.partial(lib.pil_plant_advance, *ptrs(
            "zp", "act", "p", "m", "zn", "u_applied", "i_end", "tau_motor"))

    def sense(self) -> None:
        """z and counts at zp."""
        if self._sense() != 0:
            raise RuntimeError("pil_plant_sense: work arrays too small")

    def advance(self) -> None:
        """zn, u_applied, i_end, tau_motor of one period from zp under act."""
        if self._advance() != 0:
            raise RuntimeError("pil_plant_advance: work arrays too small")


@functools.cache
def compiled(cfg: SimConfig, delay_steps: int) -> CompiledPlant | None:
    """``build`` compiled to C with the glue (cached); None without a host C compiler."""
    try:
        cbuild.host_compiler()
    except cbuild.CompileError:
        return None
    plant = build(cfg, delay_steps)
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("pil_plant.c", {"with_header": True})
        cg.add(plant.sense)
        cg.add(plant.advance)
        cg.generate(tmp + "/")
        src = {n: Path(tmp, n).read_text() for n in ("pil_plant.c", "pil_plant.h")}
    src["pil_plant_glue.c"] = (Path(__file__).resolve().parent / "pil" /
                               "pil_plant_glue.c").read_text()
    return CompiledPlant(plant, cbuild.build_shared(src, "pil_plant"))

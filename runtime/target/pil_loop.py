"""The firmware loop: the PIL firmware (``sil``: compiled for the host; ``pil``: on the
emulated Cortex-M4F) in the closed loop with the host's plant, motors and sensor models
(``pil_plant``), with the scenario's faults (``sbtwr.sim.faults``) applied to the samples.

Per control period k: the plant's samples at t_k (``sense``; the run's sensor errors added;
the faults applied) and the reference go to the firmware as a ``pil_sample`` block; the
firmware's ``pil_output`` comes back; its actuation (the voltages, or the clipped torques; the
previous period's when the firmware reports an overrun; zero in reset) enters the plant's
delay queue and the plant advances one period (``advance``). The log rows are those of every
loop (``sbtwr.sim.loop.Layout``), so the results are those of ``sbtwr simulate``. The run
stops at the first period that falls or whose state, torque or estimate is not finite.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core import layout
from ..estimation import estimators
from ..estimation.sensors import SensorErrors, draw_errors
from ..sim.faults import Fault, Injector
from ..sim.loop import (
    THETA_EVERY,
    Layout,
    MotorDrive,
    Sensing,
    SimConfig,
    SimResult,
    SimulationError,
    _vector,
    assemble_result,
    check_run_args,
    delay_steps,
)
from . import pil_bridge, pil_build, pil_plant, pil_profile
from . import pil_protocol as proto

BACKENDS = ("sil", "pil")


@dataclass
class FirmwareRun:
    """A firmware loop's result: the SimResult, per period the firmware's events and statuses
    (estimator, controller, output stage), and for ``pil`` the instruction profile and the
    firmware's report (stack high-water mark); the host's wall time."""

    backend: str
    sim: SimResult
    events: np.ndarray
    statuses: np.ndarray
    wall_s: float
    profile: pil_profile.Profile | None = None
    report: dict[str, int] = field(default_factory=dict)


class FirmwareLoop:
    """The firmware loop for one controller, one SimConfig and one Sensing."""

    def __init__(self, controller: str, cfg: SimConfig, sensing: Sensing | None,
                 backend: str = "pil", faults: tuple[Fault, ...] = ()) -> None:
        if backend not in BACKENDS:
            raise SimulationError(f"backend = {backend!r}: the firmware loop runs "
                                  f"{' or '.join(BACKENDS)}")
        if sensing is None or sensing.estimator == "ideal":
            raise SimulationError(f"backend = {backend!r} runs the firmware, which sees only "
                                  "its sensors: the scenario needs [sensors] and an [estimator] "
                                  "kind 'ekf' or 'cf'")
        self.name, self.cfg, self.sensing, self.backend = controller, cfg, sensing, backend
        self.faults = faults
        self.voltage = cfg.output == "voltage"
        self.delay = delay_steps(sensing.spec, cfg)
        plant = pil_plant.compiled(cfg, self.delay)
        if plant is None:
            raise SimulationError(f"backend = {backend!r} needs a host C compiler for the plant")
        self.plant = plant
        self.blocks = proto.blocks(controller, sensing.estimator)
        self.estimator = estimators.load(sensing.estimator)

    def _firmware(self) -> pil_bridge.HostFirmware | pil_bridge.QemuFirmware:
        if self.backend == "sil":
            return pil_bridge.HostFirmware(self.blocks, self.name, self.sensing.estimator,
                                           self.voltage)
        fw = pil_build.firmware(self.name, self.sensing.estimator, self.voltage)
        return pil_bridge.QemuFirmware(self.blocks, fw)

    def _init_block(self, args: Any, xh0: np.ndarray, cfg_vec: np.ndarray,
                    drive: MotorDrive | None, counts0: np.ndarray) -> np.ndarray:
        S = self.cfg.substeps
        blk = np.zeros(1, self.blocks.init)
        b = blk[0]
        b["magic"], b["substeps"], b["budget"] = proto.MAGIC, S, pil_bridge.BUDGET
        b["delay_d"], b["delay_r"] = divmod(self.delay, S)
        b["count"] = 2 * math.pi / self.sensing.spec.encoders.counts_per_rev
        b["torque_limit"] = self.cfg.torque_limit
        b["params"] = args.pc if args.pc.ndim == 1 else args.pc[0]
        b["gains"], b["xhat0"], b["est_config"] = args.gains, xh0, cfg_vec
        b["theta0"][:args.theta0.size] = args.theta0
        if drive is not None:
            b["motors"], b["drive"] = drive.m_ctrl, [drive.supply, drive.friction_compensation]
        b["counts0"] = counts0
        return blk

    def run(self, x0: np.ndarray, ref: np.ndarray, p_plant: np.ndarray, p_ctrl: np.ndarray,
            gains: np.ndarray, theta0: np.ndarray | None = None,
            theta_every: int = THETA_EVERY, *, xhat0: np.ndarray | None = None,
            errors: SensorErrors | None = None, drive: MotorDrive | None = None
            ) -> FirmwareRun:
        """Simulate len(ref) - 1 periods (the arguments of ``sbtwr.sim.loop.ClosedLoop.run``).
        Raises SimulationError if the firmware refuses its init block."""
        if self.voltage != (drive is not None):
            raise SimulationError("a MotorDrive is required with output = 'voltage' and "
                                  "only then")
        from ..control import controllers  # the controller's sizes and names
        ctl = controllers.load(self.name)
        args = check_run_args(self.name, ctl.gain_names, ctl.n_theta, x0, ref, p_plant,
                              p_ctrl, gains, theta0, theta_every, self.cfg.dt)
        spec = self.sensing.spec
        xh0 = args.x0 if xhat0 is None else _vector("xhat0", xhat0, len(layout.state()))
        cfg_vec = self.estimator.config(spec, self.cfg.dt, dict(self.sensing.overrides))
        errs = errors if errors is not None else draw_errors(spec, args.n, self.cfg.dt)
        sens = errs.rows()
        if sens.shape[0] != args.n:
            raise SimulationError(f"errors must have {args.n} rows; got {sens.shape[0]}")
        pl = self.plant
        pl.zp[:] = 0.0
        pl.zp[:args.x0.size] = args.x0
        pl.consts[:] = [*spec.imu.mount, spec.encoders.counts_per_rev]
        pl.p[:] = args.pp if args.pp.ndim == 1 else args.pp[0]
        pl.err[:] = 0.0
        if drive is not None:
            pl.m[:] = drive.m_plant
        pl.sense()
        fw = self._firmware()
        t0 = time.monotonic()
        try:
            status = fw.start(self._init_block(args, xh0, cfg_vec, drive, pl.counts))
            if status != 0:
                raise SimulationError(f"the firmware refused its init block: status {status}")
            logs = _Logs(self, args, ctl.diag_names)
            done = self._periods(fw, args, sens, logs)
            report = fw.stop()
        except BaseException:
            if isinstance(fw, pil_bridge.QemuFirmware):
                fw.cleanup()
            raise
        wall = time.monotonic() - t0
        profile = None
        if isinstance(fw, pil_bridge.QemuFirmware):
            profile = pil_profile.read(fw.marks_file, logs.events[:done], fw.fw)
            fw.cleanup()
        est0 = self.estimator.init(xh0, cfg_vec)
        sim = assemble_result(self.cfg, args, logs.LOG[:done], logs.SLOW, logs.lay,
                              ctl.diag_names, est0=est0, est_names=self.estimator.est_names)
        return FirmwareRun(self.backend, sim, logs.events[:done], logs.status[:done], wall,
                           profile, report or {})

    def _periods(self, fw: Any, args: Any, sens: np.ndarray, logs: _Logs) -> int:
        pl, n_ga = self.plant, pl_err_size(self.plant)
        inj = Injector(self.faults, self.cfg.dt)
        sample = np.zeros(1, self.blocks.sample)[0]
        prev_act = np.zeros(pl.plant.n_q)
        pc_prev = None
        for k in range(args.n):
            pl.err[:] = sens[k, :n_ga]
            if args.pp.ndim == 2:
                pl.p[:] = args.pp[k]
            pl.sense()
            gyro, accel, counts = pl.gyro.copy(), pl.accel.copy(), pl.counts.copy()
            imu_new, reset, factor = inj.apply(k, gyro, accel, counts)
            flags = (proto.IMU if imu_new and sens[k, n_ga] > 0.5 else 0) | (
                proto.ENCODERS if sens[k, n_ga + 1] > 0.5 else 0)
            pc = args.pc if args.pc.ndim == 1 else args.pc[k]
            if pc_prev is not None and np.any(pc != pc_prev):
                flags |= proto.NEW_PARAMS
            pc_prev = pc
            flags |= (proto.RESET if reset else 0) | (proto.OVERRUN if factor else 0)
            sample["flags"], sample["factor"] = flags, factor or 0.0
            sample["gyro"], sample["accel"], sample["counts"] = gyro, accel, counts
            sample["ref"], sample["params"] = args.ref[k], pc
            out = fw.period(sample)
            if not out["events"] & proto.EV_OVERRUN:
                prev_act = self._actuation(out)
            pl.act[:] = prev_act
            pl.advance()
            if not logs.row(k, out, gyro, accel, counts):
                return k + 1
            pl.zp[:] = pl.zn
        return args.n

    def _actuation(self, out: np.ndarray) -> np.ndarray:
        """The queue entry of a period's output: [tau_expected; V] (voltage) or the torque."""
        act = out["act"].astype(float)
        return np.concatenate([out["tau_expected"].astype(float), act]) if self.voltage \
            else act


def pl_err_size(plant: pil_plant.CompiledPlant) -> int:
    """Entries of a period's sensor errors (gyro and accel)."""
    return int(plant.err.size)


class _Logs:
    """The rows of one firmware run (``Layout``, measured, motors with voltage output)."""

    def __init__(self, loop: FirmwareLoop, args: Any, diag_names: tuple[str, ...]) -> None:
        self.loop, self.args = loop, args
        est = loop.estimator
        self.n_diag = len(diag_names)
        self.n_theta = args.theta0.size
        self.lay = Layout(self.n_diag, self.n_theta, True, est.n_est, motors=loop.voltage)
        self.cols = self.lay.columns()
        n = args.n
        self.LOG = np.empty((n, self.lay.n_log))
        self.SLOW = np.empty((n // args.theta_every if self.lay.n_slow else 0, self.lay.n_slow))
        self.events = np.zeros(n, np.uint32)
        self.status = np.zeros((n, 3), np.int32)

    def row(self, k: int, out: np.ndarray, gyro: np.ndarray, accel: np.ndarray,
            counts: np.ndarray) -> bool:
        """Log period k; False if the run stops there (fell, or not finite)."""
        pl, c, log = self.loop.plant, self.cols, self.LOG[k]
        nx = len(layout.state())
        xn = pl.zn[:nx]
        u = out["u"].astype(float)
        xhat = out["xhat"].astype(float)
        finite = bool(np.all(np.abs(pl.zn) < 1e300) and np.all(np.abs(u) < 1e300)
                      and np.all(np.abs(xhat) < 1e300))
        ok = finite and abs(xn[layout.state().index("alpha")]) < self.loop.cfg.fall_angle
        log[c["x"]] = xn if ok else pl.zp[:nx]
        log[c["alive"]] = 1.0 if ok else 0.0
        log[c["u"]] = u if self.loop.voltage else pl.u_applied
        log[c["diag"]] = out["diag"][:self.n_diag]
        log[c["xhat"]], log[c["gyro"]], log[c["accel"]] = xhat, gyro, accel
        log[c["counts"]] = counts
        if self.loop.voltage:
            tau_e = out["tau_expected"].astype(float)
            sat = np.any(np.abs(tau_e - u) > 1e-9 * (1 + np.abs(u)))
            log[c["motor"]] = [*out["act"], *out["duty"], *pl.i_end, *pl.tau_motor,
                               float(sat)]
        log[c["code"]] = 1.0 if ok else (-1.0 if finite else -2.0)
        self.events[k] = out["events"]
        self.status[k] = [out["status_est"], out["status_ctl"], out["status_stage"]]
        every = self.args.theta_every
        if self.SLOW.shape[0] and (k + 1) % every == 0 and (k + 1) // every <= len(self.SLOW):
            self.SLOW[(k + 1) // every - 1] = [*out["est"], *out["theta"][:self.n_theta]]
        return ok

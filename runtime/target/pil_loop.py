"""The firmware loop: the PIL firmware (``sil``: compiled for the host; ``pil``: on the
emulated Cortex-M4F) in the closed loop with the host's plant, motors and sensor models
(``pil_plant``), with the scenario's faults (``sbtwr.sim.faults``) applied to the samples.

Per control period k: the plant's samples at t_k (``sense``; the run's sensor errors added;
the faults applied) and the reference go to the firmware as a ``pil_sample`` block; the
firmware's ``pil_output`` comes back; its actuation (the voltages, or the clipped torques; the
previous period's when the firmware reports an overrun; zero in reset) enters the plant's
delay queue and the plant advances one period (``advance``). The log rows are those of every
loop (``sbtwr.sim.result.Layout``), so the results are those of ``sbtwr simulate``. The run
stops at the first period that falls or whose state, torque or estimate is not finite.
"""

from __future__ import annotations

import math
import shutil
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..control import controllers
from ..core import layout
from ..core.errors import ToolMissingError
from ..estimation import estimators
from ..estimation.sensors import SensorErrors
from ..host_c import controllers as cctl
from ..sim.args import RunArgs
from ..sim.backend import LoopBackend, MeasuredInputs
from ..sim.config import (
    THETA_EVERY,
    MotorDrive,
    Sensing,
    SimConfig,
    SimulationError,
    delay_steps,
)
from ..sim.faults import Fault, Injector
from ..sim.result import Layout, SimResult
from . import pil_bridge, pil_build, pil_plant, pil_profile, qemu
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


class FirmwareLoop(LoopBackend):
    """The firmware loop for one controller, one SimConfig and one Sensing: ``run`` (a
    ``LoopBackend``: the SimResult), ``run_firmware`` (the SimResult and the firmware's
    events, statuses and profile)."""

    def __init__(self, controller: str, cfg: SimConfig, sensing: Sensing | None,
                 backend: str = "pil", faults: tuple[Fault, ...] = (), *,
                 per_insn: bool = False) -> None:
        if backend not in BACKENDS:
            raise SimulationError(f"backend = {backend!r}: the firmware loop runs "
                                  f"{' or '.join(BACKENDS)}")
        if sensing is None or sensing.estimator == "ideal":
            raise SimulationError(f"backend = {backend!r} runs the firmware, which sees only "
                                  "its sensors: the scenario needs [sensors] and an [estimator] "
                                  "kind 'ekf' or 'cf'")
        in_c = tuple(cctl.manifest()["controllers"])
        if controller not in in_c:
            raise SimulationError(f"backend = {backend!r}: the generated C library has no "
                                  f"controller {controller!r} (it has {', '.join(in_c)})")
        self.name, self.cfg, self.sensing, self.backend = controller, cfg, sensing, backend
        self.faults, self.per_insn = faults, per_insn  # per_insn: the plugin's exact mode
        self.voltage = cfg.output == "voltage"
        self.delay = delay_steps(sensing.spec, cfg)
        #: send period k + 1's sample before period k's output returns (``_periods``);
        #: possible when the actuation of period k first acts in period k + 1
        self.ahead = self.delay // cfg.substeps >= 1
        need = ["make", qemu.GCC, qemu.QEMU] if backend == "pil" else []
        absent = [t for t in need if shutil.which(t) is None]
        if absent:
            raise ToolMissingError(f"backend = 'pil' needs {', '.join(absent)} on PATH (the "
                                   "cross build and the emulator: docs/firmware.md)")
        plant = pil_plant.compiled(cfg, self.delay)
        if plant is None:
            raise ToolMissingError(f"backend = {backend!r} needs a host C compiler (cc, or $CC) "
                                   "for the plant and the firmware's host build")
        self.plant = plant
        self.blocks = proto.blocks(controller, sensing.estimator)
        self.estimator = estimators.load(sensing.estimator)
        ctl = controllers.load(controller)
        self.gain_names, self.diag_names, self.n_theta = (ctl.gain_names, ctl.diag_names,
                                                           ctl.n_theta)
        self.layout = Layout(len(ctl.diag_names), ctl.n_theta, True, self.estimator.n_est,
                             motors=self.voltage)
        self._last: dict[str, Any] = {}

    def _firmware(self) -> pil_bridge.HostFirmware | pil_bridge.QemuFirmware:
        assert self.sensing is not None
        if self.backend == "sil":
            return pil_bridge.HostFirmware(self.blocks, self.name, self.sensing.estimator,
                                           self.voltage)
        fw = pil_build.firmware(self.name, self.sensing.estimator, self.voltage)
        return pil_bridge.QemuFirmware(self.blocks, fw, per_insn=self.per_insn)

    def _init_block(self, args: RunArgs, xh0: np.ndarray, cfg_vec: np.ndarray,
                    drive: MotorDrive | None, counts0: np.ndarray) -> np.ndarray:
        assert self.sensing is not None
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

    def run_firmware(self, x0: np.ndarray, ref: np.ndarray, p_plant: np.ndarray,
                     p_ctrl: np.ndarray, gains: np.ndarray, theta0: np.ndarray | None = None,
                     theta_every: int = THETA_EVERY, *, xhat0: np.ndarray | None = None,
                     errors: SensorErrors | None = None, drive: MotorDrive | None = None
                     ) -> FirmwareRun:
        """``run`` (the arguments of ``LoopBackend.run``; equal wheels only) with the
        firmware's events, statuses, profile and report. Raises SimulationError if the
        firmware refuses its init block."""
        sim = self.run(x0, ref, p_plant, p_ctrl, gains, theta0, theta_every, xhat0=xhat0,
                       errors=errors, drive=drive)
        last = self._last
        return FirmwareRun(self.backend, sim, last["events"], last["statuses"],
                           last["wall_s"], last["profile"], last["report"])

    def _execute(self, args: RunArgs, meas: MeasuredInputs | None, drive: MotorDrive | None,
                 wheels: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """The firmware over the run (``LoopBackend._execute``); the firmware's records of
        the run are kept for ``run_firmware``."""
        assert meas is not None and self.sensing is not None
        if wheels.size and np.ptp(wheels) != 0.0:
            raise SimulationError("the firmware loops' C plant has equal wheels")
        pl, spec = self.plant, self.sensing.spec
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
            status = fw.start(self._init_block(args, meas.xhat0, self.estimator_config(),
                                               drive, pl.counts))
            if status != 0:
                raise SimulationError(f"the firmware refused its init block: status {status}")
            logs = _Logs(self, args, self.diag_names)
            done = self._periods(fw, args, meas.sens, logs)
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
        LOG, SLOW = logs.rows(done)
        self._last = {"events": logs.events[:done], "statuses": logs.status[:done],
                      "wall_s": wall, "profile": profile, "report": report or {}}
        return LOG, SLOW, done

    def _periods(self, fw: Any, args: RunArgs, sens: np.ndarray, logs: _Logs) -> int:
        """Run the periods; returns how many were taken. With a sensor delay of at least one
        period (every bundled scenario's) period k's actuation first acts in period k + 1,
        so the sample of k + 1 goes out before the output of k comes back: the firmware and
        the host's plant overlap (the queue's newest slot, which nothing of period k reads,
        is written when the output arrives; bit for bit the lockstep run)."""
        pl, n = self.plant, args.n
        samples = _Samples(self, args, sens, logs)
        wo = proto.words(self.blocks.output)
        nu, nq = len(layout.inputs()), pl.plant.n_q
        i_alpha, fall = layout.state().index("alpha"), self.cfg.fall_angle
        ahead = self.ahead
        ev, act, tau_e = wo["events"].start, wo["act"], wo["tau_expected"]
        prev_act = np.zeros(nq)
        pl.act[:] = 0.0
        fw.send(samples.build(0))
        for k in range(n):
            if ahead:
                pl.advance()
                if k + 1 < n:
                    pl.zp[:] = pl.zn  # the sensors do not read the newest slot
                    fw.send(samples.build(k + 1))
            out = fw.receive()
            of = out.view("<f4")
            if not out.view("<u4")[ev] & proto.EV_OVERRUN:  # late: the actuators keep theirs
                prev_act[:nu] = of[tau_e] if self.voltage else of[act]
                if self.voltage:
                    prev_act[nu:] = of[act]
            if ahead:
                pl.zn[pl.zn.size - nq:] = prev_act
            else:
                pl.act[:] = prev_act
                pl.advance()
            logs.keep(k, out)
            total = float(pl.zn.sum()) + float(of[wo["u"]].sum()) + float(of[wo["xhat"]].sum())
            if not (math.isfinite(total) and abs(pl.zn[i_alpha]) < fall):
                return k + 1
            pl.zp[:] = pl.zn
            if not ahead and k + 1 < n:
                fw.send(samples.build(k + 1))
        return n


class _Samples:
    """The sample blocks of one run (in ``_Logs.samples``): period k's from the plant's
    sensors at t_k (``pil_plant``), the run's sensor errors, the faults, the reference and
    the controller's parameters. Flat 4-byte views of the blocks keep numpy's per-field
    overhead out of the loop (it would cost more than the plant)."""

    def __init__(self, loop: FirmwareLoop, args: RunArgs, sens: np.ndarray, logs: _Logs
                 ) -> None:
        self.pl, self.args, self.sens, self.logs = loop.plant, args, sens, logs
        n = args.n
        self.n_ga = int(self.pl.err.size)  # gyro and accel errors, then the two valid flags
        self.inj = Injector(loop.faults, loop.cfg.dt)
        self.hit = np.zeros(n, bool)
        for a, b in self.inj.windows:
            self.hit[a:b] = True
        pc = args.pc if args.pc.ndim == 2 else np.broadcast_to(args.pc, (n, args.pc.size))
        n_ga = self.n_ga
        flags = np.where(sens[:, n_ga] > 0.5, proto.IMU, 0) | np.where(
            sens[:, n_ga + 1] > 0.5, proto.ENCODERS, 0)
        flags[1:] |= np.where(np.any(pc[1:] != pc[:-1], axis=1), proto.NEW_PARAMS, 0)
        self.flags = flags.astype(np.uint32)
        self.ref32, self.pc32 = args.ref[:n].astype("<f4"), pc.astype("<f4")
        words = logs.samples.dtype.itemsize // 4
        self.sf = logs.samples.view("<f4").reshape(n, words)
        self.si = logs.samples.view("<i4").reshape(n, words)
        self.su = logs.samples.view("<u4").reshape(n, words)
        self.w = proto.words(loop.blocks.sample)

    def build(self, k: int) -> np.ndarray:
        """Period k's sample block (1,), kept in the log. The plant's state must be z_k."""
        pl, w = self.pl, self.w
        pl.err[:] = self.sens[k, :self.n_ga]
        if self.args.pp.ndim == 2:
            pl.p[:] = self.args.pp[k]
        pl.sense()
        sf, si, su = self.sf[k], self.si[k], self.su[k]
        sf[w["gyro"]], sf[w["accel"]], si[w["counts"]] = pl.gyro, pl.accel, pl.counts
        su[0], sf[w["factor"]] = self.flags[k], 0.0
        if self.hit[k]:
            g64, a64, c = pl.gyro.copy(), pl.accel.copy(), pl.counts.copy()
            imu_new, reset, factor = self.inj.apply(k, g64, a64, c)
            with np.errstate(over="ignore"):  # beyond float's range: inf, as on the chip
                sf[w["gyro"]], sf[w["accel"]], si[w["counts"]] = g64, a64, c
            su[0] = (self.flags[k] & ~np.uint32(0 if imu_new else proto.IMU)) | (
                proto.RESET if reset else 0) | (proto.OVERRUN if factor else 0)
            sf[w["factor"]] = factor or 0.0
        sf[w["ref"]], sf[w["params"]] = self.ref32[k], self.pc32[k]
        return self.logs.samples[k:k + 1]


class _Logs:
    """The raw records of one firmware run (samples sent, outputs received, the plant after
    each period), turned into the rows of every loop (``Layout``: measured, the motor series
    with voltage output) by ``rows``."""

    def __init__(self, loop: FirmwareLoop, args: RunArgs, diag_names: tuple[str, ...]) -> None:
        self.loop, self.args = loop, args
        self.n_diag, self.n_theta = len(diag_names), args.theta0.size
        self.lay = Layout(self.n_diag, self.n_theta, True, loop.estimator.n_est,
                          motors=loop.voltage)
        n, pl = args.n, loop.plant
        self.samples = np.zeros(n, loop.blocks.sample)
        self.outs = np.zeros(n, loop.blocks.output)
        self.zn = np.zeros((n, pl.plant.n_z))
        self.plant_out = np.zeros((n, pl.u_applied.size + pl.i_end.size + pl.tau_motor.size))

    def keep(self, k: int, out: np.ndarray) -> None:
        """Record period k (its sample is already in ``samples``)."""
        pl = self.loop.plant
        self.outs[k], self.zn[k] = out[0], pl.zn
        nu, ni = pl.u_applied.size, pl.i_end.size
        po = self.plant_out[k]
        po[:nu], po[nu:nu + ni], po[nu + ni:] = pl.u_applied, pl.i_end, pl.tau_motor

    @property
    def events(self) -> np.ndarray:
        return self.outs["events"]

    @property
    def status(self) -> np.ndarray:
        return np.stack([self.outs[f] for f in ("status_est", "status_ctl", "status_stage")],
                        axis=1)

    def rows(self, done: int) -> tuple[np.ndarray, np.ndarray]:
        """(LOG (done, n_log), SLOW) of the first ``done`` periods."""
        c, nx = self.lay.columns(), len(layout.state())
        o, smp, zn = self.outs[:done], self.samples[:done], self.zn[:done]
        nu = len(layout.inputs())
        po = self.plant_out[:done]
        u, xhat = o["u"].astype(float), o["xhat"].astype(float)
        finite = (np.all(np.abs(zn) < 1e300, axis=1) & np.all(np.abs(u) < 1e300, axis=1)
                  & np.all(np.abs(xhat) < 1e300, axis=1))
        ok = finite & (np.abs(zn[:, layout.state().index("alpha")]) < self.loop.cfg.fall_angle)
        LOG = np.empty((done, self.lay.n_log))
        x_before = np.vstack([self.args.x0, zn[:-1, :nx]])
        LOG[:, c["x"]] = np.where(ok[:, None], zn[:, :nx], x_before)
        LOG[:, c["alive"]] = ok[:, None]
        LOG[:, c["u"]] = u if self.loop.voltage else po[:, :nu]
        LOG[:, c["diag"]] = o["diag"][:, :self.n_diag]
        LOG[:, c["xhat"]], LOG[:, c["gyro"]] = xhat, smp["gyro"]
        LOG[:, c["accel"]], LOG[:, c["counts"]] = smp["accel"], smp["counts"]
        if self.loop.voltage:
            tau_e = o["tau_expected"].astype(float)
            sat = np.any(np.abs(tau_e - u) > 1e-9 * (1 + np.abs(u)), axis=1)
            LOG[:, c["motor"]] = np.hstack([o["act"], o["duty"], po[:, nu:], sat[:, None]])
        LOG[:, c["code"]] = np.where(ok, 1.0, np.where(finite, -1.0, -2.0))[:, None]
        every = self.args.theta_every
        rows = done // every if self.lay.n_slow else 0
        pick = o[every - 1::every][:rows]
        SLOW = np.hstack([pick["est"], pick["theta"][:, :self.n_theta]]).astype(float)
        return LOG, SLOW

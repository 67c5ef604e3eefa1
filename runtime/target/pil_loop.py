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

import ctypes
import functools
import math
import shutil
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..control import controllers
from ..core import layout
from ..core.errors import ToolMissingError
from ..estimation import estimators, measurement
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
from ..sim.dither import Dither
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
                 per_insn: bool = False, dither: bool = False) -> None:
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
        self.takes_dither = dither  # the torque dither stage (pil_app.c's hook)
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
        if args.dither is not None:  # the torque dither stage (sbtwr_dither.h)
            d = args.dither
            b["dither_n"], b["dither_amplitude"], b["dither_ramp"] = (d.inc.size, d.amplitude,
                                                                      d.ramp)
            b["dither_inc"][:d.inc.size], b["dither_off"][:d.off.size] = d.inc, d.off
        return blk

    def run_firmware(self, x0: np.ndarray, ref: np.ndarray, p_plant: np.ndarray,
                     p_ctrl: np.ndarray, gains: np.ndarray, theta0: np.ndarray | None = None,
                     theta_every: int = THETA_EVERY, *, xhat0: np.ndarray | None = None,
                     errors: SensorErrors | None = None, drive: MotorDrive | None = None,
                     dither: Dither | None = None) -> FirmwareRun:
        """``run`` (the arguments of ``LoopBackend.run``; equal wheels only) with the
        firmware's events, statuses, profile and report. Raises SimulationError if the
        firmware refuses its init block."""
        sim = self.run(x0, ref, p_plant, p_ctrl, gains, theta0, theta_every, xhat0=xhat0,
                       errors=errors, drive=drive, dither=dither)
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
        pl.consts[:] = [*spec.imu.mounting, spec.encoders.counts_per_rev]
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
        is written when the output arrives; bit for bit the lockstep run). The host's work
        between the exchanges runs in C (``pil/pil_plant_glue.c``, ``_HostRun``)."""
        n, ahead = args.n, self.ahead
        samples = _Samples(self, args, sens, logs)
        run = _HostRun(self, args, sens, samples, logs)
        isz, base = logs.outs.dtype.itemsize, logs.outs.ctypes.data

        def send(k: int) -> None:
            run.sample(k)
            if samples.hit[k]:
                samples.fault(k)
            fw.send(logs.samples[k:k + 1])

        self.plant.act[:] = 0.0
        send(0)
        for k in range(n):
            if ahead:
                run.advance()
                if k + 1 < n:
                    run.step_state()  # the sensors do not read the newest slot
                    send(k + 1)
            logs.outs[k] = fw.receive()[0]
            if run.output(k, base + k * isz, ahead):
                return k + 1
            if not ahead and k + 1 < n:
                send(k + 1)
        return n


class _HostRun(ctypes.Structure):
    """``pil_run`` of ``pil/pil_plant_glue.c``: one run's arrays and sizes for the C side of
    the host's period (the sample block from the sensors, the plant's period, the actuation
    from the output block, the log, the stop rule: a non-finite state, command or estimate,
    or a fall). Field order as the C struct."""

    _INTS = ("n", "nz", "nq", "nu", "n_err", "n_sens", "pp_stride", "npar", "nref", "words",
             "voltage", "i_alpha", "n_po", "w_flags", "w_valid", "w_factor", "w_z",
             "w_counts", "w_ref", "w_params", "n_zm", "n_c", "o_events", "o_act",
             "o_tau_e", "o_u", "o_xhat", "n_x")
    _PLANT = ("zp", "zn", "act", "p", "m", "err", "consts", "z", "counts",
              "u_applied", "i_end", "tau_motor", "prev_act")
    _fields_ = [*((f, ctypes.c_int) for f in _INTS), ("ev_overrun", ctypes.c_uint32),
                ("fall", ctypes.c_double),
                *((f, ctypes.c_void_p) for f in ("sens", "pp", "ref32", "pc32", "flags",
                                                  "valid", "samples", "zn_log", "po_log",
                                                  *_PLANT))]

    def __init__(self, loop: FirmwareLoop, args: RunArgs, sens: np.ndarray,
                 samples: _Samples, logs: _Logs) -> None:
        super().__init__()
        pl, ws, wo = loop.plant, samples.w, proto.words(loop.blocks.output)
        self._keep = [np.ascontiguousarray(sens, dtype=float),
                      np.ascontiguousarray(args.pp, dtype=float), np.zeros(pl.plant.n_q)]
        sens_c, pp_c, prev = self._keep
        sizes = {"n": args.n, "nz": pl.plant.n_z, "nq": pl.plant.n_q,
                 "nu": len(layout.inputs()), "n_err": pl.err.size, "n_sens": sens_c.shape[1],
                 "pp_stride": pp_c.shape[1] if pp_c.ndim == 2 else 0, "npar": pl.p.size,
                 "nref": samples.ref32.shape[1], "words": samples.sf.shape[1],
                 "voltage": int(loop.voltage), "i_alpha": layout.state().index("alpha"),
                 "n_po": logs.plant_out.shape[1], "n_zm": pl.z.size, "n_c": pl.counts.size,
                 "n_x": len(layout.state())}
        sizes |= {f"w_{k}": ws[k].start for k in ("flags", "valid", "factor", "z", "counts",
                                                   "ref", "params")}
        sizes |= {"o_events": wo["events"].start, "o_act": wo["act"].start,
                  "o_tau_e": wo["tau_expected"].start, "o_u": wo["u"].start,
                  "o_xhat": wo["xhat"].start}
        for k, v in sizes.items():
            setattr(self, k, int(v))
        self.ev_overrun, self.fall = proto.EV_OVERRUN, loop.cfg.fall_angle
        arrays = {"sens": sens_c, "pp": pp_c, "ref32": samples.ref32, "pc32": samples.pc32,
                  "flags": samples.flags, "valid": samples.valid, "samples": logs.samples,
                  "zn_log": logs.zn,
                  "po_log": logs.plant_out, "prev_act": prev,
                  **{f: getattr(pl, f) for f in self._PLANT if f != "prev_act"}}
        for k, a in arrays.items():
            assert a.flags.c_contiguous
            setattr(self, k, a.ctypes.data)
        lib, me = pl.lib, ctypes.addressof(self)
        for fn, types in ((lib.pil_run_sample, [ctypes.c_void_p, ctypes.c_int]),
                          (lib.pil_run_advance, [ctypes.c_void_p]),
                          (lib.pil_run_step_state, [ctypes.c_void_p]),
                          (lib.pil_run_output, [ctypes.c_void_p, ctypes.c_int,
                                                ctypes.c_void_p, ctypes.c_int])):
            fn.argtypes, fn.restype = types, ctypes.c_int
        self._fns = (functools.partial(lib.pil_run_sample, me),
                     functools.partial(lib.pil_run_advance, me),
                     functools.partial(lib.pil_run_step_state, me),
                     functools.partial(lib.pil_run_output, me))

    def sample(self, k: int) -> None:
        """Period k's sample block from the plant at z_k."""
        if self._fns[0](k) != 0:
            raise RuntimeError("pil_plant_sense: work arrays too small")

    def advance(self) -> None:
        """The plant over one period under the actuation in ``act``."""
        if self._fns[1]() != 0:
            raise RuntimeError("pil_plant_advance: work arrays too small")

    def step_state(self) -> None:
        """zp = zn."""
        self._fns[2]()

    def output(self, k: int, out: int, ahead: bool) -> bool:
        """Period k's output block (its address) taken; True when the run stops here."""
        got = self._fns[3](k, out, int(ahead))
        if got < 0:
            raise RuntimeError("pil_plant_advance: work arrays too small")
        return got == 1


class _Samples:
    """The sample blocks of one run (in ``_Logs.samples``; ``_HostRun.sample`` writes them
    from the plant's sensors at t_k, the run's sensor errors, the reference and the
    controller's parameters) and the faults applied to them (``fault``)."""

    def __init__(self, loop: FirmwareLoop, args: RunArgs, sens: np.ndarray, logs: _Logs
                 ) -> None:
        self.pl = loop.plant
        n = args.n
        self.inj = Injector(loop.faults, loop.cfg.dt)
        self.hit = np.zeros(n, bool)
        for a, b in self.inj.windows:
            self.hit[a:b] = True
        pc = args.pc if args.pc.ndim == 2 else np.broadcast_to(args.pc, (n, args.pc.size))
        flags = np.zeros(n, np.int64)
        flags[1:] = np.where(np.any(pc[1:] != pc[:-1], axis=1), proto.NEW_PARAMS, 0)
        self.flags = np.ascontiguousarray(flags, dtype=np.uint32)
        cols = measurement.error_columns()  # the groups delivered: their SBTWR_SAMPLE_* bits
        valid = sum(np.where(sens[:, cols[f"valid_{g.name}"].start] > 0.5, g.bit, 0)
                    for g in measurement.groups())
        self.valid = np.ascontiguousarray(valid, dtype=np.uint32)
        self.ref32 = np.ascontiguousarray(args.ref[:n], dtype="<f4")
        self.pc32 = np.ascontiguousarray(pc, dtype="<f4")
        words = logs.samples.dtype.itemsize // 4
        self.sf = logs.samples.view("<f4").reshape(n, words)
        self.si = logs.samples.view("<i4").reshape(n, words)
        self.su = logs.samples.view("<u4").reshape(n, words)
        self.w = proto.words(loop.blocks.sample)

    def fault(self, k: int) -> None:
        """Apply period k's faults to its sample block (the plant's readings of period k
        still in its buffers)."""
        pl, w = self.pl, self.w
        sf, si, su = self.sf[k], self.si[k], self.su[k]
        z, c = pl.z.copy(), pl.counts.copy()
        missing, reset, factor = self.inj.apply(k, z, c)
        with np.errstate(over="ignore"):  # beyond float's range: inf, as on the chip
            sf[w["z"]], si[w["counts"]] = z, c
        su[w["valid"].start] = self.valid[k] & ~np.uint32(missing)
        su[w["flags"].start] = self.flags[k] | (proto.RESET if reset else 0) | (
            proto.OVERRUN if factor else 0)
        sf[w["factor"]] = factor or 0.0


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
        LOG[:, c["xhat"]] = xhat
        j = 0
        for e in measurement.z_entries():  # the readings: z's entries, a counter's counts
            if e.counter:
                LOG[:, c["counts"]] = smp["counts"][:, j:j + e.size]
                j += e.size
            else:
                LOG[:, c[e.name]] = smp["z"][:, e.slice]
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

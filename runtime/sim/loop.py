"""Closed-loop simulation: RK4 plant, sampled controller with zero-order hold; the one runner.

The plant is the generated ``dynamics`` (form (2) of the derived model) integrated by fixed-step
RK4 with ``substeps`` steps per control period; the controller is evaluated once per period and
its torques held. The plant may differ from the controller's model: its own parameters (per
step, so a payload can change mid-run), an actuator limit per wheel, and viscous friction at
each wheel (torque -c times the wheel's spin rate relative to the body), which the controllers'
model does not have.

A measured loop (``Sensing``: a scenario's [sensors] and [estimator], ``sbtwr.estimation``)
closes the controller on an estimate instead: at each sampling instant t_k the generated
``sensors`` read the true state (the accelerometer with the state derivative under the torque in
effect just before t_k), the sensor errors of the run are added (bias, white noise, dropouts;
drawn once per run from the seed), the encoders truncate the wheel angles relative to the body
to counts; the generated estimator fuses them with the torque applied over the last period; the
controller acts on its estimate, and its torque is applied ``delay`` seconds later (a whole
number of plant steps; before that the previous torque holds). The plant carries the absolute
wheel angles phi as two more states, integrated from ``spin_rates`` by the same RK4. Fall and
tracking are judged on the true state.

With ``SimConfig.output = "voltage"`` (a robot with DC motors) the controller's torques go
through the generated ``output_stage`` (the controller's motor model, the relative wheel rates:
the plant's exact ones, or in a measured loop those of the estimate, and the supply) to motor
voltages, applied (after the delay in a measured loop) and held, and the plant is the generated
``dynamics_motors`` (currents as states, ``inductive``) or ``dynamics_motors_l0`` (inductance
neglected) with the plant's own motors; the motor vectors and the drive settings travel with
the gains (``MotorDrive``), so one compiled loop serves every motor set. With ``output =
"torque"`` the torques are applied as they are (ideal torque actuators); the rotors' inertia is
in p either way.

Sensors, estimator, delay and motors are optional stages of one period (``sbtwr.sim.step``),
built as one CasADi expression graph, generated as flat C by CasADi and driven by one small C
loop (``csrc/loop.c``) that writes each step's log in place; the library is compiled once per
(controller, SimConfig, LoopShape) and cached by content hash (``sbtwr.core.cbuild``). (A
CasADi ``mapaccum`` over the run generates nested copies of the accumulated outputs and ran
about 2x slower.) When the robot falls (|alpha| > ``fall_angle``) or the state or torque stops
being finite, the step is flagged and the run stops there.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..control.controllers import Controller
from ..core import artifacts, cbuild, interrupts, layout
from ..estimation import estimators
from ..estimation.sensors import SensorSpec, count_resolution
from . import track_stage
from .args import RunArgs, check_run_args
from .backend import LoopBackend, MeasuredInputs
from .config import (
    DT_RANGE,
    MOTOR_SERIES,
    OUTPUTS,
    STATUS_COMPLETED,
    STATUS_FELL,
    STATUS_NONFINITE,
    THETA_EVERY,
    LoopShape,
    MotorDrive,
    Sensing,
    SimConfig,
    SimulationError,
    delay_steps,
    n_motor,
    settings_spec,
)
from .dither import Dither
from .result import Layout, SimResult, assemble_result, reading_sizes
from .step import build_step, sens_columns, z_parts

__all__ = [
    "DT_RANGE", "MOTOR_SERIES", "OUTPUTS", "STATUS_COMPLETED", "STATUS_FELL",
    "STATUS_NONFINITE", "THETA_EVERY", "ClosedLoop", "Layout", "LoopShape", "MotorDrive",
    "RunArgs", "Runner", "Sensing", "SimConfig", "SimResult", "SimulationError",
    "assemble_result", "build_step", "check_run_args", "compiled_runner", "delay_steps",
    "driver_sources", "initial_state", "n_motor", "reading_sizes", "settings_spec",
]

_DRIVER = Path(__file__).resolve().parent / "csrc" / "loop.c"


#: A compiled run is driven in chunks of about this much wall time [s], so that Ctrl-C is seen
#: between them (within 0.5 s); the loop's state z is carried from one chunk to the
#: next by ``csrc/loop.c``, so the chunks change no result (``tests/test_sim_chunks.py``).
CHUNK_SECONDS = 0.05
#: The first chunk's length [periods], before the loop's speed is known.
FIRST_CHUNK = 512


@contextlib.contextmanager
def interruptible() -> Iterator[Callable[[], None]]:
    """A check that raises ``KeyboardInterrupt`` if SIGINT came since the block began.

    Inside, SIGINT only sets a flag: a compiled or CasADi call in progress is not broken into
    (CasADi's VM swallowed the KeyboardInterrupt raised inside its calls: measured, Ctrl-C
    ignored for a whole run), and the check runs between chunks. The flag is installed only in
    the main thread over a handler that raises (Python's, or the command's:
    ``core/interrupts.py``); a caller with its own SIGINT handling (or a worker thread) keeps
    it, and the check then does nothing.
    """
    got: list[int] = []

    def check() -> None:
        if got:
            raise KeyboardInterrupt

    if (threading.current_thread() is not threading.main_thread()
            or not interrupts.is_default(signal.getsignal(signal.SIGINT))):
        yield lambda: None
        return
    old = signal.signal(signal.SIGINT, lambda sig, frame: got.append(sig))
    try:
        yield check
    finally:
        signal.signal(signal.SIGINT, old)
    check()


def _next_chunk(size: int, elapsed: float, slow_every: int) -> int:
    """The next chunk's length [periods]: about ``CHUNK_SECONDS`` at the speed of the last
    chunk (``size`` periods in ``elapsed`` s), a multiple of ``slow_every`` (the slow log's rows
    stay in step), at most 8 times the last."""
    want = size * 8 if elapsed <= 0 else min(size * 8, int(size * CHUNK_SECONDS / elapsed))
    return max(slow_every, want // slow_every * slow_every)


@dataclass(frozen=True)
class Runner:
    """One period's step run over a whole run: the compiled ``loop_run`` (ctypes) or, without
    a compiler, the step in CasADi's VM. Any backend with this call (a batch runner, a
    processor-in-the-loop bridge) can stand in for it (``runtime/sim/README.md``)."""

    step: ca.Function
    loop_run: Any = None  # ctypes function, or None: CasADi's VM

    def __call__(self, z0: np.ndarray, ref: np.ndarray, pp: np.ndarray, pc: np.ndarray,
                 g: np.ndarray, sens: np.ndarray, consts: np.ndarray, slow_every: int,
                 chunk: int | None = None, dither: Dither | None = None
                 ) -> tuple[np.ndarray, np.ndarray, int]:
        """(LOG (n, n_log), SLOW (n // slow_every, n_slow), steps taken). ref (n, n_ref); pp,
        pc (n_params,) or (n, n_params); sens (n, n_sens), n_sens 0 without sensors. The run
        goes in chunks with Ctrl-C checked between them (``interruptible``): ``chunk`` periods
        each (rounded up to a multiple of ``slow_every``), or by default as many as take
        about ``CHUNK_SECONDS``; the results are the same whatever the chunks. With ``dither``
        (a step built with the dither stage), the last n_input columns of sens are zeros the
        stage's C block (``csrc/sbtwr_dither.h``) fills each period (in the VM: its numpy
        twin ``Dither.torques``)."""
        n = ref.shape[0]
        nlog, nslow = self.step.size1_out(1), self.step.size1_out(2)
        LOG = np.empty((n, nlog))  # the loop writes every row up to the steps it took
        SLOW = np.empty((n // slow_every if nslow else 0, nslow))
        fixed = None if chunk is None else -(-max(1, chunk) // slow_every) * slow_every
        with interruptible() as check:
            if self.loop_run is None:
                if dither is not None:
                    sens = sens.copy()
                    sens[:, -len(layout.inputs()):] += dither.torques(n)
                return LOG, SLOW, self._vm(z0, ref, pp, pc, g, sens, consts, slow_every,
                                           LOG, SLOW, check)
            block = None if dither is None else ctypes.byref(dither.block())
            z = np.array(z0, dtype=float)  # the C loop writes the state back into it
            size, start = fixed or -(-FIRST_CHUNK // slow_every) * slow_every, 0
            while start < n:
                m = min(size, n - start)
                t0 = time.perf_counter()
                got = self._compiled(z, start, m, ref, pp, pc, g, sens, consts, slow_every,
                                     LOG, SLOW, block)
                start += got
                check()
                if got < m:  # stopped: fell or not finite
                    break
                size = fixed or _next_chunk(m, time.perf_counter() - t0, slow_every)
        return LOG, SLOW, start

    def _compiled(self, z: np.ndarray, start: int, m: int, ref: np.ndarray, pp: np.ndarray,
                  pc: np.ndarray, g: np.ndarray, sens: np.ndarray, consts: np.ndarray,
                  slow_every: int, LOG: np.ndarray, SLOW: np.ndarray, dither: Any = None
                  ) -> int:
        """Periods start .. start + m - 1 in one call of ``loop_run`` from the state ``z``
        (updated in place); the steps taken. ``start`` is a multiple of ``slow_every``;
        ``dither`` a pointer to the dither stage's block, or None."""
        ptr = ctypes.POINTER(ctypes.c_double)
        rows = [a[start:] if a.ndim == 2 else a for a in (ref, pp, pc, sens)]
        log, slow = LOG[start:], SLOW[start // slow_every:]

        def c(a: np.ndarray) -> Any:
            return a.ctypes.data_as(ptr) if a.size else None

        r, p_, c_, s_ = rows
        done = self.loop_run(c(z), c(r), c(p_), pp.shape[-1] if pp.ndim == 2 else 0,
                             c(c_), pc.shape[-1] if pc.ndim == 2 else 0, c(g), c(s_),
                             sens.shape[1], c(consts), m, slow_every, c(log), c(slow),
                             dither, start)
        if done < 0:
            raise RuntimeError("closed loop could not allocate its work arrays")
        return int(done)

    def _vm(self, z0: np.ndarray, ref: np.ndarray, pp: np.ndarray, pc: np.ndarray,
            g: np.ndarray, sens: np.ndarray, consts: np.ndarray, slow_every: int,
            LOG: np.ndarray, SLOW: np.ndarray, check: Callable[[], None]) -> int:
        """The run in CasADi's VM, one step a call, Ctrl-C checked after each; steps taken.

        The step is evaluated through a ``Function.buffer``: its inputs and outputs bound once
        to arrays that each period refills, so a period costs the VM's own evaluation (8 us
        for the paper's loop) instead of converting seven arrays to DMs and three back (170
        us: 95 % of the run). The same evaluation either way (tests/test_loop_vm.py)."""
        step = self.step
        if ref.shape[0] == 0:
            return 0
        buf, evaluate = step.buffer()
        rows = (None, ref, pp if pp.ndim == 2 else None, pc if pc.ndim == 2 else None, None,
                sens, None)
        ins = [np.array(a[0] if a is not None else v, dtype=float).ravel()
               for a, v in zip(rows, (z0, None, pp, pc, g, None, consts), strict=True)]
        for i, a in enumerate(ins):
            if not step.sparsity_in(i).is_dense() or a.size != step.nnz_in(i):
                raise ValueError(f"{step.name()}: input {i} is not a dense vector of "
                                 f"{a.size} (build_step builds dense ones)")
            buf.set_arg(i, memoryview(a))
        outs = [np.zeros(step.nnz_out(i)) for i in range(step.n_out())]
        for i, a in enumerate(outs):
            buf.set_res(i, memoryview(a))
        z, log, slow = ins[0], outs[1], outs[2]
        nslow = SLOW.shape[1]
        varying = [(ins[i], a) for i, a in enumerate(rows) if a is not None]
        for k in range(ref.shape[0]):
            for target, series in varying:
                target[:] = series[k]
            evaluate()
            z[:] = outs[0]
            LOG[k] = log
            if nslow and (k + 1) % slow_every == 0:
                SLOW[(k + 1) // slow_every - 1] = slow
            check()
            if LOG[k, -1] < 0.5:
                return k + 1
        return ref.shape[0]


def driver_sources() -> dict[str, str]:
    """``csrc/loop.c`` and the ``loop_config.h`` it includes (its sizes, from the generated
    layouts): file name -> C text, to compile beside a CasADi-generated ``loop_step``."""
    config = ("/* Written by runtime/sim/loop.py from generated/parameters.json. */\n"
              f"#define LOOP_N_REF {len(layout.reference())}\n")
    c_dir = artifacts.generated_dir() / "c"
    return {"loop.c": _DRIVER.read_text(), "loop_config.h": config,
            "sbtwr_dither.h": (_DRIVER.parent / "sbtwr_dither.h").read_text(),
            "sbtwr_common.h": (c_dir / "sbtwr_common.h").read_text()}


_warned_vm = False


def _vm_fallback(err: cbuild.CompileError) -> None:
    global _warned_vm
    if not _warned_vm:
        print(f"sbtwr: warning: {err}; running the closed loop in CasADi's virtual "
              "machine (slower)", file=sys.stderr)
        _warned_vm = True


@functools.cache
def compiled_runner(controller: Controller, cfg: SimConfig, shape: LoopShape | None = None
                    ) -> Runner:
    """The step (``build_step``) generated as C by CasADi plus ``csrc/loop.c``, compiled and
    cached. Without a C compiler, the step runs in CasADi's virtual machine (one warning on
    stderr)."""
    step = build_step(controller, cfg, shape)
    if not cfg.compiled:
        return Runner(step)
    try:
        cbuild.host_compiler()
    except cbuild.CompileError as err:
        _vm_fallback(err)
        return Runner(step)
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("loop_step.c", {"with_header": True})
        cg.add(step)
        cg.generate(tmp + "/")
        sources = {name: Path(tmp, name).read_text() for name in ("loop_step.c", "loop_step.h")}
    sources.update(driver_sources())
    lib = ctypes.CDLL(str(cbuild.build_shared(sources, "loop")))
    fn = lib.loop_run
    dp, ci = ctypes.POINTER(ctypes.c_double), ctypes.c_int
    fn.argtypes = [dp, dp, dp, ci, dp, ci, dp, dp, ci, dp, ci, ci, dp, dp, ctypes.c_void_p,
                   ci]
    fn.restype = ctypes.c_int
    return Runner(step, fn)


#: Former name of the measured loop's runner: the same runner since the loop is one.
compiled_measured_runner = compiled_runner


def initial_state(controller: Controller, cfg: SimConfig, shape: LoopShape,
                  **values: np.ndarray) -> np.ndarray:
    """z at t_0 by part (``sbtwr.sim.step.z_parts``): ``values`` name -> entries; alive is 1,
    every part not given is zero."""
    out = []
    for name, size in z_parts(controller, cfg, shape):
        v = np.ones(1) if name == "alive" else values.pop(name, np.zeros(size))
        v = np.asarray(v, float).ravel()
        if v.size != size:
            raise SimulationError(f"{name} must have {size} entries; got {v.size}")
        out.append(v)
    if values:
        raise SimulationError(f"no state part {', '.join(values)}")
    return np.concatenate(out)


def encoder_start(x0: np.ndarray, spec: SensorSpec) -> np.ndarray:
    """The encoder counts at t_0: the wheel angles relative to the body phi - alpha with phi =
    0, truncated to counts."""
    n_w = reading_sizes()[2]
    wheel0 = -x0[layout.state().index("alpha")] * np.ones(n_w)
    return np.floor(wheel0 / count_resolution(spec.encoders.counts_per_rev))


class ClosedLoop(LoopBackend):
    """A compiled closed loop for one controller and one ``SimConfig``; measured (sensors,
    delay, estimator) when given a ``Sensing``, and then with ``faults`` acting out the fault
    columns of its errors (``sbtwr.sim.faults.host_errors``). ``run`` is
    ``LoopBackend.run``."""

    def __init__(self, controller: Controller, cfg: SimConfig | None = None,
                 sensing: Sensing | None = None, *, faults: bool = False,
                 dither: bool = False) -> None:
        self.controller = controller
        self.name, self.n_theta = controller.name, controller.n_theta
        self.gain_names, self.diag_names = controller.gain_names, controller.diag_names
        self.cfg = cfg or SimConfig()
        self.cfg.validate()
        self.sensing = sensing
        self.shape = LoopShape(dither=dither)
        self.takes_dither = dither
        self.estimator = None
        if sensing is not None:
            self.shape = LoopShape(sensing.estimator, delay_steps(sensing.spec, self.cfg),
                                   faults, track=sensing.track, dither=dither)
            if sensing.estimator != "ideal":
                self.estimator = estimators.load(sensing.estimator)
        self.layout = Layout(len(controller.diag_names), controller.n_theta,
                             sensing is not None,
                             0 if self.estimator is None else self.estimator.n_est,
                             motors=self.cfg.voltage,
                             n_track=track_stage.n_z() if self.shape.track else 0)
        self.runner = compiled_runner(controller, self.cfg, self.shape)

    @property
    def measured_runner(self) -> Runner:
        """Former name of ``runner`` in a measured loop."""
        return self.runner

    def _execute(self, args: RunArgs, meas: MeasuredInputs | None, drive: MotorDrive | None,
                 wheels: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """The runner over the run: z0 by part, the stages' inputs (``sbtwr.sim.step``)."""
        ctl, cfg, shape = self.controller, self.cfg, self.shape
        g = np.concatenate([args.gains, drive.vector()]) if drive is not None else args.gains
        g = np.concatenate([g, wheels])  # the plant's radii, SimConfig.wheels
        if meas is None:
            z0 = initial_state(ctl, cfg, shape, x=args.x0, theta=args.theta0)
            sens, consts = np.zeros((args.n, 0)), np.zeros(0)
        else:
            assert self.sensing is not None
            extra = {} if meas.track0 is None else {"track": meas.track0}
            if shape.faults:  # no boot yet: the whole torque history counts
                extra |= {"boot_age": np.array([shape.delay_steps // cfg.substeps + 2.0]),
                          "theta0": args.theta0}
            z0 = initial_state(ctl, cfg, shape, x=args.x0,
                               counts_last=encoder_start(args.x0, self.sensing.spec),
                               est=meas.est0, theta=args.theta0, **extra)
            sens, consts = meas.sens, meas.consts
            width = list(sens_columns(shape.faults).values())[-1].stop
            if sens.shape[1] != width:
                raise SimulationError(f"errors must have {width} columns (faults: "
                                      f"{shape.faults}); got {sens.shape[1]}")
        if args.dither is not None:  # the stage's columns: filled by its C block
            zeros = np.zeros((args.n, len(layout.inputs())))
            sens = np.ascontiguousarray(np.hstack([sens, zeros]))
        return self.runner(z0, np.ascontiguousarray(args.ref[:-1]), args.pp, args.pc, g, sens,
                           consts, args.theta_every, dither=args.dither)

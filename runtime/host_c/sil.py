"""Software-in-the-loop: the generated C controller (estimator, output stage) driving the
generated C plant; the one SIL loop.

``SilLoop`` has the interface of ``sbtwr.sim.loop.ClosedLoop`` (same ``run`` arguments, a
``SimResult`` out, the same status codes, stop rules and log layout) but runs nothing from
CasADi: the controller is ``generated/c/sbtwr_controller.c`` (in float or double, as firmware
would build it), the plant ``generated/c/sbtwr_model.c`` (always double: the plant is the world,
not the firmware) integrated by RK4 in ``csrc/sil_plant.c``, the loop ``csrc/sil_loop.c`` with
the same optional stages as the compiled loop: given a ``Sensing``, the generated C sensor
models (double) read the true state, the run's sensor errors are added, the encoders truncate
to counts, the generated C estimator (``sbtwr_estimator.c``, in the controller's precision)
fuses the samples and the C controller acts on its estimate, with the delay; with ``output =
"voltage"`` the generated C output stage (``sbtwr_drive.c``) turns the torques into motor
voltages for the plant with motors (``sbtwr_motors.c``, double); with ``Sensing.track`` the
gyro's track filter (``sbtwr_track.c``, the stage ``csrc/sil_track.c`` as
``sbtwr.sim.track_stage``) feeds the C estimator's odometry settings each period. The run stops
at the first step that falls or whose state, torque or C status is not finite / OK.

The library is compiled once per (controller, stages, precision, generated sources) and cached
by content hash (``sbtwr.core.cbuild``).
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

import numpy as np

from ..core import artifacts, cbuild, layout
from ..estimation import estimators, measurement
from ..robot import motors
from ..sim import track_stage
from ..sim.args import RunArgs
from ..sim.backend import LoopBackend, MeasuredInputs
from ..sim.config import (
    MOTOR_SERIES,
    THETA_EVERY,
    MotorDrive,
    Sensing,
    SimConfig,
    SimulationError,
    delay_steps,
)
from ..sim.result import Layout, SimResult, reading_columns
from ..sim.step import drive_names, n_voltage, sens_columns
from . import library as clib

CSRC = Path(__file__).resolve().parent / "csrc"
#: The torque dither stage's C source (the compiled loop's and the firmware's too).
DITHER_H = Path(__file__).resolve().parent.parent / "sim" / "csrc" / "sbtwr_dither.h"


def _define(name: str, value: Any) -> str:
    return f"#define {name} {value}"


def controller_lines(spec: dict[str, Any], est: dict[str, Any] | None) -> list[str]:
    """The ``SIL_*`` macros naming a controller's (and estimator's) C functions and sizes,
    for a C file that calls them by these names (``csrc/sil_loop.c``, the PIL firmware's
    ``pil_config.h``); spec and est as in ``sbtwr_c.json``, est None for the ideal one."""
    p = spec["prefix"]
    lines = [_define(f"SIL_{k.upper()}", spec[k]) for k in ("init", "set_params", "step")]
    lines += [_define("SIL_STATE", spec["state_type"]),
              *(_define(f"SIL_N_{k.upper()}", spec[f"n_{k}"]) for k in ("gains", "diag",
                                                                         "theta")),
              "#define SIL_DIAG_ARG(d) , d" if spec["n_diag"] else "#define SIL_DIAG_ARG(d)"]
    if spec["n_theta"]:
        lines += [_define("SIL_SET_THETA", f"{p}_set_theta"), _define("SIL_THETA", f"{p}_theta")]
    if est is None:
        return [*lines, _define("SIL_EST_IDEAL", 1), _define("SIL_EST_N", 0)]
    return [*lines, _define("SIL_EST_IDEAL", 0),
            *(_define(f"SIL_EST_{k.upper()}", est[k]) for k in ("init", "set_params",
                                                                 "set_config", "step",
                                                                 "estimate")),
            _define("SIL_EST_STATE", est["state_type"]), _define("SIL_EST_N", est["n_est"]),
            _define("SIL_EST_N_CONFIG", est["n_config"]),
            _define("SIL_EST_N_V", "SBTWR_N_V"), _define("SIL_EST_N_M", "SBTWR_N_M")]


def _layout_lines(lay: Layout, cfg: SimConfig) -> list[str]:
    """The stages, the log's columns (``Layout``) and the plant's sizes."""
    cols = lay.columns()
    lines = [_define("SIL_MEASURED", int(lay.measured)), _define("SIL_MOTORS", int(cfg.voltage)),
             _define("SIL_INDUCTIVE", int(cfg.inductive)),
             _define("SIL_N_CUR", cfg.n_current), _define("SIL_N_LOG", lay.n_log),
             _define("SIL_N_SLOW", lay.n_slow),
             *(_define(f"SIL_COL_{k.upper()}", cols[k].start if k in cols else -1)
               for k in ("u", "diag", "xhat", "motor")),
             _define("SIL_COL_READINGS", cols[reading_columns()[0][0]].start
                     if lay.measured else -1)]
    nv = n_voltage() if cfg.voltage else 0
    lines += [_define("SIL_N_V", nv), _define("SIL_NQ", len(layout.inputs()) + nv),
              _define("SIL_N_W", artifacts.function("wheel_rates").size1_out(0)),
              _define("SIL_N_I", artifacts.function("dynamics_motors_l0").size1_out(1))]
    lines += _z_lines()
    names = [n for n, _ in MOTOR_SERIES]
    lines += [_define(f"SIL_MOTOR_{k.upper()}", names.index(first))
              for k, first in (("v", "V_r"), ("duty", "duty_r"), ("i", "i_r"),
                               ("tau", "tau_motor_r"), ("saturated", "saturated"))]
    idx = {str(r["name"]): int(r["index"]) for r in motors.layout()}
    lines += [_define("SIL_N_M", len(idx)), _define("SIL_N_DRIVE", len(drive_names())),
              *(_define(f"SIL_M_{k}", idx[n]) for k, n in (
                  ("KT", "torque_constant"), ("CV", "viscous"), ("CC", "coulomb"),
                  ("WS", "coulomb_speed")))]
    return lines


def _z_lines() -> list[str]:
    """The measurement vector z, its groups and the run's error row, from the generated layout
    (``sbtwr.estimation.measurement``): the tables csrc/sil_loop.c iterates over."""
    cols = sens_columns()
    gidx = {g.name: g.index for g in measurement.groups()}
    rows, k = [], 0
    for e in measurement.z_entries():
        err = -1 if e.counter else cols[e.name].start
        rows.append(f"{{{e.slice.start}, {e.size}, {int(e.counter)}, {err}, {gidx[e.group]}, "
                    f"{k if e.counter else -1}}}")
        k += e.size if e.counter else 0
    groups = measurement.groups()
    return [_define("SIL_N_Z", measurement.n_z()), _define("SIL_N_COUNTS", k),
            _define("SIL_N_SENS", measurement.n_errors()),
            _define("SIL_N_GROUPS", len(groups)),
            _define("SIL_Z_TABLE", "{" + ", ".join(rows) + "}"),
            _define("SIL_GROUP_COLS", "{" + ", ".join(
                str(cols[f"valid_{g.name}"].start) for g in groups) + "}"),
            _define("SIL_GROUP_BITS", "{" + ", ".join(f"{g.bit}u" for g in groups) + "}")]


def _track_lines(estimator: str | None, track: bool) -> list[str]:
    """The track stage's macros (``csrc/sil_track.c``): its sizes, the filter's states, where
    its constants start in consts, the samples it reads, the estimator's odometry settings."""
    if not track or estimator in (None, "ideal"):
        return [_define("SIL_TRACK", 0)]
    est = estimators.load(estimator)
    trk = artifacts.load_json("track.json")
    states = list(trk["states"])
    z = {e.name: e.slice.start for e in measurement.z_entries()}
    bits = {g.name: g.bit for g in measurement.groups()}
    return [_define("SIL_TRACK", 1), _define("SIL_TRACK_N_EST", len(trk["est"])),
            _define("SIL_TRACK_N_CONFIG", len(trk["config"])),
            *(_define(f"SIL_TRACK_{k.upper()}", states.index(k)) for k in ("b", "e", "b_z")),
            _define("SIL_TRACK_EST_ALPHA", est.index("alpha")),
            # consts = [mount, counts_per_rev, estimator config, the track stage's constants]
            _define("SIL_C_TRK", f"(SIL_C_EST + {len(est.config_names)})"),
            _define("SIL_Z_GYRO_Z", z["gyro"] + 2), _define("SIL_Z_DPHI", z["dphi"]),
            _define("SIL_BIT_IMU", f"{bits['imu']}u"),
            _define("SIL_BIT_ENC", f"{bits['encoders']}u"),
            *(_define(f"SIL_EST_{k.upper()}", est.config_names.index(k))
              for k in track_stage.ODOMETRY)]


def _config_header(spec: dict[str, Any], est: dict[str, Any] | None,
                   sensors: dict[str, Any], lay: Layout, cfg: SimConfig,
                   estimator: str | None = None, track: bool = False) -> str:
    sizes = dict(sensors["args"]) | dict(sensors["outs"])
    n_mount = sizes["mount"]
    lines = [
        "/* Written by runtime/host_c/sil.py: the controller (and estimator) the SIL loop drives,",
        " * its stages and the columns of its log (sbtwr.sim.result.Layout). */",
        "#ifndef SIL_CONFIG_H", "#define SIL_CONFIG_H",
        *(_define(f"SIL_N_{name.upper()}", sizes[name]) for name in ("gyro", "accel", "wheel",
                                                                     "mount")),
        _define("SIL_N_PHI", sizes["wheel"] if lay.measured else 0),
        # consts = [mount, counts_per_rev, estimator config] (ClosedLoop._inputs)
        _define("SIL_C_MOUNT", 0), _define("SIL_C_CPR", n_mount),
        _define("SIL_C_EST", n_mount + 1),
        *controller_lines(spec, est), *_layout_lines(lay, cfg),
        *_track_lines(estimator, track), "#endif"]
    return "\n".join(lines) + "\n"


def sources(name: str, directory: Path | None = None, estimator: str | None = None, *,
            cfg: SimConfig | None = None, track: bool = False) -> dict[str, str]:
    """File name -> C text of the SIL loop ``sil_run`` for controller ``name``; measured with
    ``estimator`` ("ekf", "cf", or "ideal"), voltage output (the output stage, the plant with
    motors) with ``cfg.output = "voltage"``, the gyro's track stage (``sbtwr_track.c``,
    ``csrc/sil_track.c``) feeding the estimator's odometry with ``track``; the benchmarks
    compile the same files into a plain C program."""
    cfg = cfg or SimConfig()
    d = clib.c_dir(directory)
    api = clib.manifest(d)
    spec = api["controllers"][name]
    est = None if estimator in (None, "ideal") else api["estimators"][estimator]
    n_est = 0 if est is None else int(est["n_est"])
    track = track and est is not None
    lay = Layout(int(spec["n_diag"]), int(spec["n_theta"]), estimator is not None, n_est,
                 motors=cfg.voltage, n_track=track_stage.n_z() if track else 0)
    files = ["sbtwr_common.h", "sbtwr_controller.h", "sbtwr_controller.c", "sbtwr_model.h",
             "sbtwr_sensors.h"]
    inc = ["sbtwr_model.c", "sbtwr_sensors.c"]  # compiled in double by sil_plant.c
    if est is not None:
        files += ["sbtwr_estimator.h", "sbtwr_estimator.c"]
    if cfg.voltage:
        files += ["sbtwr_drive.h", "sbtwr_drive.c", "sbtwr_motors.h"]
        inc.append("sbtwr_motors.c")
    if track:
        files += ["sbtwr_track.h", "sbtwr_track.c"]
    out = {f: (d / f).read_text() for f in files}
    out.update({f"{f}.inc": (d / f).read_text() for f in inc})
    out.update({
        "sil_config.h": _config_header(spec, est, api["sensors"]["sensors"], lay, cfg,
                                       estimator, track),
        "sil_plant.h": (CSRC / "sil_plant.h").read_text(),
        "sil_plant.c": (CSRC / "sil_plant.c").read_text(),
        "sil_loop.c": (CSRC / "sil_loop.c").read_text(),
        "sbtwr_dither.h": DITHER_H.read_text(),
    })
    if track:
        out.update({f: (CSRC / f).read_text() for f in ("sil_track.h", "sil_track.c")})
    return out


@functools.cache
def _library(name: str, real: str, directory: str, stamp: float, estimator: str | None,
             cfg: SimConfig, flags: tuple[str, ...] = (), track: bool = False) -> Any:
    srcs = sources(name, Path(directory), estimator, cfg=cfg, track=track)
    lib = ctypes.CDLL(str(cbuild.build_shared(srcs, "sil_loop",
                                              extra_flags=(*clib.real_flags(real), *flags))))
    dp, ci, cd = ctypes.POINTER(ctypes.c_double), ctypes.c_int, ctypes.c_double
    fn = lib.sil_run
    fn.argtypes = [dp, dp, dp, dp, dp, ci, dp, ci, dp, dp, dp, dp, ci, ci, cd, ci, ci, cd, cd,
                   cd, dp, dp, ctypes.c_void_p]
    fn.restype = ci
    return fn


class SilLoop(LoopBackend):
    """The C controller on the C plant, for one controller, one ``SimConfig``, one precision;
    measured (C sensors, C estimator, delay) when given a ``Sensing``; with the C output stage
    and the plant with motors when ``cfg.output = "voltage"``; ``flags``: extra compiler flags
    of the generated C (``-DSBTWR_ACTIVE_RULES``: the FBFN on its active rules). ``run`` is
    ``LoopBackend.run`` (the arguments of ``ClosedLoop.run``)."""

    def __init__(self, controller: Any = "smc", cfg: SimConfig | None = None, *,
                 real: str = "double", directory: Path | None = None,
                 sensing: Sensing | None = None, flags: tuple[str, ...] = (),
                 dither: bool = False) -> None:
        self.name = controller if isinstance(controller, str) else controller.name
        self.cfg = cfg or SimConfig()
        self.cfg.validate()
        if self.cfg.wheels:  # the C plant (csrc/sil_plant.c) has the model's equal wheels
            raise SimulationError("SimConfig.wheels: the C SIL plant has equal wheels; run "
                                  "unequal wheels in the compiled loop (sbtwr.sim)")
        self.real = real
        self.takes_dither = dither  # the torque dither stage (csrc/sil_loop.c's hook)
        clib.real_flags(real)
        d = clib.c_dir(directory)
        api = clib.manifest(d)
        if self.name not in api["controllers"]:
            raise KeyError(f"no generated C controller {self.name!r}")
        self.spec = api["controllers"][self.name]
        self.gain_names = tuple(self.spec["gains"])
        self.diag_names = tuple(self.spec["diag"])
        self.n_theta = int(self.spec["n_theta"])
        self.status_codes: dict[str, int] = dict(api["status"])
        self.sensing = sensing
        self.estimator = None
        self.delay = 0
        if sensing is not None:
            self.delay = delay_steps(sensing.spec, self.cfg)
            if sensing.estimator != "ideal":
                self.estimator = estimators.load(sensing.estimator)
        kind = None if sensing is None else sensing.estimator
        #: the gyro's track stage before the estimator (Sensing refuses it with "ideal")
        self.track = sensing is not None and sensing.track
        files = [f for f in ("sbtwr_controller.c", "sbtwr_model.c", "sbtwr_sensors.c",
                             "sbtwr_estimator.c", "sbtwr_drive.c", "sbtwr_motors.c",
                             "sbtwr_track.c") if (d / f).is_file()]
        stamp = max((d / f).stat().st_mtime for f in files)
        self._run = _library(self.name, real, str(d.resolve()), stamp, kind,
                             SimConfig(output=self.cfg.output, inductive=self.cfg.inductive),
                             tuple(flags), self.track)
        self.layout = Layout(len(self.diag_names), self.n_theta, sensing is not None,
                             0 if self.estimator is None else self.estimator.n_est,
                             motors=self.cfg.voltage,
                             n_track=track_stage.n_z() if self.track else 0)

    def _refused(self, done: int) -> SimulationError:
        code = -done - 100
        label = next((k for k, v in self.status_codes.items() if v == code), str(code))
        return SimulationError(f"the C controller or estimator refused its parameters, gains, "
                               f"settings or initial values: {label}")

    def _execute(self, args: RunArgs, meas: MeasuredInputs | None, drive: MotorDrive | None,
                 wheels: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """``sil_run`` over the run (``csrc/sil_loop.c``); SimulationError if a C init refuses
        its parameters, gains or settings. ``wheels`` is empty: the C plant has equal wheels
        (``__init__`` refuses ``SimConfig.wheels``)."""
        cfg, n, lay = self.cfg, args.n, self.layout
        LOG = np.empty((n, lay.n_log))  # the loop writes every row up to the steps it took
        SLOW = np.empty((n // args.theta_every if lay.n_slow else 0, lay.n_slow))
        dp = ctypes.POINTER(ctypes.c_double)

        def c(a: np.ndarray | None) -> Any:
            return a.ctypes.data_as(dp) if a is not None and a.size else None

        pp, pc = args.pp, args.pc
        dv = None if drive is None else np.ascontiguousarray(drive.vector())
        xh0, sens, consts = (None, None, None) if meas is None else (meas.xhat0, meas.sens,
                                                                      meas.consts)
        done = self._run(c(args.x0), c(xh0), c(args.theta0),
                         c(np.ascontiguousarray(args.ref[:n])), c(pp),
                         pp.shape[-1] if pp.ndim == 2 else 0, c(pc),
                         pc.shape[-1] if pc.ndim == 2 else 0, c(args.gains), c(dv), c(sens),
                         c(consts), n, args.theta_every, cfg.dt, cfg.substeps, self.delay,
                         cfg.torque_limit, cfg.fall_angle, cfg.friction, c(LOG), c(SLOW),
                         None if args.dither is None else ctypes.byref(args.dither.block()))
        if done < 0:
            raise self._refused(done)
        return LOG, SLOW, done


class SilMotorLoop(SilLoop):
    """``SilLoop`` of a voltage-output ``SimConfig`` (the former ``sil_motors`` loop): the C
    controller and output stage on the C plant with motors."""

    def __init__(self, controller: Any = "smc", cfg: SimConfig | None = None, *,
                 real: str = "double", directory: Path | None = None) -> None:
        cfg = cfg or SimConfig(output="voltage")
        if cfg.output != "voltage":
            raise SimulationError("SilMotorLoop needs SimConfig(output='voltage'); "
                                  "sbtwr.host_c.sil.SilLoop runs torque output")
        super().__init__(controller, cfg, real=real, directory=directory)

    def run(self, x0: np.ndarray, ref: np.ndarray, p_plant: np.ndarray, p_ctrl: np.ndarray,
            gains: np.ndarray, theta0: np.ndarray | None = None,
            theta_every: int = THETA_EVERY, drive: MotorDrive | None = None,
            **kw: Any) -> SimResult:
        """``SilLoop.run``; ``drive`` is required."""
        if drive is None:
            raise SimulationError("SilMotorLoop.run needs the MotorDrive (drive=...)")
        return super().run(x0, ref, p_plant, p_ctrl, gains, theta0, theta_every, drive=drive,
                           **kw)

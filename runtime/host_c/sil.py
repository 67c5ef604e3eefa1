"""Software-in-the-loop: the generated C controller (and estimator) driving the generated C plant.

``SilLoop`` has the interface of ``runtime.simulate.ClosedLoop`` (same ``run`` arguments, a
``SimResult`` out, the same status codes, stop rules and log layout) but runs nothing from
CasADi: the controller is ``generated/c/sbtwr_controller.c`` (in float or double, as firmware
would build it), the plant ``generated/c/sbtwr_model.c`` (always double: the plant is the world,
not the firmware) integrated by RK4 in ``csrc/sil_plant.c``. Unmeasured (``csrc/sil_loop.c``):
one period is the C step at the sampled state (zero-order hold over dt), torques clipped to
``torque_limit``, ``substeps`` RK4 steps (with the optional wheel friction). Measured, given a
``Sensing`` (``csrc/sil_measured.c``): the generated C sensor models (double) read the true
state, the run's sensor errors are added, the encoders truncate to counts, the generated C
estimator (``sbtwr_estimator.c``, in the controller's precision) fuses the samples and the C
controller acts on its estimate, with the delay; the same semantics as the compiled loop.
The run stops at the first step that falls or whose state, torque or C status is not finite /
OK.

The library is compiled once per (controller, estimator, precision, generated sources) and
cached by content hash (``runtime.cbuild``).
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import Any

import numpy as np

from ..core import cbuild, layout
from ..estimation import estimators
from ..estimation.sensors import draw_errors
from ..sim.args import check_run_args
from ..sim.config import (
    THETA_EVERY,
    Sensing,
    SimConfig,
    SimulationError,
    delay_steps,
    vector,
)
from ..sim.result import Layout, SimResult, assemble_result
from . import controllers as cctl

CSRC = Path(__file__).resolve().parent / "csrc"


def _config_header(spec: dict[str, Any], est: dict[str, Any] | None,
                   sensors: dict[str, Any]) -> str:
    p = spec["prefix"]
    sizes = dict(sensors["args"]) | dict(sensors["outs"])
    lines = [
        "/* Written by runtime/sil.py: the controller (and estimator) the SIL loop drives. */",
        *(f"#define SIL_N_{name.upper()} {sizes[name]}" for name in ("gyro", "accel", "wheel",
                                                                    "mount")),
        f"#define SIL_STATE {spec['state_type']}",
        f"#define SIL_INIT {spec['init']}",
        f"#define SIL_SET_PARAMS {spec['set_params']}",
        f"#define SIL_STEP {spec['step']}",
        f"#define SIL_N_GAINS {spec['n_gains']}",
        f"#define SIL_N_DIAG {spec['n_diag']}",
        f"#define SIL_N_THETA {spec['n_theta']}",
        "#define SIL_DIAG_ARG(d) , d" if spec["n_diag"] else "#define SIL_DIAG_ARG(d)",
    ]
    lines = ["#ifndef SIL_CONFIG_H", "#define SIL_CONFIG_H", *lines]
    if spec["n_theta"]:
        lines.append(f"#define SIL_SET_THETA {p}_set_theta")
        lines.append(f"#define SIL_THETA {p}_theta")
    if est is None:
        lines += ["#define SIL_EST_IDEAL 1", "#define SIL_EST_N 0"]
    else:
        lines += ["#define SIL_EST_IDEAL 0", f"#define SIL_EST_STATE {est['state_type']}",
                  f"#define SIL_EST_INIT {est['init']}",
                  f"#define SIL_EST_SET_PARAMS {est['set_params']}",
                  f"#define SIL_EST_STEP {est['step']}",
                  f"#define SIL_EST_ESTIMATE {est['estimate']}",
                  f"#define SIL_EST_N {est['n_est']}",
                  f"#define SIL_EST_N_CONFIG {est['n_config']}"]
    return "\n".join([*lines, "#endif"]) + "\n"


def sources(name: str, directory: Path | None = None, estimator: str | None = None
            ) -> dict[str, str]:
    """File name -> C text of the SIL loop for controller ``name``: ``sil_run`` in
    ``sil_loop.c``, and with ``estimator`` ("ekf", "cf", or "ideal") ``sil_run_measured`` in
    ``sil_measured.c``; the benchmarks compile the same files into a plain C program."""
    d = cctl.c_dir(directory)
    api = cctl.manifest(d)
    spec = api["controllers"][name]
    est = None
    if estimator not in (None, "ideal"):
        est = api["estimators"][estimator]
    files = ("sbtwr_controller.h", "sbtwr_controller.c", "sbtwr_model.h", "sbtwr_sensors.h",
             "sbtwr_estimator.h")
    out = {f: (d / f).read_text() for f in files}
    out.update({
        "sbtwr_model.c.inc": (d / "sbtwr_model.c").read_text(),  # compiled by sil_plant.c
        "sbtwr_sensors.c.inc": (d / "sbtwr_sensors.c").read_text(),
        "sil_config.h": _config_header(spec, est, api["sensors"]["sensors"]),
        "sil_plant.h": (CSRC / "sil_plant.h").read_text(),
        "sil_plant.c": (CSRC / "sil_plant.c").read_text(),
        "sil_loop.c": (CSRC / "sil_loop.c").read_text(),
    })
    if estimator is not None:
        out["sil_measured.c"] = (CSRC / "sil_measured.c").read_text()
        out["sbtwr_estimator.c"] = (d / "sbtwr_estimator.c").read_text()
    return out


@functools.cache
def _library(name: str, real: str, directory: str, stamp: float, estimator: str | None
             ) -> ctypes._CFuncPtr:
    lib = ctypes.CDLL(str(cbuild.build_shared(sources(name, Path(directory), estimator),
                                              "sil_loop", extra_flags=cctl.real_flags(real))))
    dp, ci, cd = ctypes.POINTER(ctypes.c_double), ctypes.c_int, ctypes.c_double
    if estimator is None:
        fn = lib.sil_run
        fn.argtypes = [dp, dp, dp, dp, ci, dp, ci, dp, ci, ci, cd, ci, cd, cd, cd, dp, dp, dp]
    else:
        fn = lib.sil_run_measured
        fn.argtypes = [dp, dp, dp, dp, dp, ci, dp, ci, dp, dp, dp, ci, ci, cd, ci, ci, cd, cd,
                       cd, dp, dp]
    fn.restype = ci
    return fn


class SilLoop:
    """The C controller on the C plant, for one controller, one ``SimConfig``, one precision;
    measured (C sensors, C estimator, delay) when given a ``Sensing``."""

    def __init__(self, controller: Any = "smc", cfg: SimConfig | None = None, *,
                 real: str = "double", directory: Path | None = None,
                 sensing: Sensing | None = None) -> None:
        self.name = controller if isinstance(controller, str) else controller.name
        self.cfg = cfg or SimConfig()
        self.cfg.validate()
        if self.cfg.wheels:  # the C plant (csrc/sil_plant.c) has the model's equal wheels
            raise SimulationError("SimConfig.wheels: the C SIL plant has equal wheels; run "
                                  "unequal wheels in the compiled loop (sbtwr.sim)")
        self.real = real
        cctl.real_flags(real)
        d = cctl.c_dir(directory)
        api = cctl.manifest(d)
        if self.name not in api["controllers"]:
            raise KeyError(f"no generated C controller {self.name!r}")
        self.spec = api["controllers"][self.name]
        self.gain_names = tuple(self.spec["gains"])
        self.diag_names = tuple(self.spec["diag"])
        self.n_theta = int(self.spec["n_theta"])
        self.status_codes: dict[str, int] = dict(api["status"])
        self.sensing = sensing
        self.estimator = None
        if sensing is not None:
            self.delay = delay_steps(sensing.spec, self.cfg)
            if sensing.estimator != "ideal":
                self.estimator = estimators.load(sensing.estimator)
        kind = None if sensing is None else sensing.estimator
        files = ("sbtwr_controller.c", "sbtwr_model.c", "sbtwr_sensors.c", "sbtwr_estimator.c")
        stamp = max((d / f).stat().st_mtime for f in files)
        self._run = _library(self.name, real, str(d.resolve()), stamp, kind)
        self.layout = Layout(len(self.diag_names), self.n_theta, sensing is not None,
                             0 if self.estimator is None else self.estimator.n_est)

    def _refused(self, done: int) -> SimulationError:
        code = -done - 100
        label = next((k for k, v in self.status_codes.items() if v == code), str(code))
        return SimulationError(f"the C controller or estimator refused its parameters, gains, "
                               f"settings or initial values: {label}")

    def run(
        self,
        x0: np.ndarray,
        ref: np.ndarray,
        p_plant: np.ndarray,
        p_ctrl: np.ndarray,
        gains: np.ndarray,
        theta0: np.ndarray | None = None,
        theta_every: int = THETA_EVERY,
        *,
        xhat0: np.ndarray | None = None,
        errors: Any = None,
    ) -> SimResult:
        """Simulate len(ref) - 1 control periods (arguments as ``ClosedLoop.run``).

        x0 (n_state,); ref (n+1, n_ref); p_plant, p_ctrl (n_params,) or (n, n_params); gains
        in the controller's layout (an adaptive controller's ``dt`` gain equal to the control
        period); theta0 (n_theta,) for an adaptive controller; theta (and the estimator state)
        logged every ``theta_every`` periods; measured only: xhat0, errors as in
        ``ClosedLoop.run``. Raises SimulationError on bad input, including parameters, gains
        or settings the C inits refuse.
        """
        cfg = self.cfg
        args = check_run_args(self.name, self.gain_names, self.n_theta, x0, ref, p_plant,
                              p_ctrl, gains, theta0, theta_every, cfg.dt)
        n = args.n
        lay = self.layout
        LOG = np.empty((n, lay.n_log))  # the loop writes every row up to the steps it took
        SLOW = np.empty((n // theta_every if lay.n_slow else 0, lay.n_slow))
        refc = np.ascontiguousarray(args.ref[:n])
        dp = ctypes.POINTER(ctypes.c_double)

        def c(a: np.ndarray) -> Any:
            return a.ctypes.data_as(dp) if a.size else None

        pp, pc = args.pp, args.pc
        ps, cs = pp.shape[-1] if pp.ndim == 2 else 0, pc.shape[-1] if pc.ndim == 2 else 0
        if self.sensing is None:
            X = np.zeros((n, len(layout.state()) + 1))
            LOGU = np.zeros((n, len(layout.inputs()) + len(self.diag_names) + 1))
            done = self._run(c(args.x0), c(args.theta0), c(refc), c(pp), ps, c(pc), cs,
                             c(args.gains), n, theta_every, cfg.dt, cfg.substeps,
                             cfg.torque_limit, cfg.fall_angle, cfg.friction, c(X), c(LOGU),
                             c(SLOW))
            if done < 0:
                raise self._refused(done)
            return assemble_result(cfg, args, np.hstack([X[:done], LOGU[:done]]), SLOW, lay,
                                   self.diag_names)
        spec = self.sensing.spec
        xh0 = args.x0 if xhat0 is None else vector("xhat0", xhat0, len(layout.state()))
        cfg_vec = np.zeros(0)
        est0 = None
        if self.estimator is not None:
            cfg_vec = self.estimator.config(spec, cfg.dt, dict(self.sensing.overrides))
            est0 = self.estimator.init(xh0, cfg_vec)
        errs = errors if errors is not None else draw_errors(spec, n, cfg.dt)
        sens = errs.rows()
        if sens.shape[0] != n:
            raise SimulationError(f"errors must have {n} rows; got {sens.shape[0]}")
        consts = np.concatenate([spec.imu.mount, [spec.encoders.counts_per_rev], cfg_vec])
        done = self._run(c(args.x0), c(np.ascontiguousarray(xh0)), c(args.theta0), c(refc),
                         c(pp), ps, c(pc), cs, c(args.gains), c(sens), c(consts), n,
                         theta_every, cfg.dt, cfg.substeps, self.delay, cfg.torque_limit,
                         cfg.fall_angle, cfg.friction, c(LOG), c(SLOW))
        if done < 0:
            raise self._refused(done)
        est_names = () if self.estimator is None else self.estimator.est_names
        return assemble_result(cfg, args, LOG[:done], SLOW, lay, self.diag_names,
                               est0=est0, est_names=est_names)

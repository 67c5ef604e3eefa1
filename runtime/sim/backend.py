"""What every closed-loop backend shares (``LoopBackend``): the checks of a run's arguments,
the measured loop's inputs (initial estimate, sensor errors, constants) and the result. A
backend (the compiled loop ``sbtwr.sim.loop.ClosedLoop``, the SIL loop
``sbtwr.host_c.sil.SilLoop``, the firmware loop ``sbtwr.target.pil_loop.FirmwareLoop``) gives
``_execute``."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..core import layout
from ..estimation.estimators import Estimator
from ..estimation.sensors import SensorErrors, draw_errors
from . import track_stage
from .args import RunArgs, check_run_args
from .config import (
    THETA_EVERY,
    MotorDrive,
    Sensing,
    SimConfig,
    SimulationError,
    vector,
    wheel_tail,
)
from .dither import Dither
from .result import Layout, SimResult, assemble_result


@dataclass
class MeasuredInputs:
    """A measured run's inputs: the estimator's initial estimate xhat0 (n_state,) and state
    est0 (n_est,), the sensor errors per period ``sens`` (n, n_sens, ``SensorErrors.rows()``)
    and the run's constants ``consts`` = [mount, counts_per_rev, estimator config, <track
    stage: its constants>]; with the track stage its part of z at the start, ``track0``."""

    xhat0: np.ndarray
    est0: np.ndarray
    sens: np.ndarray
    consts: np.ndarray
    track0: np.ndarray | None = None


class LoopBackend:
    """A closed loop for one controller and one ``SimConfig``, measured when it has a
    ``Sensing``. Subclasses set the attributes below and implement ``_execute``."""

    name: str
    gain_names: tuple[str, ...]
    diag_names: tuple[str, ...]
    n_theta: int
    cfg: SimConfig
    sensing: Sensing | None
    estimator: Estimator | None
    layout: Layout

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
        errors: SensorErrors | None = None,
        drive: MotorDrive | None = None,
        wheels: Sequence[float] | None = None,
        dither: Dither | None = None,
    ) -> SimResult:
        """Simulate len(ref) - 1 control periods.

        x0 (n_state,); ref (n+1, n_ref) sampled at k dt; p_plant and p_ctrl (n_params,) or
        (n, n_params), one row per period (a payload change mid-run; a controller told the
        truth); gains as the controller's layout (an adaptive controller's ``dt`` gain must be
        the control period); theta0 the initial adaptive state (required if the controller is
        adaptive), logged every ``theta_every`` periods (SimResult.theta_t gives the times),
        as is the estimator's state in a measured loop. Measured loop only: xhat0 the
        estimator's initial estimate (default x0), errors the sensor errors of the run
        (default: drawn from the spec's seed). drive: the motors (required with ``output =
        "voltage"`` and only then; the currents start at 0). wheels: the plant's wheel radii
        [R_right, R_left] (m), required with ``SimConfig.wheels`` and only then. dither: the
        torque dither stage's block (``sbtwr.sim.dither.Dither``), added to the controller's
        output each period, on a backend built with the stage only (``ClosedLoop(...,
        dither=True)``, ``SilLoop(..., dither=True)``). Sizes are those of
        ``generated/parameters.json``, ``controllers.json`` and ``motors.json``. Raises
        SimulationError on bad input.
        """
        args = check_run_args(self.name, self.gain_names, self.n_theta, x0, ref, p_plant,
                              p_ctrl, gains, theta0, theta_every, self.cfg.dt)
        if self.cfg.voltage != (drive is not None):
            raise SimulationError("a MotorDrive is required with output = 'voltage' and "
                                  "only then")
        args = self._dithered(args, dither)
        meas = self._measured_inputs(args, xhat0, errors)
        LOG, SLOW, done = self._execute(args, meas, drive, wheel_tail(self.cfg, wheels))
        est = self.estimator
        return assemble_result(self.cfg, args, LOG[:done], SLOW, self.layout, self.diag_names,
                               est0=None if meas is None else meas.est0,
                               est_names=() if est is None else est.est_names,
                               track0=None if meas is None else meas.track0)

    #: The backend was built with the torque dither stage.
    takes_dither: bool = False

    def _dithered(self, args: RunArgs, dither: Dither | None) -> RunArgs:
        if dither is None and not self.takes_dither:
            return args
        if dither is None or not self.takes_dither:
            raise SimulationError(f"{self.name} on {type(self).__name__}: a torque dither "
                                  "needs a loop built with its stage (ClosedLoop(..., "
                                  "dither=True), SilLoop(..., dither=True)) and only that loop")
        if not isinstance(dither, Dither) or not (np.isfinite(dither.amplitude)
                                                  and np.isfinite(dither.ramp)):
            raise SimulationError(f"dither must be a sbtwr.sim.dither.Dither with a finite "
                                  f"amplitude and ramp; got {dither!r}")
        return replace(args, dither=dither)

    def _execute(self, args: RunArgs, meas: MeasuredInputs | None, drive: MotorDrive | None,
                 wheels: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """(LOG (>= done, n_log), SLOW (n // theta_every, n_slow), steps taken): rows as
        ``Layout``; ``wheels`` the gains' tail of ``SimConfig.wheels`` (``wheel_tail``)."""
        raise NotImplementedError

    def estimator_config(self) -> np.ndarray:
        """The estimator's settings for this loop (the sensor spec, dt, the overrides)."""
        if self.estimator is None or self.sensing is None:
            return np.zeros(0)
        return self.estimator.config(self.sensing.spec, self.cfg.dt,
                                     dict(self.sensing.overrides))

    def _measured_inputs(self, args: RunArgs, xhat0: np.ndarray | None,
                         errors: SensorErrors | None) -> MeasuredInputs | None:
        if self.sensing is None:
            return None
        spec = self.sensing.spec
        xh0 = args.x0 if xhat0 is None else vector("xhat0", xhat0, len(layout.state()))
        cfg_vec = self.estimator_config()
        est0 = np.zeros(0) if self.estimator is None else self.estimator.init(xh0, cfg_vec)
        errs = errors if errors is not None else draw_errors(spec, args.n, self.cfg.dt)
        sens = errs.rows()
        if sens.shape[0] != args.n:
            raise SimulationError(f"errors must have {args.n} rows; got {sens.shape[0]}")
        consts = np.concatenate([spec.imu.mounting, [spec.encoders.counts_per_rev], cfg_vec])
        if not self.sensing.track:
            return MeasuredInputs(np.ascontiguousarray(xh0), est0, sens, consts)
        assert self.estimator is not None  # Sensing refuses the track stage with "ideal"
        odo = {k: float(cfg_vec[self.estimator.config_names.index(k)])
               for k in track_stage.ODOMETRY}
        pc0 = np.atleast_2d(args.pc)[0]
        track0 = track_stage.initial(pc0, odo, float(xh0[layout.state().index("alpha")]))
        consts = np.concatenate([consts, track_stage.constants(self.cfg.dt,
                                                               spec.encoders.counts_per_rev)])
        return MeasuredInputs(np.ascontiguousarray(xh0), est0, sens, consts, track0)

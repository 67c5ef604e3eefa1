"""The fixed settings of a closed loop: ``SimConfig`` and its checks, the motors of a
voltage-output loop (``MotorDrive``), the sensing of a measured loop (``Sensing``) and the
loop's shape (``LoopShape``: which optional stages a compiled loop has)."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from ..core import artifacts, defaults
from ..core.errors import InputError
from ..core.schema import Integer, Loc, Number
from ..estimation.sensors import DEFAULT_ESTIMATOR, ESTIMATOR_KINDS, SensorSpec

STATUS_COMPLETED, STATUS_FELL, STATUS_NONFINITE = "completed", "fell", "non-finite"
#: How the controller's torques reach the plant (``SimConfig.output``).
OUTPUTS = ("torque", "voltage")
#: The motor series of a voltage-output run (``SimResult.motor`` columns) and their units.
MOTOR_SERIES = (("V_r", "V"), ("V_l", "V"), ("duty_r", "1"), ("duty_l", "1"), ("i_r", "A"),
                ("i_l", "A"), ("tau_motor_r", "N m"), ("tau_motor_l", "N m"),
                ("saturated", "1"))
#: By default the adaptive parameters are logged every this many control periods.
THETA_EVERY: int = defaults.get("simulation.theta_every")
#: The range of the control period [s]: the controllers' discretised laws and the RK4 plant
#: step are checked from 0.1 ms to 20 ms (below, a run needs millions of steps per minute;
#: above, one RK4 step per period no longer resolves the tilt dynamics).
DT_RANGE = (1e-4, 2e-2)


class SimulationError(InputError):
    """Bad simulation input (names the bad value)."""


#: The plant's wheel radii [R_right, R_left] at the tail of a loop's gains (``SimConfig.wheels``).
N_WHEELS = 2


def wheel_tail(cfg: SimConfig, wheels: Sequence[float] | None) -> np.ndarray:
    """The gains' tail of ``SimConfig.wheels``: the plant's radii [R_right, R_left] checked
    (> 0 m), or nothing; SimulationError if given without ``cfg.wheels`` or missing with it."""
    if cfg.wheels != (wheels is not None):
        raise SimulationError("wheels [R_right, R_left] are required with SimConfig.wheels and "
                              "only then")
    if wheels is None:
        return np.zeros(0)
    w = vector("wheels", np.asarray(wheels, dtype=float), N_WHEELS)
    if np.any(w <= 0):
        raise SimulationError(f"wheels = {w.tolist()!r}: radii must be > 0 m")
    return w


@dataclass(frozen=True)
class SimConfig:
    """Fixed settings of a closed loop (changing them compiles a new loop). The defaults here
    are the defaults of every scenario's [simulation] table."""

    dt: float = defaults.get("simulation.dt")  # control period [s]
    substeps: int = defaults.get("simulation.substeps")  # RK4 steps per control period
    torque_limit: float = defaults.get("simulation.torque_limit")  # per wheel [N m]
    fall_angle: float = defaults.get("simulation.fall_angle")  # fallen beyond |alpha| [rad]
    friction: float = defaults.get("simulation.friction")  # viscous, per wheel [N m s/rad]
    compiled: bool = True  # False: CasADi's virtual machine (no C compiler needed)
    output: str = "torque"  # "torque" (ideal actuators) or "voltage" (motors, MotorDrive)
    inductive: bool = False  # voltage output: the currents are states (plant inductance > 0)
    #: the plant rolls on wheel radii of its own, ``run(wheels=[R_right, R_left])``: the
    #: generated ``dynamics_wheels``, ``spin_rates_wheels``, ``dynamics_motors[_l0]_wheels``
    #: (derive/model/wheels.py); the radii travel at the gains' tail (``N_WHEELS``)
    wheels: bool = False

    @property
    def voltage(self) -> bool:
        """The controller's torques reach the plant through the motors' output stage."""
        return self.output == "voltage"

    @property
    def n_current(self) -> int:
        """Motor currents among the plant's states (2 with inductive motors, else 0)."""
        return 2 if self.inductive else 0

    @property
    def n_wheels(self) -> int:
        """Entries of the plant's wheel radii at the gains' tail (``N_WHEELS`` or 0)."""
        return N_WHEELS if self.wheels else 0

    @property
    def h(self) -> float:
        """The plant's RK4 step dt / substeps [s]."""
        return self.dt / self.substeps

    def validate(self) -> None:
        """SimulationError naming the first setting outside ``settings_spec()``."""
        for name, spec in settings_spec().items():
            spec.check(getattr(self, name), Loc(None, name, SimulationError))
        if self.output not in OUTPUTS:
            raise SimulationError(f"output = {self.output!r}: must be one of {OUTPUTS}")
        if self.inductive and self.output != "voltage":
            raise SimulationError("inductive = True needs output = 'voltage'")
        if self.output == "voltage" and self.friction:
            raise SimulationError(f"friction = {self.friction!r}: with output = 'voltage' the "
                                  "gearbox friction is the plant's [motors] viscous/coulomb")


@functools.cache
def settings_spec() -> dict[str, Number]:
    """The checks of ``SimConfig``'s numeric settings (scenarios' [simulation], with friction
    given in [plant]); defaults are ``SimConfig``'s."""
    d = {f.name: f.default for f in fields(SimConfig)}
    return {
        "dt": Number("s", default=d["dt"], ge=DT_RANGE[0], le=DT_RANGE[1],
                     note="0.1 to 20 ms, dividing the duration",
                     help="control period (zero-order hold)"),
        "substeps": Integer(default=d["substeps"], ge=1, le=1000,
                            help="RK4 plant steps per control period"),
        "torque_limit": Number("N m", default=d["torque_limit"], gt=0.0,
                               help="actuator limit per wheel"),
        "fall_angle": Number("rad", default=d["fall_angle"], gt=0.0, le=math.pi / 2,
                             help="|alpha| beyond which the robot has fallen"),
        "friction": Number("N m s/rad", default=d["friction"], ge=0.0,
                           help="viscous friction at each wheel, not in any controller's model"),
    }


def n_motor() -> int:
    """Length of the motor vector m (``generated/motors.json``)."""
    return len(artifacts.load_json("motors.json")["parameters"])


@dataclass(frozen=True)
class MotorDrive:
    """The run-time motor settings of a voltage-output loop: the plant's and the controller's
    motor vectors m (``generated/motors.json`` order), the supply voltage the output stage
    measures [V] and its friction compensation (0 none .. 1 full)."""

    m_plant: np.ndarray
    m_ctrl: np.ndarray
    supply: float
    friction_compensation: float = 1.0

    def vector(self) -> np.ndarray:
        """[m_plant; m_ctrl; supply; friction_compensation], the tail of the loop's gains."""
        n = n_motor()
        out = np.concatenate([np.asarray(self.m_plant, float).ravel(),
                              np.asarray(self.m_ctrl, float).ravel(),
                              [self.supply, self.friction_compensation]])
        if out.size != 2 * n + 2:
            raise SimulationError(f"MotorDrive: m_plant and m_ctrl must have {n} entries")
        finite("motor drive", out)
        return out


@dataclass(frozen=True)
class Sensing:
    """A measured loop: the sensors with their errors (``sbtwr.estimation.sensors.SensorSpec``),
    the estimator the controller is closed on ("ekf", "cf", or "ideal": the true state, sampled
    with the delay), and overrides of the estimator's settings by name."""

    spec: SensorSpec
    estimator: str = DEFAULT_ESTIMATOR
    overrides: tuple[tuple[str, float], ...] = ()
    #: the gyro's track estimate online feeds the estimator's odometry (``sim.track_stage``)
    track: bool = False

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATOR_KINDS:
            raise SimulationError(f"estimator = {self.estimator!r}: one of "
                                  f"{', '.join(ESTIMATOR_KINDS)}")
        if self.track and self.estimator == "ideal":
            raise SimulationError("track = true: the track estimate feeds an estimator's "
                                  "odometry; estimator 'ideal' has none")


@dataclass(frozen=True)
class LoopShape:
    """What a compiled loop is built for besides its controller and SimConfig: ``estimator``
    None for the unmeasured loop (no sensor, estimator or delay stage: the controller sees the
    true state at once), else the estimator kind of a measured loop, the delay in plant
    steps (dt / substeps) and whether the step acts out a scenario's [[faults]]."""

    estimator: str | None = None
    delay_steps: int = 0
    #: the step takes the fault columns (``sbtwr.sim.step.sens_columns``; measured loop only)
    faults: bool = False
    track: bool = False  # the track stage (``sbtwr.sim.track_stage``) before the estimator

    @property
    def measured(self) -> bool:
        """The loop has the sensor, estimator and delay stages."""
        return self.estimator is not None


def delay_steps(spec: SensorSpec, cfg: SimConfig) -> int:
    """The sensor delay in plant steps h = dt / substeps; SimulationError if it is not a whole
    number of them (``SensorSpec.delay_steps``, the one rule)."""
    try:
        return spec.delay_steps(cfg.h)
    except ValueError as err:
        raise SimulationError(f"delay = {spec.delay!r} s {err}") from None


def finite(name: str, arr: np.ndarray) -> None:
    """SimulationError naming the first non-finite entry of ``arr``."""
    if not np.all(np.isfinite(arr)):
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise SimulationError(f"{name} has a non-finite entry {float(arr[idx])!r} at {idx}")


def vector(name: str, val: np.ndarray, n: int) -> np.ndarray:
    """``val`` as a finite float vector of ``n`` entries (SimulationError naming ``name``)."""
    arr = np.asarray(val, dtype=float).ravel()
    if arr.shape != (n,):
        raise SimulationError(f"{name} must have {n} entries; got shape {np.shape(val)}")
    finite(name, arr)
    return arr

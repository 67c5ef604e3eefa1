"""Sensor errors and the estimator choice of a scenario: the ``[sensors]`` and ``[estimator]``
sections, validated, and the random errors of a run drawn from them.

```toml
[sensors]                    # absent: the controller sees the true state
delay = 0.001                # s from sampling to the torque being applied
seed = 1                     # of the noise, bias walks and dropouts (one run = one draw)
imu = { mount = [0.0, 0.0, 0.10], gyro_noise = 8.7e-5, gyro_bias = [0.01, -0.005, 0.008],
        accel_noise = 3.9e-3, accel_bias = [0.05, -0.03, 0.02] }
encoders = { counts_per_rev = 2048 }
current = { noise = 0.01 }   # optional: the motors' currents (voltage output only)
log = false                  # true: sbtwr simulate writes sensor_log.csv (sbtwr.identify.logs)
[estimator]                  # optional: with [sensors] and no [estimator], "ekf" runs
kind = "ekf"                 # ekf | cf | ideal (the true state, sampled with the delay)
```

Units and meaning (SI):

* ``delay`` [s]: from the sampling instant t_k to the torque computed from that sample being
  applied; a multiple of the plant step dt / substeps (0 allowed).
* ``imu.mount`` [m]: the IMU's position in the body frame from the axle midpoint (x forward,
  y left, z up the body).
* ``imu.pitch_offset`` [rad] (optional, 0 by default): the IMU's misalignment about the axle;
  its axes are the body's turned by it about y (the generated ``sensors``, derived in
  derive/model/sensor_models.py); the estimators assume an aligned IMU.
* ``imu.gyro_noise`` [rad/s/sqrt(Hz)], ``imu.accel_noise`` [m/s^2/sqrt(Hz)]: white-noise
  densities; a sample taken every dt has the standard deviation density / sqrt(dt).
* ``imu.gyro_bias`` [rad/s], ``imu.accel_bias`` [m/s^2]: initial biases, a scalar (every
  axis) or 3 values in body axes.
* ``imu.gyro_bias_walk`` [rad/s^2/sqrt(Hz)], ``imu.accel_bias_walk`` [m/s^3/sqrt(Hz)]
  (optional, 0 by default): bias random walks, b_{k+1} = b_k + N(0, walk^2 dt).
* ``imu.dropout``, ``encoders.dropout`` (optional, 0 by default): probability that a sample is
  missing (the estimator then predicts only); drawn independently per sample and sensor.
* ``log``: ``sbtwr simulate`` writes the run's readings and drive as ``sensor_log.csv`` in
  the results folder (the log contract of ``sbtwr.identify.logs``; the delay must then be a
  whole number of control periods).
* ``encoders.counts_per_rev``: each encoder reads the wheel's angle relative to the body
  quantised by truncation to counts, floor(angle counts_per_rev / (2 pi)).
* ``current.noise`` [A]: the standard deviation per sample of each motor's current
  measurement (``current_r``, ``current_l``: the plant's currents plus white noise); absent: no
  current sensor (the group's valid flag is off). Needs ``controller.output = "voltage"``.

Defaults are those of an MPU-6050-class IMU (gyro 0.005 deg/s/sqrt(Hz), accelerometer
400 ug/sqrt(Hz)) 10 cm up the body, and 2048-count encoders. The sections are ``schema``
specs (``sensors_spec``, ``estimator_spec``) that ``runtime.scenarios`` checks with the rest
of a scenario: an error names the file, the field, the value and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.errors import MISSING, InputError
from ..core.schema import REQUIRED, Array, Boolean, Choice, Loc, Number, Spec, Table
from . import measurement

#: Estimator kinds of ``[estimator] kind``: the generated estimators and "ideal".
ESTIMATOR_KINDS = ("ekf", "cf", "ideal")
DEFAULT_ESTIMATOR = "ekf"

@dataclass(frozen=True)
class ImuSpec:
    """The IMU: where it is and its errors (units in the module docstring)."""

    mount: tuple[float, float, float] = (0.0, 0.0, 0.10)
    gyro_noise: float = 8.7e-5
    gyro_bias: tuple[float, float, float] = (0.01, -0.005, 0.008)
    accel_noise: float = 3.9e-3
    accel_bias: tuple[float, float, float] = (0.05, -0.03, 0.02)
    gyro_bias_walk: float = 0.0
    accel_bias_walk: float = 0.0
    dropout: float = 0.0
    pitch_offset: float = 0.0

    @property
    def mounting(self) -> tuple[float, float, float, float]:
        """The generated ``sensors``' ``mount`` input: [m_x, m_y, m_z] [m], pitch_offset
        [rad]."""
        return (*self.mount, self.pitch_offset)


@dataclass(frozen=True)
class EncoderSpec:
    """The wheel encoders (one per wheel, on the motor: angle relative to the body)."""

    counts_per_rev: int = 2048
    dropout: float = 0.0

    @property
    def resolution(self) -> float:
        """One count [rad]."""
        return count_resolution(self.counts_per_rev)


def count_resolution(counts_per_rev: Any) -> Any:
    """One encoder count [rad]: 2 pi / counts_per_rev (a number or a CasADi expression; the
    one place of this rule)."""
    return 2 * math.pi / counts_per_rev


@dataclass(frozen=True)
class CurrentSpec:
    """The motors' current sensors (one per motor)."""

    noise: float = 0.01  # standard deviation per sample [A]


@dataclass(frozen=True)
class SensorSpec:
    """A validated ``[sensors]`` section."""

    delay: float = 0.001
    seed: int = 1
    imu: ImuSpec = field(default_factory=ImuSpec)
    encoders: EncoderSpec = field(default_factory=EncoderSpec)
    log: bool = False  # sbtwr simulate writes sensor_log.csv
    current: CurrentSpec | None = None  # None: no current sensor

    def delay_steps(self, h: float) -> int:
        """The delay in plant steps of ``h`` seconds [s]; ValueError (the reason, to be prefixed
        with where the delay came from) if it is not a whole number of them. The one place of
        this rule: ``check_delay`` and ``sbtwr.sim.config.delay_steps`` call it."""
        k = self.delay / h
        if abs(k - round(k)) > 1e-9 * max(1.0, k):
            raise ValueError(f"must be a multiple of the plant step dt / substeps = {h:g} s "
                             f"(0, {h:g}, {2 * h:g}, ...)")
        return round(k)


@dataclass(frozen=True)
class SensorErrors:
    """The random part of one run's sensor readings, one row per control period k.

    ``table`` (n, ``measurement.n_errors()``) holds, in the layout of
    ``sbtwr.estimation.measurement.error_columns`` (the generated z), per sample group the
    additive error of its non-counter entries (bias + white noise: gyro(3), accel(3)) and its
    valid flag (1.0 where the group's sample arrives, 0.0 where it is missing): [gyro, accel,
    valid_imu, valid_encoders, current, valid_current]; the properties are views of it.
    """

    table: np.ndarray

    def column(self, name: str) -> np.ndarray:
        """The columns of an entry of z (``gyro``) or of a group's flag (``valid_imu``)."""
        cols = measurement.error_columns()[name]
        return self.table[:, cols] if cols.stop - cols.start > 1 else self.table[:, cols.start]

    @property
    def gyro(self) -> np.ndarray:
        return self.column("gyro")

    @property
    def accel(self) -> np.ndarray:
        return self.column("accel")

    @property
    def imu_valid(self) -> np.ndarray:
        return self.column("valid_imu")

    @property
    def enc_valid(self) -> np.ndarray:
        return self.column("valid_encoders")

    def rows(self) -> np.ndarray:
        """(n, n_errors) C-contiguous, the table's layout."""
        return np.ascontiguousarray(self.table)


def _channels(spec: SensorSpec, dt: float) -> dict[str, tuple[float, Any, float]]:
    """Per non-counter entry of z: (standard deviation per sample, initial bias, bias walk
    density) from the spec; an entry absent here has no error (a sensor the spec lacks)."""
    imu = spec.imu
    out = {"gyro": (imu.gyro_noise / math.sqrt(dt), imu.gyro_bias, imu.gyro_bias_walk),
           "accel": (imu.accel_noise / math.sqrt(dt), imu.accel_bias, imu.accel_bias_walk)}
    if spec.current is not None:
        out["current"] = (spec.current.noise, 0.0, 0.0)
    return out


def _dropouts(spec: SensorSpec) -> dict[str, float | None]:
    """Per sample group: its dropout probability, or None if the spec has no such sensor
    (its flag is then 0: never delivered)."""
    return {"imu": spec.imu.dropout, "encoders": spec.encoders.dropout,
            "current": None if spec.current is None else 0.0}


def draw_errors(spec: SensorSpec, n: int, dt: float) -> SensorErrors:
    """The errors of ``n`` samples taken every ``dt`` seconds, from ``spec.seed``.

    White noise of density d has the per-sample standard deviation d / sqrt(dt); a bias walk
    of density w moves the bias by N(0, w^2 dt) per sample, starting from the given bias.
    """
    rng = np.random.default_rng(spec.seed)
    cols = measurement.error_columns()
    table = np.zeros((n, measurement.n_errors()))
    channels, dropouts = _channels(spec, dt), _dropouts(spec)
    # drawn in the table's order: a group added to the registry draws after the others, so
    # the draws of every existing scenario stay as they were
    for key in cols:
        out = table[:, cols[key]]
        if key.startswith("valid_"):
            dropout = dropouts.get(key.removeprefix("valid_"))
            if dropout is not None:
                out[:] = 1.0 if dropout <= 0.0 else (rng.random(n) >= dropout)[:, None]
            continue
        if key not in channels:
            continue
        sd, bias, walk = channels[key]
        # the arithmetic on a contiguous array, copied into the table's columns once (the
        # same numbers; in the strided columns it took a third longer)
        z = rng.standard_normal(out.shape)
        z *= sd
        z += np.asarray(bias)
        if walk > 0.0 and n > 1:
            steps = rng.standard_normal((n - 1, out.shape[1]))
            steps *= walk * math.sqrt(dt)
            z[1:] += np.cumsum(steps, axis=0)
        out[:] = z
    return SensorErrors(table)


# -- the [sensors] and [estimator] sections (schema specs, checked by runtime.scenarios) ------

@dataclass(frozen=True)
class Axes(Spec):
    """Three values in body axes, or one for every axis (a scalar)."""

    unit: str = ""
    default: Any = REQUIRED
    help: str = ""

    def allowed(self) -> str:
        return f"must be a finite number or a list of 3 finite numbers [{self.unit}]"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            return self._missing(loc)
        if isinstance(value, list | tuple):
            if len(value) != 3:
                raise loc.error(value, self.allowed())
            return tuple(Number(self.unit).check(v, loc.child(i)) for i, v in enumerate(value))
        try:
            v = Number(self.unit).check(value, loc)
        except InputError:
            raise loc.error(value, self.allowed()) from None
        return (v, v, v)


def sensors_spec() -> Table:
    """The ``[sensors]`` section (module docstring); absent: None (the true state)."""
    d, di, de = SensorSpec(), ImuSpec(), EncoderSpec()
    density = "white-noise density; per sample density / sqrt(dt)"
    dropout = "probability that a sample is missing (the estimator then predicts only)"
    return Table({
        "delay": Number("s", default=d.delay, ge=0.0,
                        note="a whole number of plant steps dt / substeps",
                        help="from the sampling instant to the torque being applied"),
        "seed": Number(default=d.seed, ge=0, integer=True,
                       help="of the noise, bias walks and dropouts (one run = one draw)"),
        "imu": Table({
            "mount": Array(Number("m"), length=3, default=list(di.mount),
                           help="the IMU's position in the body frame from the axle midpoint "
                                "(x forward, y left, z up the body)"),
            "pitch_offset": Number("rad", default=di.pitch_offset, ge=-0.5, le=0.5,
                                   help="the IMU's misalignment about the axle (its axes "
                                        "turned about the body's y)"),
            "gyro_noise": Number("rad/s/sqrt(Hz)", default=di.gyro_noise, ge=0.0,
                                 help="gyro " + density),
            "gyro_bias": Axes("rad/s", default=di.gyro_bias, help="gyro bias in body axes"),
            "accel_noise": Number("m/s^2/sqrt(Hz)", default=di.accel_noise, ge=0.0,
                                  help="accelerometer " + density),
            "accel_bias": Axes("m/s^2", default=di.accel_bias,
                               help="accelerometer bias in body axes"),
            "gyro_bias_walk": Number("rad/s^2/sqrt(Hz)", default=di.gyro_bias_walk, ge=0.0,
                                     help="gyro bias random walk: N(0, walk^2 dt) per sample"),
            "accel_bias_walk": Number("m/s^3/sqrt(Hz)", default=di.accel_bias_walk, ge=0.0,
                                      help="accelerometer bias random walk"),
            "dropout": Number(default=di.dropout, ge=0.0, lt=1.0, help=dropout),
        }, help="the IMU (defaults: an MPU-6050-class part 10 cm up the body)"),
        "encoders": Table({
            "counts_per_rev": Number(default=de.counts_per_rev, ge=1, integer=True,
                                     help="counts per wheel revolution; the angle relative to "
                                          "the body is truncated to counts"),
            "dropout": Number(default=de.dropout, ge=0.0, lt=1.0, help=dropout),
        }, help="the two wheel encoders (on the motors)"),
        "current": Table({
            "noise": Number("A", default=CurrentSpec().noise, ge=0.0,
                            help="standard deviation per sample of each motor current"),
        }, default=None, help="the motors' current sensors (voltage output only); absent: none"),
        "log": Boolean(default=False, help="sbtwr simulate writes sensor_log.csv (the log "
                       "sbtwr identify reads) in the results folder"),
    }, default=None, help="sensor errors and delay; absent: the controller sees the true state")


def estimator_spec() -> Table:
    """The ``[estimator]`` section: its kind (default: the default estimator with [sensors],
    "ideal" without)."""
    return Table({
        "kind": Choice(ESTIMATOR_KINDS, default=None,
                       help=f"the estimator the controller is closed on ({DEFAULT_ESTIMATOR} "
                            "with [sensors]; ideal: the true state, with the delay)"),
        "track": Boolean(default=False, help="the gyro's track estimate online: the "
                         "half-track and the radius ratio the estimator's odometry uses "
                         "(sbtwr.sim.track_stage; off for UMBmark's runs)"),
    }, default=None, help="the state estimator")


def build(section: Mapping[str, Any] | None) -> SensorSpec | None:
    """The SensorSpec of a checked ``[sensors]`` section (None if absent)."""
    if section is None:
        return None
    imu, enc = section["imu"], section["encoders"]
    return SensorSpec(
        delay=section["delay"], seed=section["seed"],
        imu=ImuSpec(mount=tuple(imu["mount"]), gyro_noise=imu["gyro_noise"],
                    gyro_bias=imu["gyro_bias"], accel_noise=imu["accel_noise"],
                    accel_bias=imu["accel_bias"], gyro_bias_walk=imu["gyro_bias_walk"],
                    accel_bias_walk=imu["accel_bias_walk"], dropout=imu["dropout"],
                    pitch_offset=imu["pitch_offset"]),
        encoders=EncoderSpec(counts_per_rev=enc["counts_per_rev"], dropout=enc["dropout"]),
        log=bool(section.get("log", False)),
        current=None if section.get("current") is None else CurrentSpec(
            noise=section["current"]["noise"]))


def estimator_kind(section: Mapping[str, Any] | None, sensors: SensorSpec | None,
                   loc: Loc) -> str:
    """The estimator of a scenario: the section's kind, or the default one with [sensors] and
    "ideal" without; an estimator without [sensors] is an error at ``loc`` (``estimator``:
    its ``kind``), as is the track estimate (``track``) without an estimator."""
    kind = None if section is None else section["kind"]
    if kind is None:
        kind = DEFAULT_ESTIMATOR if sensors is not None else "ideal"
    elif sensors is None and kind != "ideal":
        raise loc.child("kind").error(kind, "an estimator needs a [sensors] section (without "
                                            "it only 'ideal')")
    if section is not None and section.get("track") and kind == "ideal":
        raise loc.child("track").error(True, "the gyro's track estimate feeds an estimator's "
                                             "odometry: needs [sensors] and estimator.kind "
                                             "'ekf' or 'cf'")
    return str(kind)


def check_delay(spec: SensorSpec | None, dt: float, substeps: int, loc: Loc) -> None:
    """The delay is a whole number of plant steps h = dt / substeps (error at ``loc``,
    ``sensors.delay``)."""
    if spec is None:
        return
    try:
        spec.delay_steps(dt / substeps)
    except ValueError as err:
        raise loc.error(spec.delay, str(err)) from None


def check_current(spec: SensorSpec | None, voltage: bool, loc: Loc) -> None:
    """A current sensor needs motors (voltage output): error at ``loc``
    (``sensors.current``)."""
    if spec is not None and spec.current is not None and not voltage:
        raise loc.error({"noise": spec.current.noise}, "a current sensor needs motors: "
                        "controller.output = 'voltage' (or no [sensors] current)")


def check_section(spec: SensorSpec | None, dt: float, substeps: int, voltage: bool,
                  loc: Loc) -> None:
    """The checks of a [sensors] section against the simulation (``check_delay``,
    ``check_current``; ``loc`` is ``sensors``)."""
    check_delay(spec, dt, substeps, loc.child("delay"))
    check_current(spec, voltage, loc.child("current"))

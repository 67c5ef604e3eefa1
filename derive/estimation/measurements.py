"""The estimators' measurements, one entry each (issue #18 item 7): the registry the step's
measurement vector z, its sample groups, the filter's updates, its settings and the plant-side
readings follow.

Three tables:

* ``GROUPS``: the sample groups (``imu``, ``encoders``), each a bit of the step's ``valid`` mask
  (C: ``SBTWR_SAMPLE_<GROUP>``) and an entry of the CasADi step's ``valid`` vector.
* ``SAMPLES``: the entries of z in order (name, size, group, unit, the full-scale setting of
  its range check, whether it is a counter): ``gyro[3]``, ``accel[3]``, ``dphi[2]``. Each
  gives its ideal plant reading (``reading``: of the sensor models and the motor currents); a
  counter's reading is the angle the encoder counts, and z holds the increment of its counts
  since the last delivered sample times one count (from integer differences). The generated
  ``readings`` function (``readings_program``) gives every ideal reading in z's order, so the
  loops add the run's errors and quantise the counters without naming a sensor.
* ``MEASUREMENTS``: the scalar updates of the EKF (below).

An entry names the measurement (one name from SymPy to C to the layout), the sample group that
delivers it (``imu``, ``encoders``: a bit of the step's ``valid``), its model h(s, u) with the
measured value z and the variance r (a function of the filter's symbols, ``Context``), the
covariance block it updates (``pitch``, ``yaw``: ``derive.estimation.filters.EKF_BLOCKS``), the
noise settings r is made of, the full-scale range of its sample (a setting; None: no range)
and its innovation gate: the update is skipped when the normalised innovation squared
y^2 / S exceeds ``gate_<name>`` (chi-squared with one degree of freedom; 25 = five standard
deviations, a rejection every 1.7 million samples of a consistent filter).

The filter (``filters.ekf``) fuses the entries in registry order, each as a sequential scalar
update linearised at the prediction. Adding a measurement is one entry here (its model in
``derive.model.sensor_models`` if it is a new sensor).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import sympy as sp

from ..codegen.program import Arg, Out, Program
from ..functions import P, X
from ..model import symbols as s
from ..model.actuators import CURRENTS, VOLTAGES, R_a, algebraic_current
from ..model.sensor_models import MOUNT, PHI, XDOT, SensorModel
from .odometry import encoder_rates


@dataclass(frozen=True)
class Group:
    """A sample group: samples that arrive together (one bit of ``valid``)."""

    name: str
    bit: int  # the C mask bit SBTWR_SAMPLE_<NAME>
    flag: str  # the symbol of its entry of the CasADi step's valid vector
    doc: str
    motors: bool = False  # its measurements read the actuator inputs V and m


@dataclass(frozen=True)
class Plant:
    """What a plant-side reading may use: the sensor models and the motors' currents [A]."""

    sensors: SensorModel
    currents: tuple[sp.Symbol, ...]


@dataclass(frozen=True)
class Sample:
    """An entry of the measurement vector z (module docstring)."""

    name: str
    group: str
    entries: tuple[str, ...]  # the names of its components (symbols of z)
    unit: str
    full_scale: str | None  # the setting of its range check (None: no range)
    counter: bool  # z holds count increments x one count; the reading is the counted angle
    reading: Callable[[Plant], Sequence[sp.Expr]]  # ideal plant reading, one per entry
    doc: str

    @property
    def symbols(self) -> tuple[sp.Symbol, ...]:
        return tuple(sp.Symbol(e, real=True) for e in self.entries)

    @property
    def size(self) -> int:
        return len(self.entries)


#: The sample groups, in the order of ``valid``.
GROUPS: tuple[Group, ...] = (
    Group("imu", 1, "valid_imu", "the IMU's gyro and accel samples"),
    Group("encoders", 2, "valid_enc", "the encoder increments since the last delivered ones"),
    Group("current", 4, "valid_current", "the two motor currents", motors=True),
)

#: The entries of z, in order.
SAMPLES: tuple[Sample, ...] = (
    Sample("gyro", "imu", ("gyro_x", "gyro_y", "gyro_z"), "rad/s", "gyro_range", False,
           lambda pl: tuple(pl.sensors.imu_axes * pl.sensors.gyro),
           "gyro sample in the IMU's axes (the body's turned by the mount's pitch_offset; "
           "derive.model.sensor_models)"),
    Sample("accel", "imu", ("accel_x", "accel_y", "accel_z"), "m/s^2", "accel_range", False,
           lambda pl: tuple(pl.sensors.imu_axes * pl.sensors.accel),
           "specific force at the IMU's mount in the IMU's axes (derive.model.sensor_models)"),
    Sample("dphi", "encoders", ("dphi_r", "dphi_l"), "rad", None, True,
           lambda pl: tuple(pl.sensors.wheel),
           "encoder angle increments since the last delivered sample (the counted angle is "
           "the wheel's relative to the body)"),
    Sample("current", "current", ("current_r", "current_l"), "A", None, False,
           lambda pl: tuple(pl.currents),
           "the motors' currents (the plant's: states, or algebraic with L = 0)"),
)


def sample(name: str) -> Sample:
    """The entry of z by name."""
    return next(x for x in SAMPLES if x.name == name)


def group(name: str) -> Group:
    """The sample group by name."""
    return next(g for g in GROUPS if g.name == name)


#: The step's measurement vector and validity vector (CasADi; C: z and the bit mask).
Z = Arg("z", tuple(sym for x in SAMPLES for sym in x.symbols),
        "measurement vector [" + ", ".join(e for x in SAMPLES for e in x.entries) +
        "] (generated/estimators.json 'z')")
VALID = Arg("valid", tuple(sp.Symbol(g.flag, real=True) for g in GROUPS),
            "sample group delivered [" + ", ".join(g.name for g in GROUPS) +
            "] (1.0) or missing (0.0)")


def z_of(name: str) -> tuple[sp.Symbol, ...]:
    """The symbols of one entry of z."""
    return sample(name).symbols


def valid_of(name: str) -> sp.Symbol:
    """The valid flag of one group."""
    return VALID.symbols[[g.name for g in GROUPS].index(name)]


def z_layout() -> list[dict[str, object]]:
    """The layout of z (``generated/estimators.json`` 'z'): one row per sample entry."""
    out, k = [], 0
    for x in SAMPLES:
        out.append({"name": x.name, "index": k, "size": x.size, "entries": list(x.entries),
                    "group": x.group, "unit": x.unit, "full_scale": x.full_scale,
                    "counter": x.counter, "doc": x.doc})
        k += x.size
    return out


def groups_layout() -> list[dict[str, object]]:
    """The sample groups (``generated/estimators.json`` 'valid')."""
    return [{"name": g.name, "index": i, "bit": g.bit, "motors": g.motors, "doc": g.doc}
            for i, g in enumerate(GROUPS)]


CURRENT = Arg("i", CURRENTS, "the motors' currents [i_r, i_l] (A); 0 without motors")


def readings_program(sensors: SensorModel) -> Program:
    """``readings(x, xdot, p, mount, phi, i) -> reading[n_z]``: every entry's ideal plant
    reading in z's order (module docstring); derived from the registry."""
    def tidy(e: sp.Expr) -> sp.Expr:
        return sp.expand(sp.expand_trig(e))

    # the IMU's turn multiplies the expanded body-axis readings unexpanded (as ``sensors``
    # does): at pitch_offset = 0 the readings are the body-axis ones, bit for bit
    body = replace(sensors, gyro=sensors.gyro.applyfunc(tidy),
                   accel=sensors.accel.applyfunc(tidy))
    pl = Plant(body, CURRENTS)
    exprs = [e if x.group == "imu" else tidy(e) for x in SAMPLES for e in x.reading(pl)]
    return Program(
        "readings", (X, XDOT, P, MOUNT, PHI, CURRENT),
        (Out("reading", sp.Matrix(exprs),
             "ideal readings in the order of z [" + ", ".join(
                 e for x in SAMPLES for e in x.entries) + "]; a counter's entry is the "
             "angle it counts (rad)"),),
        doc="the ideal readings of the measurement registry, for the simulators",
        source="derive/estimation/measurements.py (readings_program)",
        title="ideal readings of the measurement vector")


@dataclass(frozen=True)
class Context:
    """What a measurement model may use: the sensor models, the settings (name -> symbol),
    the samples after the range check (name of a z entry -> its components) and the filter's
    own states (name -> symbol; the state x's entries by their names in
    ``derive.model.symbols``)."""

    sensors: SensorModel
    cfg: Mapping[str, sp.Symbol]
    z: Mapping[str, tuple[sp.Expr, ...]]
    filt: Mapping[str, sp.Symbol]

    def currents(self) -> tuple[sp.Expr, sp.Expr]:
        """The model's motor currents at the filter's state: ``algebraic_current`` of the
        applied voltages V and the wheel rates relative to the body (the derived encoders'
        rates, v +- b omega over R less omega_alpha), with the motor vector m. Its resistance
        is 1 where the current group is missing, so a step without motors (m = 0) stays
        finite (the update then has zero gain)."""
        safe = {R_a: sp.Piecewise((R_a, valid_of("current") > sp.Rational(1, 2)), (1, True))}
        rel = encoder_rates(self.sensors.wheel_rates_relative)
        return tuple(algebraic_current(V, w, safe) for V, w in zip(VOLTAGES, rel, strict=True))


@dataclass(frozen=True)
class Measurement:
    """One scalar measurement of the EKF (module docstring)."""

    name: str
    group: str  # "imu" | "encoders"
    block: str  # "pitch" | "yaw"
    noise: tuple[str, ...]  # the settings r is made of
    full_scale: str | None  # the setting of the sample's full-scale range
    gate: float  # default chi-squared threshold (1 degree of freedom)
    model: Callable[[Context], tuple[sp.Expr, sp.Expr, sp.Expr]]  # -> (z, h, r)

    @property
    def gate_setting(self) -> s.Gain:
        """The setting ``gate_<name>`` (a config entry of the EKF)."""
        return s.Gain(f"gate_{self.name}", sp.Symbol(f"cfg_gate_{self.name}", real=True),
                      self.gate, "1", s.DIMLESS,
                      f"innovation gate of {self.name}: chi-squared threshold (1 dof) of "
                      "y^2 / S above which the update is skipped",
                      True)


def _r_gyro(c: Context) -> sp.Expr:
    # white noise of density d sampled every dt: variance d^2 / dt
    return c.cfg["gyro_noise"] ** 2 / c.cfg["dt"]


def _gyro_y(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # gyro_y = omega_alpha + b_y (derive.model.sensor_models)
    return c.z["gyro"][1], c.sensors.gyro[1] + c.filt["b_y"], _r_gyro(c)


def _gyro_z(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # gyro_z = omega cos(alpha) + b_z (derive.model.sensor_models)
    return c.z["gyro"][2], c.sensors.gyro[2] + c.filt["b_z"], _r_gyro(c)


def _accel_x(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # the derived specific force at the mount, plus the forward accelerometer's bias; its
    # variance adds the model's error (vibration, unmodelled) to the white noise
    r = c.cfg["accel_noise"] ** 2 / c.cfg["dt"] + c.cfg["accel_model"] ** 2
    return c.z["accel"][0], c.sensors.accel[0] + c.filt["b_ax"], r


def _enc_m(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # the mean wheel-angle residual is in [0, 1 count) after the shift by the increments
    # (floor quantisation: mean half a count, variance count^2 / 12 per wheel, / 2 for the mean)
    q = c.cfg["enc_resolution"]
    return q / 2, c.filt["e_m"], q**2 / 24


def _enc_d(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # half the difference of the two residuals: mean 0, variance count^2 / 24
    q = c.cfg["enc_resolution"]
    return sp.Integer(0), c.filt["e_d"], q**2 / 24


def _cur_m(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # the mean of the two currents (informs v and omega_alpha); each sample's variance
    # noise^2, the mean's noise^2 / 2
    i_r, i_l = c.currents()
    z_r, z_l = c.z["current"]
    return (z_r + z_l) / 2, (i_r + i_l) / 2, c.cfg["current_noise"] ** 2 / 2


def _cur_d(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # half their difference (informs omega)
    i_r, i_l = c.currents()
    z_r, z_l = c.z["current"]
    return (z_r - z_l) / 2, (i_r - i_l) / 2, c.cfg["current_noise"] ** 2 / 2


#: The EKF's measurements, in the order of its sequential updates.
MEASUREMENTS: tuple[Measurement, ...] = (
    Measurement("gyro_y", "imu", "pitch", ("gyro_noise",), "gyro_range", 25.0, _gyro_y),
    Measurement("accel_x", "imu", "pitch", ("accel_noise", "accel_model"), "accel_range", 25.0,
                _accel_x),
    Measurement("gyro_z", "imu", "yaw", ("gyro_noise",), "gyro_range", 25.0, _gyro_z),
    Measurement("enc_m", "encoders", "pitch", ("enc_resolution",), None, 25.0, _enc_m),
    Measurement("enc_d", "encoders", "yaw", ("enc_resolution",), None, 25.0, _enc_d),
    Measurement("current_m", "current", "pitch", ("current_noise",), None, 25.0, _cur_m),
    Measurement("current_d", "current", "yaw", ("current_noise",), None, 25.0, _cur_d),
)

#: The gates' settings (config entries of the EKF, after ``derive.model.symbols.EKF_SETTINGS``).
GATE_SETTINGS: tuple[s.Gain, ...] = tuple(m.gate_setting for m in MEASUREMENTS)


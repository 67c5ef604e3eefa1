"""The EKF's measurements, one entry each (issue #18 item 7): the registry the filter's updates,
its settings and its layout follow.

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

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import sympy as sp

from ..model import symbols as s
from ..model.sensor_models import SensorModel


@dataclass(frozen=True)
class Context:
    """What a measurement model may use: the sensor models, the settings (name -> symbol),
    the samples after the range check (gyro, accel: 3 each; dphi: 2) and the filter's own
    states (name -> symbol; the state x's entries by their names in ``derive.model.symbols``)."""

    sensors: SensorModel
    cfg: Mapping[str, sp.Symbol]
    gyro: tuple[sp.Expr, ...]
    accel: tuple[sp.Expr, ...]
    filt: Mapping[str, sp.Symbol]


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
    return c.gyro[1], c.sensors.gyro[1] + c.filt["b_y"], _r_gyro(c)


def _gyro_z(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # gyro_z = omega cos(alpha) + b_z (derive.model.sensor_models)
    return c.gyro[2], c.sensors.gyro[2] + c.filt["b_z"], _r_gyro(c)


def _accel_x(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # the derived specific force at the mount, plus the forward accelerometer's bias; its
    # variance adds the model's error (vibration, unmodelled) to the white noise
    r = c.cfg["accel_noise"] ** 2 / c.cfg["dt"] + c.cfg["accel_model"] ** 2
    return c.accel[0], c.sensors.accel[0] + c.filt["b_ax"], r


def _enc_m(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # the mean wheel-angle residual is in [0, 1 count) after the shift by the increments
    # (floor quantisation: mean half a count, variance count^2 / 12 per wheel, / 2 for the mean)
    q = c.cfg["enc_resolution"]
    return q / 2, c.filt["e_m"], q**2 / 24


def _enc_d(c: Context) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    # half the difference of the two residuals: mean 0, variance count^2 / 24
    q = c.cfg["enc_resolution"]
    return sp.Integer(0), c.filt["e_d"], q**2 / 24


#: The EKF's measurements, in the order of its sequential updates.
MEASUREMENTS: tuple[Measurement, ...] = (
    Measurement("gyro_y", "imu", "pitch", ("gyro_noise",), "gyro_range", 25.0, _gyro_y),
    Measurement("accel_x", "imu", "pitch", ("accel_noise", "accel_model"), "accel_range", 25.0,
                _accel_x),
    Measurement("gyro_z", "imu", "yaw", ("gyro_noise",), "gyro_range", 25.0, _gyro_z),
    Measurement("enc_m", "encoders", "pitch", ("enc_resolution",), None, 25.0, _enc_m),
    Measurement("enc_d", "encoders", "yaw", ("enc_resolution",), None, 25.0, _enc_d),
)

#: The gates' settings (config entries of the EKF, after ``derive.model.symbols.EKF_SETTINGS``).
GATE_SETTINGS: tuple[s.Gain, ...] = tuple(m.gate_setting for m in MEASUREMENTS)

#: The sample groups (bits of ``valid``, in this order).
GROUPS: tuple[str, ...] = ("imu", "encoders")

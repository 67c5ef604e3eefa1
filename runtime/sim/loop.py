"""Closed-loop simulation: RK4 plant, sampled controller with zero-order hold.

The plant is the generated ``dynamics`` (form (2) of the derived model) integrated by fixed-step
RK4 with ``substeps`` steps per control period; the controller is evaluated once per period and
its torques held. The plant may differ from the controller's model: its own parameters (per
step, so a payload can change mid-run), an actuator limit per wheel, and viscous friction at
each wheel (torque -c times the wheel's spin rate relative to the body), which the controllers'
model does not have.

A measured loop (``Sensing``: a scenario's [sensors] and [estimator], ``runtime.sensing``)
closes the controller on an estimate instead: at each sampling instant t_k the generated
``sensors`` read the true state (the accelerometer with the state derivative under the torque in
effect just before t_k), the sensor errors of the run are added (bias, white noise, dropouts;
drawn once per run from the seed), the encoders truncate the wheel angles relative to the body
to counts; the generated estimator (``runtime.estimators``) fuses them with the torque applied
over the last period; the controller acts on its estimate, and its torque is applied ``delay``
seconds later (a whole number of plant steps; before that the previous torque holds). The plant
carries the absolute wheel angles phi as two more states, integrated from ``wheel_rates`` by the
same RK4. Fall and tracking are judged on the true state.

One control period is built as a CasADi expression graph (sensors + estimator + controller +
saturation + RK4), generated as flat C by CasADi and driven by a small C loop
(``csrc/closed_loop.c``) that writes each step's log in place; the library is compiled once per
(controller, SimConfig, estimator, delay) and cached by content hash (``runtime.cbuild``). (A
CasADi ``mapaccum`` over the run generates nested copies of the accumulated outputs and ran
about 2x slower.) When the robot falls (|alpha| > ``fall_angle``) or the state or torque stops
being finite, the step is flagged and the run stops there.

With ``SimConfig.output = "voltage"`` (a robot with DC motors) the controller's
torques go through the generated ``output_stage`` (the controller's motor model, the relative
wheel rates: the plant's exact ones, or in a measured loop those of the estimate, and the
supply) to motor voltages, applied (after the delay in a measured loop) and held, and the plant
is the generated ``dynamics_motors`` (currents as states, ``inductive``) or
``dynamics_motors_l0`` (inductance neglected) with the plant's own motors; the motor vectors and
the drive settings travel with the gains (``MotorDrive``), so one compiled loop serves every
motor set. With ``output = "torque"`` the torques are applied as they are (ideal torque
actuators, e.g. a current-controlled driver); the rotors' inertia is in p either way.
"""

from __future__ import annotations

import ctypes
import functools
import math
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..control.controllers import PERIOD_GAIN, Controller
from ..core import artifacts, cbuild, layout
from ..core.errors import InputError
from ..core.schema import Integer, Loc, Number
from ..estimation import estimators
from ..estimation.sensors import (
    DEFAULT_ESTIMATOR,
    ESTIMATOR_KINDS,
    SensorErrors,
    SensorSpec,
    draw_errors,
)

STATUS_COMPLETED, STATUS_FELL, STATUS_NONFINITE = "completed", "fell", "non-finite"
#: How the controller's torques reach the plant (``SimConfig.output``).
OUTPUTS = ("torque", "voltage")
#: The motor series of a voltage-output run (``SimResult.motor`` columns) and their units.
MOTOR_SERIES = (("V_r", "V"), ("V_l", "V"), ("duty_r", "1"), ("duty_l", "1"), ("i_r", "A"),
                ("i_l", "A"), ("tau_motor_r", "N m"), ("tau_motor_l", "N m"),
                ("saturated", "1"))
#: By default the adaptive parameters are logged every this many control periods.
THETA_EVERY = 10


class SimulationError(InputError):
    """Bad simulation input (names the bad value)."""


@dataclass(frozen=True)
class SimConfig:
    """Fixed settings of a closed loop (changing them compiles a new loop). The defaults here
    are the defaults of every scenario's [simulation] table."""

    dt: float = 1e-3  # control period [s]
    substeps: int = 1  # RK4 plant steps per control period
    torque_limit: float = 50.0  # actuator limit per wheel [N m]
    fall_angle: float = 1.0  # |alpha| beyond which the robot has fallen [rad]
    friction: float = 0.0  # viscous friction per wheel [N m s/rad] (not in the model)
    compiled: bool = True  # False: CasADi's virtual machine (no C compiler needed)
    output: str = "torque"  # "torque" (ideal actuators) or "voltage" (motors, MotorDrive)
    inductive: bool = False  # voltage output: the currents are states (plant inductance > 0)
    #: the plant rolls on wheel radii of its own, ``run(wheels=[R_right, R_left])``: the
    #: generated ``dynamics_wheels``, ``spin_rates_wheels`` (with motors
    #: ``dynamics_motors[_l0]_wheels``)
    wheels: bool = False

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
        _finite("motor drive", out)
        return out


def n_motor() -> int:
    """Length of the motor vector m (``generated/motors.json``)."""
    return len(artifacts.load_json("motors.json")["parameters"])


#: The range of the control period [s]: the controllers' discretised laws and the RK4 plant
#: step are checked from 0.1 ms to 20 ms (below, a run needs millions of steps per minute;
#: above, one RK4 step per period no longer resolves the tilt dynamics).
DT_RANGE = (1e-4, 2e-2)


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


@dataclass
class SimResult:
    """Time series of one run. Rows are time steps; t[k] is the time of x[k]."""

    t: np.ndarray  # (n+1,) [s]
    x: np.ndarray  # (n+1, n_state)
    u: np.ndarray  # (n, n_input) torques applied over [t_k, t_k+1) [N m]
    diag: np.ndarray  # (n, n_diag) controller diagnostics at t_k
    ref: np.ndarray  # (n+1, n_ref) reference at t_k
    theta: np.ndarray | None  # (m, n_theta) adaptive parameters at theta_t, if any
    status: str = STATUS_COMPLETED
    message: str = ""
    diag_names: tuple[str, ...] = field(default_factory=tuple)
    theta_every: int = 1
    xhat: np.ndarray | None = None  # (n, n_state) the estimate the controller used at t_k
    readings: np.ndarray | None = None  # (n, n_readings) [gyro, accel, counts] at t_k
    est: np.ndarray | None = None  # (m, n_est) estimator state at theta_t (est_names)
    est_names: tuple[str, ...] = field(default_factory=tuple)
    #: voltage output: (n, 9) per period, columns ``MOTOR_SERIES`` (voltages and duties over
    #: the period, currents and motor torques at its end, 1 where the output stage could not
    #: give the commanded torque); None for torque output
    motor: np.ndarray | None = None

    @property
    def fell(self) -> bool:
        return self.status != STATUS_COMPLETED

    @property
    def measured(self) -> bool:
        """The controller was closed on sampled sensors (``xhat`` is set)."""
        return self.xhat is not None

    @property
    def theta_t(self) -> np.ndarray:
        """Times of the rows of ``theta`` and ``est`` [s]."""
        dt = self.t[1] - self.t[0] if self.t.size > 1 else 0.0
        rows = [a.shape[0] for a in (self.theta, self.est) if a is not None]
        return np.arange(max(rows, default=0)) * self.theta_every * dt


def _rk4(dyn: ca.Function, x: ca.SX, u: ca.SX, p: ca.SX, h: float) -> ca.SX:
    k1 = dyn(x, u, p)
    k2 = dyn(x + h / 2 * k1, u, p)
    k3 = dyn(x + h / 2 * k2, u, p)
    k4 = dyn(x + h * k3, u, p)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _friction_torque(x: ca.SX, p: ca.SX, c: float, wheels: ca.SX | None = None) -> ca.SX:
    # Relative spin of each wheel: (v +- b omega)/R - omega_alpha (derive.mechanics); the right
    # wheel (+) first, as u. Unequal wheels: each on its own radius (derive.model.wheels).
    ps, xs = layout.parameters(), layout.state()
    R, b = p[ps.index("R")], p[ps.index("b")]
    R_r, R_l = (R, R) if wheels is None else (wheels[0], wheels[1])
    om_a, v, om = x[xs.index("omega_alpha")], x[xs.index("v")], x[xs.index("omega")]
    return -c * ca.vertcat((v + b * om) / R_r - om_a, (v - b * om) / R_l - om_a)


#: Entries of the plant's wheel radii [R_right, R_left] at the tail of a loop's gains
#: (``SimConfig.wheels``).
N_WHEELS = 2


def _plant_functions(cfg: SimConfig, wheels: ca.SX) -> tuple[Any, Any]:
    """(dynamics(x, u, p), spin_rates(x, p)) of the plant: the generated model's, or with
    ``cfg.wheels`` those of unequal wheels on the radii ``wheels`` (derive/model/wheels.py)."""
    if not cfg.wheels:
        return artifacts.function("dynamics"), artifacts.function("spin_rates")
    dyn_w, rates_w = (artifacts.function("dynamics_wheels"),
                      artifacts.function("spin_rates_wheels"))
    return (lambda x, u, p: dyn_w(x, u, p, wheels)), (lambda x, p: rates_w(x, p, wheels))


def _motor_functions(cfg: SimConfig, wheels: ca.SX | None) -> tuple[Any, Any, Any]:
    """(dynamics_motors(s, V, p, m), dynamics_motors_l0(s, V, p, m), wheel_rates(x, p)) of the
    plant: the generated ones, or with ``cfg.wheels`` those of unequal wheels; their relative
    rates are then the spin rates minus omega_alpha (derive/model/sensor_models.py: the
    encoders read phi - alpha)."""
    if not cfg.wheels:
        return tuple(artifacts.function(n) for n in
                     ("dynamics_motors", "dynamics_motors_l0", "wheel_rates"))
    dm, d0, spin = (artifacts.function(n) for n in
                    ("dynamics_motors_wheels", "dynamics_motors_l0_wheels",
                     "spin_rates_wheels"))
    nx, i_oa = len(layout.state()), layout.state().index("omega_alpha")
    return ((lambda s, V, p, m: dm(s, V, p, m, wheels)),
            (lambda s, V, p, m: d0(s, V, p, m, wheels)),
            (lambda x, p: spin(x[:nx], p, wheels) - x[i_oa]))


@dataclass(frozen=True)
class Sensing:
    """A measured loop: the sensors with their errors (``runtime.sensing.SensorSpec``), the
    estimator the controller is closed on ("ekf", "cf", or "ideal": the true state, sampled
    with the delay), and overrides of the estimator's settings by name."""

    spec: SensorSpec
    estimator: str = DEFAULT_ESTIMATOR
    overrides: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATOR_KINDS:
            raise SimulationError(f"estimator = {self.estimator!r}: one of "
                                  f"{', '.join(ESTIMATOR_KINDS)}")


@dataclass(frozen=True)
class Layout:
    """The rows a loop logs (the compiled and the SIL loop log the same).

    Per step: [x_next(n_state), alive, u(n_input), diag(n_diag), <measured: xhat(n_state),
    readings(n_readings)>, <voltage output: motor (``MOTOR_SERIES``)>, code]: x after the
    step, the torque applied over it (its mean when the delay splits the period; the command
    with voltage output), the controller's diagnostics and, in a measured loop, the
    estimate the controller used and the sensor readings it came from ([gyro, accel] with their
    errors, the encoder counts: the generated ``sensors``' outputs). Every ``slow_every`` steps:
    [est(n_est), theta(n_theta)]. Sizes are the generated layouts'.
    """

    n_diag: int
    n_theta: int
    measured: bool = False
    n_est: int = 0
    motors: bool = False  # voltage output: the motor series (MOTOR_SERIES) before the code

    @property
    def n_x(self) -> int:
        return len(layout.state())

    @property
    def n_u(self) -> int:
        return len(layout.inputs())

    @property
    def n_log(self) -> int:
        return self.columns()["code"].stop

    @property
    def n_slow(self) -> int:
        return self.n_est + self.n_theta

    def columns(self) -> dict[str, slice]:
        """Name -> columns of a log row."""
        nx, nu, nd = self.n_x, self.n_u, self.n_diag
        out: dict[str, slice] = {}
        k = 0
        parts = [("x", nx), ("alive", 1), ("u", nu), ("diag", nd)]
        if self.measured:
            g, a, w = reading_sizes()
            parts += [("xhat", nx), ("gyro", g), ("accel", a), ("counts", w)]
        if self.motors:
            parts.append(("motor", len(MOTOR_SERIES)))
        for name, size in [*parts, ("code", 1)]:
            out[name] = slice(k, k + size)
            k += size
        return out


def reading_sizes() -> tuple[int, int, int]:
    """Sizes of the generated ``sensors``' outputs (gyro, accel, wheel)."""
    fn = artifacts.function("sensors")
    return fn.size1_out(0), fn.size1_out(1), fn.size1_out(2)


@dataclass(frozen=True)
class LoopShape:
    """What a compiled loop is built for besides its controller and SimConfig: ``estimator``
    None for the unmeasured loop (the controller sees the true state at once), else the
    estimator kind of a measured loop, and the delay in plant steps (dt / substeps)."""

    estimator: str | None = None
    delay_steps: int = 0


def _finite_sx(vals: Sequence[ca.SX]) -> ca.SX:
    # A NaN fails every comparison, so "|v| < 1e300" is false for NaN and for inf.
    out = ca.SX(1)
    for v in vals:
        for k in range(v.numel()):
            out = ca.logic_and(out, ca.fabs(v[k]) < 1e300)
    return out


def build_step(controller: Controller, cfg: SimConfig) -> ca.Function:
    """One control period as an SX Function.

    (z[n_state + 1 + n_theta], ref[n_ref], p_plant[n_params], p_ctrl[n_params], gains) ->
    (z_next, log) with z = [x; alive; theta] and log = [u_applied(n_input); diag; ok(1)].
    Voltage output: z = [x; alive; currents (2, if inductive); theta], gains followed by
    ``MotorDrive.vector()``, log = [u (commanded); diag; motor (``MOTOR_SERIES``); ok].
    """
    if cfg.output == "voltage":
        return _build_motor_step(controller, cfg)
    nx, nu, npar = len(layout.state()), len(layout.inputs()), len(layout.parameters())
    nt = controller.n_theta
    z = ca.SX.sym("z", nx + 1 + nt)
    ref = ca.SX.sym("ref", len(layout.reference()))
    pp = ca.SX.sym("p_plant", npar)
    pc = ca.SX.sym("p_ctrl", npar)
    ng = len(controller.gain_names)
    g_all = ca.SX.sym("gains", ng + (N_WHEELS if cfg.wheels else 0))
    gains, wheels = (g_all[:ng], g_all[ng:]) if cfg.wheels else (g_all, None)
    dyn, _ = _plant_functions(cfg, wheels)
    x, alive, theta = z[:nx], z[nx], z[nx + 1:]
    u, theta_next, diag = controller.step_sx(x, ref, pc, gains, theta)
    u_act = ca.fmin(cfg.torque_limit, ca.fmax(-cfg.torque_limit, u))
    h = cfg.dt / cfg.substeps
    xn = x
    for _ in range(cfg.substeps):
        tau = (u_act + _friction_torque(xn, pp, cfg.friction, wheels) if cfg.friction
               else u_act)
        xn = _rk4(dyn, xn, tau, pp, h)
    # A NaN fails every comparison, so "|v| < 1e300" is false for NaN and for inf.
    finite = ca.SX(1)
    for k in range(nx):
        finite = ca.logic_and(finite, ca.fabs(xn[k]) < 1e300)
    for k in range(nu):
        finite = ca.logic_and(finite, ca.fabs(u[k]) < 1e300)
    standing = ca.fabs(xn[layout.state().index("alpha")]) < cfg.fall_angle
    ok = ca.logic_and(alive > 0.5, ca.logic_and(finite, standing))
    z_next = ca.if_else(ok, ca.vertcat(xn, 1, theta_next), ca.vertcat(x, 0, theta))
    # Status code per step: 1 ok, 0 already stopped, -1 fell, -2 non-finite.
    code = ca.if_else(alive < 0.5, 0, ca.if_else(ok, 1, ca.if_else(finite, -1, -2)))
    log = ca.vertcat(u_act, diag, code)
    return ca.Function("cl_step", [z, ref, pp, pc, g_all], [z_next, log])


def _status(x: ca.SX, alive: ca.SX, values: list[ca.SX], xn: ca.SX, cfg: SimConfig
            ) -> tuple[ca.SX, ca.SX]:
    """(ok, code): the step is kept if alive, every value finite and the robot standing. Code
    per step: 1 ok, 0 already stopped, -1 fell, -2 non-finite."""
    # A NaN fails every comparison, so "|v| < 1e300" is false for NaN and for inf.
    finite = ca.SX(1)
    for v in values:
        finite = ca.logic_and(finite, ca.fabs(v) < 1e300)
    standing = ca.fabs(xn[layout.state().index("alpha")]) < cfg.fall_angle
    ok = ca.logic_and(alive > 0.5, ca.logic_and(finite, standing))
    code = ca.if_else(alive < 0.5, 0, ca.if_else(ok, 1, ca.if_else(finite, -1, -2)))
    return ok, code


def _motor_friction(w: ca.SX, m: ca.SX) -> ca.SX:
    """Gearbox friction at the wheel (derive.actuators.friction), for the logged motor
    torque: c_v w + c_c tanh(w / omega_s)."""
    i = {str(r["name"]): int(r["index"]) for r in artifacts.load_json("motors.json")
         ["parameters"]}
    return m[i["viscous"]] * w + m[i["coulomb"]] * ca.tanh(w / m[i["coulomb_speed"]])


def _motor_log(u: ca.SX, V: ca.SX, duty: ca.SX, i_end: ca.SX, xn: ca.SX, pp: ca.SX, m_p: ca.SX,
               rates: Any,
               tau_exp: ca.SX) -> ca.SX:
    """The motor series of a period (``MOTOR_SERIES``): voltages and duties of the output
    stage, currents and motor torques at the period's end, saturated (the output stage's
    expected torque differs from the command)."""
    k_t = m_p[[str(r["name"]) for r in artifacts.load_json("motors.json")["parameters"]]
              .index("torque_constant")]
    ratio = pp[layout.parameters().index("gear_ratio")]
    tau_m = ratio * k_t * i_end - _motor_friction(rates(xn, pp), m_p)
    sat = ca.logic_or(ca.fabs(tau_exp[0] - u[0]) > 1e-9 * (1 + ca.fabs(u[0])),
                      ca.fabs(tau_exp[1] - u[1]) > 1e-9 * (1 + ca.fabs(u[1])))
    return ca.vertcat(V, duty, i_end, tau_m, sat)


def _build_motor_step(controller: Controller, cfg: SimConfig) -> ca.Function:
    """The voltage-output period (``build_step``): controller -> output_stage -> motor plant."""
    nx, nu, npar = len(layout.state()), len(layout.inputs()), len(layout.parameters())
    nm, nc, nt = n_motor(), (2 if cfg.inductive else 0), controller.n_theta
    ng = len(controller.gain_names)
    z = ca.SX.sym("z", nx + 1 + nc + nt)
    ref = ca.SX.sym("ref", len(layout.reference()))
    pp = ca.SX.sym("p_plant", npar)
    pc = ca.SX.sym("p_ctrl", npar)
    nw = N_WHEELS if cfg.wheels else 0
    g_all = ca.SX.sym("gains", ng + 2 * nm + 2 + nw)
    gains, m_p, m_c = g_all[:ng], g_all[ng:ng + nm], g_all[ng + nm:ng + 2 * nm]
    drive = g_all[ng + 2 * nm:ng + 2 * nm + 2]
    dyn, dyn0, rates = _motor_functions(cfg, g_all[ng + 2 * nm + 2:] if nw else None)
    x, alive, cur, theta = z[:nx], z[nx], z[nx + 1:nx + 1 + nc], z[nx + 1 + nc:]
    u, theta_next, diag = controller.step_sx(x, ref, pc, gains, theta)
    V, duty, _, tau_exp = artifacts.function("output_stage")(u, rates(x, pp), pc, m_c, drive)
    h = cfg.dt / cfg.substeps
    if cfg.inductive:
        def f(s: ca.SX) -> ca.SX:
            return dyn(s, V, pp, m_p)

        s = ca.vertcat(x, cur)
    else:
        def f(s: ca.SX) -> ca.SX:
            return dyn0(s, V, pp, m_p)[0]

        s = x
    for _ in range(cfg.substeps):
        k1 = f(s)
        k2 = f(s + h / 2 * k1)
        k3 = f(s + h / 2 * k2)
        k4 = f(s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    xn = s[:nx]
    curn = s[nx:] if cfg.inductive else dyn0(xn, V, pp, m_p)[1]
    k_t = m_p[[str(r["name"]) for r in artifacts.load_json("motors.json")["parameters"]]
              .index("torque_constant")]
    ratio = pp[layout.parameters().index("gear_ratio")]
    tau_m = ratio * k_t * curn - _motor_friction(rates(xn, pp), m_p)
    sat = ca.logic_or(ca.fabs(tau_exp[0] - u[0]) > 1e-9 * (1 + ca.fabs(u[0])),
                      ca.fabs(tau_exp[1] - u[1]) > 1e-9 * (1 + ca.fabs(u[1])))
    ok, code = _status(x, alive, [s[k] for k in range(s.numel())] + [u[k] for k in range(nu)],
                       xn, cfg)
    z_next = ca.if_else(ok, ca.vertcat(xn, 1, s[nx:], theta_next), ca.vertcat(x, 0, cur, theta))
    log = ca.vertcat(u, diag, V, duty, curn, tau_m, sat, code)
    return ca.Function("cl_step", [z, ref, pp, pc, g_all], [z_next, log])


_DRIVER = Path(__file__).resolve().parent / "csrc" / "closed_loop.c"


@dataclass(frozen=True)
class _Runner:
    """The compiled loop ``cl_run`` (ctypes) or, without a compiler, the step in CasADi's VM."""

    step: ca.Function
    cl_run: ctypes._CFuncPtr | None

    def __call__(self, z0: np.ndarray, ref: np.ndarray, pp: np.ndarray, pc: np.ndarray,
                 g: np.ndarray, theta_every: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """(X (n, n_state + 1), LOG (n, nlog), TH (n // theta_every, n_theta), steps taken)."""
        n = ref.shape[0]
        nz, nlog = self.step.size1_out(0), self.step.size1_out(1)
        nx1 = len(layout.state()) + 1
        nt = nz - nx1
        X = np.zeros((n, nx1))
        LOG = np.zeros((n, nlog))
        TH = np.zeros((n // theta_every if nt else 0, nt))
        if self.cl_run is not None:
            ptr = ctypes.POINTER(ctypes.c_double)

            def c(a: np.ndarray) -> ctypes._Pointer:
                return a.ctypes.data_as(ptr)

            done = self.cl_run(c(z0), c(ref), c(pp), pp.shape[-1] if pp.ndim == 2 else 0, c(pc),
                               pc.shape[-1] if pc.ndim == 2 else 0, c(g), n, theta_every, c(X),
                               c(LOG), c(TH) if TH.size else None)
            if done < 0:
                raise RuntimeError("closed loop could not allocate its work arrays")
            return X, LOG, TH, int(done)
        z = z0
        for k in range(n):
            zn, log = self.step(z, ref[k], pp[k] if pp.ndim == 2 else pp,
                                pc[k] if pc.ndim == 2 else pc, g)
            z = np.asarray(zn).ravel()
            X[k], LOG[k] = z[:nx1], np.asarray(log).ravel()
            if nt and (k + 1) % theta_every == 0:
                TH[(k + 1) // theta_every - 1] = z[nx1:]
            if LOG[k, -1] < 0.5:
                return X, LOG, TH, k + 1
        return X, LOG, TH, n


def driver_sources() -> dict[str, str]:
    """``csrc/closed_loop.c`` and the ``cl_config.h`` it includes (its sizes, from the
    generated layouts): file name -> C text, to compile beside a CasADi-generated ``cl_step``."""
    config = ("/* Written by runtime/simulate.py from generated/parameters.json. */\n"
              f"#define CL_N_X {len(layout.state())}\n"
              f"#define CL_N_REF {len(layout.reference())}\n")
    return {"closed_loop.c": _DRIVER.read_text(), "cl_config.h": config}


_warned_vm = False


@functools.cache
def compiled_runner(controller: Controller, cfg: SimConfig) -> _Runner:
    """The step generated as C by CasADi plus ``csrc/closed_loop.c``, compiled and cached.
    Without a C compiler, the step runs in CasADi's virtual machine (one warning on stderr)."""
    global _warned_vm
    step = build_step(controller, cfg)
    if not cfg.compiled:
        return _Runner(step, None)
    try:
        cbuild.host_compiler()
    except cbuild.CompileError as err:
        if not _warned_vm:
            print(f"sbtwr: warning: {err}; running the closed loop in CasADi's virtual "
                  "machine (slower)", file=sys.stderr)
            _warned_vm = True
        return _Runner(step, None)
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("cl_step.c", {"with_header": True})
        cg.add(step)
        cg.generate(tmp + "/")
        sources = {name: Path(tmp, name).read_text() for name in ("cl_step.c", "cl_step.h")}
    sources.update(driver_sources())
    lib = ctypes.CDLL(str(cbuild.build_shared(sources, "closed_loop")))
    fn = lib.cl_run
    dp = ctypes.POINTER(ctypes.c_double)
    ci = ctypes.c_int
    fn.argtypes = [dp, dp, dp, ci, dp, ci, dp, ci, ci, dp, dp, dp]
    fn.restype = ctypes.c_int
    return _Runner(step, fn)


def build_measured_step(controller: Controller, cfg: SimConfig, shape: LoopShape
                        ) -> ca.Function:
    """One control period of the measured loop as an SX Function: sampling, sensor errors,
    estimation, control, the delay, the plant.

    (z, ref[n_ref], p_plant[n_params], p_ctrl[n_params], gains, sens[ns], consts[nc]) ->
    (z_next, log, slow), log and slow as ``Layout``: z = [x; alive; phi; counts_last; torques
    (d + 2 of them); est; theta] (phi the absolute wheel angles, counts_last the encoder counts
    last delivered, the torques of the last d + 2 samples, d = delay // substeps), sens = the
    run's errors of one period (``runtime.sensing.SensorErrors``: gyro, accel, imu valid,
    encoders valid), consts = [mount, counts_per_rev, estimator config].
    """
    nx, nu, npar = len(layout.state()), len(layout.inputs()), len(layout.parameters())
    i_alpha = layout.state().index("alpha")
    nt = controller.n_theta
    ref = ca.SX.sym("ref", len(layout.reference()))
    pp = ca.SX.sym("p_plant", npar)
    pc = ca.SX.sym("p_ctrl", npar)
    voltage = cfg.output == "voltage"
    ng, nm = len(controller.gain_names), (n_motor() if voltage else 0)
    nc = 2 if cfg.inductive else 0
    nw = N_WHEELS if cfg.wheels else 0
    nd = 2 * nm + 2 if voltage else 0  # the motor drive's entries
    g_all = ca.SX.sym("gains", ng + nd + nw)
    gains, m_p, m_c, drive = (g_all[:ng], g_all[ng:ng + nm], g_all[ng + nm:ng + 2 * nm],
                              g_all[ng + 2 * nm:ng + nd])
    wheels = g_all[ng + nd:] if cfg.wheels else None
    dyn, rates = _plant_functions(cfg, wheels)
    dyn_m, dyn_m0, true_rates = _motor_functions(cfg, wheels) if voltage else (None,) * 3
    nq = nu + 2 if voltage else nu  # a queue entry: the torque [and the motor voltages]
    h = cfg.dt / cfg.substeps
    S = cfg.substeps

    def tau(x: ca.SX, u: ca.SX) -> ca.SX:
        return u + _friction_torque(x, pp, cfg.friction, wheels) if cfg.friction else u

    def plant(s: ca.SX, q: ca.SX) -> ca.SX:
        """Rate of [x; currents] under queue entry q (its torque, or its voltages)."""
        if not voltage:
            return dyn(s, tau(s, q), pp)
        if cfg.inductive:
            return dyn_m(s, q[nu:], pp, m_p)
        return dyn_m0(s, q[nu:], pp, m_p)[0]

    sensors = artifacts.function("sensors")
    n_g, n_a, n_w = reading_sizes()
    n_m = sensors.size1_in(3)  # the mount
    est_fn = None if shape.estimator == "ideal" else estimators.load(shape.estimator)
    ne = 0 if est_fn is None else est_fn.n_est
    nc_est = 0 if est_fn is None else len(est_fn.config_names)
    d, r = divmod(shape.delay_steps, S)
    L = d + 2
    sizes = [("x", nx), ("alive", 1), ("cur", nc), ("phi", n_w), ("counts_last", n_w),
             *((f"u{i}", nq) for i in range(L)), ("est", ne), ("theta", nt)]
    z = ca.SX.sym("z", sum(n for _, n in sizes))
    part, k0 = {}, 0
    for name, n in sizes:
        part[name] = z[k0:k0 + n]
        k0 += n
    sens = ca.SX.sym("sens", n_g + n_a + 2)
    consts = ca.SX.sym("consts", n_m + 1 + nc_est)
    x, alive, cur = part["x"], part["alive"], part["cur"]
    phi, counts_last = part["phi"], part["counts_last"]
    queue = [part[f"u{i}"] for i in range(L)]  # u_{k-L}, ..., u_{k-1}
    est, theta = part["est"], part["theta"]
    mount, cpr, est_cfg = consts[:n_m], consts[n_m], consts[n_m + 1:]
    count = 2 * math.pi / cpr

    # The samples at t_k: the torque in effect just before t_k is u_{k-d-1} = queue[1].
    xdot = plant(ca.vertcat(x, cur), queue[1])[:nx]
    gyro, accel, wheel = sensors(x, xdot, pp, mount, phi)
    gyro_m, accel_m = gyro + sens[:n_g], accel + sens[n_g:n_g + n_a]
    counts = ca.floor(wheel / count)  # truncation to counts
    valid = sens[n_g + n_a:]
    dphi = (counts - counts_last) * count
    counts_next = ca.if_else(valid[1] > 0.5, counts, counts_last)
    u_last = (r * queue[0][:nu] + (S - r) * queue[1][:nu]) / S  # mean torque, last period
    if est_fn is None:
        est_next, xhat = est, x
    else:
        est_next, xhat = est_fn.function(est, u_last, gyro_m, accel_m, dphi, valid, pc,
                                         est_cfg)
    u, theta_next, diag = controller.step_sx(xhat, ref, pc, gains, theta)
    if voltage:
        # the output stage from the estimate's wheel rates; the estimator is told the torque
        # it expects the motors to give
        V, duty, _, tau_exp = artifacts.function("output_stage")(
            u, artifacts.function("wheel_rates")(xhat, pc), pc, m_c, drive)
        u_act = ca.vertcat(tau_exp, V)
    else:
        u_act = ca.fmin(cfg.torque_limit, ca.fmax(-cfg.torque_limit, u))
    ext = [*queue, u_act]  # u_{k-L}, ..., u_k
    zn = ca.vertcat(x, cur, phi)
    for j in range(S):
        u_j = ext[1] if j < r else ext[2]  # u_{k-d-1} before the delay has passed, then u_{k-d}
        t_j = u_j if voltage else tau(zn[:nx], u_j)

        def rhs(zz: ca.SX, t_j: ca.SX = t_j) -> ca.SX:
            if voltage:
                return ca.vertcat(plant(zz[:nx + nc], t_j), rates(zz[:nx], pp))
            return ca.vertcat(dyn(zz[:nx], t_j, pp), rates(zz[:nx], pp))

        k1 = rhs(zn)
        k2 = rhs(zn + h / 2 * k1)
        k3 = rhs(zn + h / 2 * k2)
        k4 = rhs(zn + h * k3)
        zn = zn + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    xn, curn, phin = zn[:nx], zn[nx:nx + nc], zn[nx + nc:]
    if voltage:
        u_applied = u  # the command (the motors' torques are in the motor series)
        i_end = curn if cfg.inductive else dyn_m0(xn, ext[2][nu:], pp, m_p)[1]
        motor_log = _motor_log(u, V, duty, i_end, xn, pp, m_p, true_rates, tau_exp)
    else:
        u_applied = (r * ext[1] + (S - r) * ext[2]) / S
        motor_log = ca.SX(0, 1)
    finite = _finite_sx([zn, u, xhat])
    standing = ca.fabs(xn[i_alpha]) < cfg.fall_angle
    ok = ca.logic_and(alive > 0.5, ca.logic_and(finite, standing))
    moved = ca.vertcat(xn, 1, curn, phin, counts_next, *ext[1:], est_next, theta_next)
    z_next = ca.if_else(ok, moved, ca.vertcat(x, 0, z[nx + 1:]))
    code = ca.if_else(alive < 0.5, 0, ca.if_else(ok, 1, ca.if_else(finite, -1, -2)))
    log = ca.vertcat(ca.if_else(ok, xn, x), ca.if_else(ok, 1, 0), u_applied, diag, xhat,
                     gyro_m, accel_m, counts, motor_log, code)
    # one elimination over the whole period: the inlined functions share subexpressions (the
    # sampled xdot and the first RK4 stage, the estimator's and the controller's trigonometry)
    outs = ca.cse([z_next, log, ca.vertcat(est_next, theta_next)])
    return ca.Function("ml_step", [z, ref, pp, pc, g_all, sens, consts], outs)


_MEASURED_DRIVER = Path(__file__).resolve().parent / "csrc" / "measured_loop.c"


@dataclass(frozen=True)
class _MeasuredRunner:
    """The compiled measured loop ``ml_run`` (ctypes) or, without a compiler, its step in
    CasADi's VM."""

    step: ca.Function
    ml_run: ctypes._CFuncPtr | None

    def __call__(self, z0: np.ndarray, ref: np.ndarray, pp: np.ndarray, pc: np.ndarray,
                 g: np.ndarray, sens: np.ndarray, consts: np.ndarray, slow_every: int
                 ) -> tuple[np.ndarray, np.ndarray, int]:
        """(LOG (n, n_log), SLOW (n // slow_every, n_slow), steps taken)."""
        n = ref.shape[0]
        nlog, nslow = self.step.size1_out(1), self.step.size1_out(2)
        LOG = np.empty((n, nlog))  # the loop writes every row up to the steps it took
        SLOW = np.empty((n // slow_every if nslow else 0, nslow))
        if self.ml_run is not None:
            ptr = ctypes.POINTER(ctypes.c_double)

            def c(a: np.ndarray) -> Any:
                return a.ctypes.data_as(ptr) if a.size else None

            done = self.ml_run(c(z0), c(ref), c(pp), pp.shape[-1] if pp.ndim == 2 else 0,
                               c(pc), pc.shape[-1] if pc.ndim == 2 else 0, c(g), c(sens),
                               sens.shape[1], c(consts), n, slow_every, c(LOG),
                               c(SLOW) if SLOW.size else None)
            if done < 0:
                raise RuntimeError("closed loop could not allocate its work arrays")
            return LOG, SLOW, int(done)
        z = z0
        for k in range(n):
            zn, log, slow = self.step(z, ref[k], pp[k] if pp.ndim == 2 else pp,
                                      pc[k] if pc.ndim == 2 else pc, g, sens[k], consts)
            z = np.asarray(zn).ravel()
            LOG[k] = np.asarray(log).ravel()
            if nslow and (k + 1) % slow_every == 0:
                SLOW[(k + 1) // slow_every - 1] = np.asarray(slow).ravel()
            if LOG[k, -1] < 0.5:
                return LOG, SLOW, k + 1
        return LOG, SLOW, n


def measured_driver_sources() -> dict[str, str]:
    """``csrc/measured_loop.c`` and its ``ml_config.h`` (sizes from the generated layouts)."""
    config = ("/* Written by runtime/simulate.py from generated/controllers.json. */\n"
              f"#define ML_N_REF {len(layout.reference())}\n")
    return {"measured_loop.c": _MEASURED_DRIVER.read_text(), "ml_config.h": config}


@functools.cache
def compiled_measured_runner(controller: Controller, cfg: SimConfig, shape: LoopShape
                             ) -> _MeasuredRunner:
    """The measured step generated as C by CasADi plus ``csrc/measured_loop.c``, compiled and
    cached (in CasADi's VM without a C compiler, as ``compiled_runner``)."""
    step = build_measured_step(controller, cfg, shape)
    if not cfg.compiled:
        return _MeasuredRunner(step, None)
    try:
        cbuild.host_compiler()
    except cbuild.CompileError:
        compiled_runner(controller, cfg)  # warns once
        return _MeasuredRunner(step, None)
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("ml_step.c", {"with_header": True})
        cg.add(step)
        cg.generate(tmp + "/")
        sources = {name: Path(tmp, name).read_text() for name in ("ml_step.c", "ml_step.h")}
    sources.update(measured_driver_sources())
    lib = ctypes.CDLL(str(cbuild.build_shared(sources, "measured_loop")))
    fn = lib.ml_run
    dp = ctypes.POINTER(ctypes.c_double)
    ci = ctypes.c_int
    fn.argtypes = [dp, dp, dp, ci, dp, ci, dp, dp, ci, dp, ci, ci, dp, dp]
    fn.restype = ctypes.c_int
    return _MeasuredRunner(step, fn)


def delay_steps(spec: SensorSpec, cfg: SimConfig) -> int:
    """The sensor delay in plant steps h = dt / substeps; SimulationError if it is not a whole
    number of them."""
    h = cfg.dt / cfg.substeps
    steps = spec.delay / h
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
        raise SimulationError(f"delay = {spec.delay!r} s must be a multiple of the plant step "
                              f"dt / substeps = {h:g} s")
    return round(steps)


def measured_start(x0: np.ndarray, spec: SensorSpec, delay_queue: int,
                   est0: np.ndarray, n_cur: int = 0, voltage: bool = False) -> np.ndarray:
    """The measured loop's state after x0: [x0; 1; currents = 0 (n_cur); phi = 0; counts at
    t_0; zero torques (and, voltage output, zero voltages); est0] (theta is appended by the
    caller)."""
    n_w = reading_sizes()[2]
    cpr = spec.encoders.counts_per_rev
    wheel0 = -x0[layout.state().index("alpha")] * np.ones(n_w)  # phi - alpha with phi = 0
    counts0 = np.floor(wheel0 / (2 * math.pi / cpr))
    nq = len(layout.inputs()) + (2 if voltage else 0)
    return np.concatenate([x0, [1.0], np.zeros(n_cur), np.zeros(n_w), counts0,
                           np.zeros(nq * delay_queue), est0])


class ClosedLoop:
    """A compiled closed loop for one controller and one ``SimConfig``; measured (sensors,
    delay, estimator) when given a ``Sensing``."""

    def __init__(self, controller: Controller, cfg: SimConfig | None = None,
                 sensing: Sensing | None = None) -> None:
        self.controller = controller
        self.cfg = cfg or SimConfig()
        self.cfg.validate()
        self.sensing = sensing
        self.shape = LoopShape()
        self.estimator = None
        if sensing is not None:
            self.shape = LoopShape(sensing.estimator, delay_steps(sensing.spec, self.cfg))
            if sensing.estimator != "ideal":
                self.estimator = estimators.load(sensing.estimator)
        self.layout = Layout(len(controller.diag_names), controller.n_theta,
                             sensing is not None,
                             0 if self.estimator is None else self.estimator.n_est,
                             motors=self.cfg.output == "voltage")
        if sensing is None:
            self.runner = compiled_runner(controller, self.cfg)
        else:
            self.measured_runner = compiled_measured_runner(controller, self.cfg, self.shape)

    def estimator_config(self) -> np.ndarray:
        """The estimator's settings for this loop (the sensor spec, dt, the overrides)."""
        if self.estimator is None or self.sensing is None:
            return np.zeros(0)
        return self.estimator.config(self.sensing.spec, self.cfg.dt,
                                     dict(self.sensing.overrides))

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
        "voltage"``; the currents start at 0). wheels: the plant's wheel radii [R_right,
        R_left] (m), required with ``SimConfig.wheels`` and only then. Sizes are those of
        ``generated/parameters.json``, ``controllers.json`` and ``motors.json``.
        """
        ctl = self.controller
        args = check_run_args(ctl.name, ctl.gain_names, ctl.n_theta, x0, ref, p_plant,
                              p_ctrl, gains, theta0, theta_every, self.cfg.dt)
        refs = np.ascontiguousarray(args.ref[:-1])
        voltage = self.cfg.output == "voltage"
        if voltage != (drive is not None):
            raise SimulationError("a MotorDrive is required with output = 'voltage' and "
                                  "only then")
        nc = 2 if self.cfg.inductive else 0
        g = np.concatenate([args.gains, drive.vector()]) if drive is not None else args.gains
        if self.cfg.wheels != (wheels is not None):
            raise SimulationError("wheels [R_right, R_left] are required with SimConfig.wheels "
                                  "and only then")
        if wheels is not None:
            w = _vector("wheels", np.asarray(wheels, dtype=float), N_WHEELS)
            if np.any(w <= 0):
                raise SimulationError(f"wheels = {w.tolist()!r}: radii must be > 0 m")
            g = np.concatenate([g, w])
        if self.sensing is None:
            z0 = np.concatenate([args.x0, [1.0], np.zeros(nc), args.theta0])
            X, LOG, TH, done = self.runner(z0, refs, args.pp, args.pc, g, theta_every)
            return assemble_result(self.cfg, args, np.hstack([X[:done], LOG[:done]]),
                                   TH[:, nc:], self.layout, ctl.diag_names)
        spec = self.sensing.spec
        xh0 = args.x0 if xhat0 is None else _vector("xhat0", xhat0, len(layout.state()))
        cfg_vec = self.estimator_config()
        est0 = np.zeros(0) if self.estimator is None else self.estimator.init(xh0, cfg_vec)
        d = self.shape.delay_steps // self.cfg.substeps
        z0 = np.concatenate([measured_start(args.x0, spec, d + 2, est0, nc, voltage),
                             args.theta0])
        errs = errors if errors is not None else draw_errors(spec, args.n, self.cfg.dt)
        sens = errs.rows()
        if sens.shape[0] != args.n:
            raise SimulationError(f"errors must have {args.n} rows; got {sens.shape[0]}")
        consts = np.concatenate([spec.imu.mount, [spec.encoders.counts_per_rev], cfg_vec])
        LOG, SLOW, done = self.measured_runner(z0, refs, args.pp, args.pc, g, sens,
                                               consts, theta_every)
        return assemble_result(self.cfg, args, LOG[:done], SLOW, self.layout, ctl.diag_names,
                               est0=est0, est_names=() if self.estimator is None
                               else self.estimator.est_names)


@dataclass(frozen=True)
class RunArgs:
    """Validated arguments of a run (shared by ClosedLoop and runtime.sil.SilLoop)."""

    x0: np.ndarray  # (n_state,)
    ref: np.ndarray  # (n+1, n_ref)
    pp: np.ndarray  # (n_params,) or (n, n_params), C-contiguous
    pc: np.ndarray  # (n_params,) or (n, n_params), C-contiguous
    gains: np.ndarray
    theta0: np.ndarray  # (n_theta,), empty if not adaptive
    theta_every: int

    @property
    def n(self) -> int:
        return self.ref.shape[0] - 1


def check_run_args(name: str, gain_names: Sequence[str], n_theta: int, x0: np.ndarray,
                   ref: np.ndarray, p_plant: np.ndarray, p_ctrl: np.ndarray, gains: np.ndarray,
                   theta0: np.ndarray | None, theta_every: int,
                   dt: float | None = None) -> RunArgs:
    """Shapes and finiteness of a run's inputs, and (given ``dt``, the control period [s])
    that an adaptive controller's ``PERIOD_GAIN`` equals it; SimulationError names the bad
    one."""
    nx, nr = len(layout.state()), len(layout.reference())
    x0 = _vector("x0", x0, nx)
    ref = np.asarray(ref, dtype=float)
    if ref.ndim != 2 or ref.shape[1] != nr or ref.shape[0] < 2:
        raise SimulationError(f"ref must have shape (n+1, {nr}), n >= 1; got {ref.shape}")
    _finite("ref", ref)
    n = ref.shape[0] - 1
    pp = _schedule("p_plant", p_plant, n)
    pc = _schedule("p_ctrl", p_ctrl, n)
    g = _vector("gains", gains, len(gain_names))
    if dt is not None and PERIOD_GAIN in gain_names:
        g_dt = float(g[list(gain_names).index(PERIOD_GAIN)])
        if not math.isclose(g_dt, dt, rel_tol=1e-12):
            raise SimulationError(
                f"gains: {PERIOD_GAIN} = {g_dt!r}: {name}'s update laws are discretised at the "
                f"control period, SimConfig.dt = {dt!r} s; they must be equal "
                f"(Controller.gains(dt=...) sets it)")
    if not isinstance(theta_every, int) or theta_every < 1:
        raise SimulationError(f"theta_every = {theta_every!r} must be a positive integer")
    if n_theta:
        if theta0 is None:
            raise SimulationError(f"{name} is adaptive: theta0 ({n_theta},) is required")
        th0 = _vector("theta0", theta0, n_theta)
    else:
        th0 = np.zeros(0)
    return RunArgs(x0, ref, pp, pc, g, th0, theta_every)


def assemble_result(cfg: SimConfig, args: RunArgs, LOG: np.ndarray, SLOW: np.ndarray,
                    lay: Layout, diag_names: tuple[str, ...], *,
                    est0: np.ndarray | None = None, est_names: tuple[str, ...] = ()
                    ) -> SimResult:
    """A SimResult from a loop's logs (``Layout``): LOG (done, n_log), SLOW (done //
    theta_every, n_slow); stops at the first bad code."""
    cols = lay.columns()
    codes = LOG[:, -1]
    bad = np.flatnonzero(codes < 0.5)
    m = codes.size if bad.size == 0 else int(bad[0])
    status, message = STATUS_COMPLETED, ""
    if bad.size:
        status = STATUS_FELL if codes[m] == -1 else STATUS_NONFINITE
        t_stop = (m + 1) * cfg.dt
        message = (f"robot fell (|alpha| > {cfg.fall_angle} rad) at t = {t_stop:.3f} s"
                   if status == STATUS_FELL else
                   f"state or torque became non-finite at t = {t_stop:.3f} s")
    rows = m // args.theta_every
    ne = lay.n_est
    slow = SLOW[:rows]
    theta = (np.vstack([args.theta0, slow[:, ne:]]) if args.theta0.size else None)
    est = None
    if ne and est0 is not None:
        est = np.vstack([est0, slow[:, :ne]])
    readings = None
    if lay.measured:
        # gyro, accel, counts are adjacent columns: a view, no copy
        readings = LOG[:m, cols["gyro"].start:cols["counts"].stop]
    return SimResult(
        t=np.arange(m + 1) * cfg.dt,
        x=np.vstack([args.x0, LOG[:m, cols["x"]]]),
        u=LOG[:m, cols["u"]],
        diag=LOG[:m, cols["diag"]],
        ref=args.ref[:m + 1],
        theta=theta,
        status=status,
        message=message,
        diag_names=diag_names,
        theta_every=args.theta_every,
        xhat=LOG[:m, cols["xhat"]] if lay.measured else None,
        readings=readings,
        est=est,
        est_names=est_names,
        motor=LOG[:m, cols["motor"]] if lay.motors else None,
    )


def _schedule(name: str, val: np.ndarray, n: int) -> np.ndarray:
    """(n_params,) constant, or (n, n_params) one row per period; C-contiguous."""
    npar = len(layout.parameters())
    arr = np.asarray(val, dtype=float)
    if arr.ndim == 2 and arr.shape[0] == n and np.all(arr == arr[0]):
        arr = arr[0]
    if arr.shape not in ((npar,), (n, npar)):
        raise SimulationError(f"{name} must have shape ({npar},) or ({n}, {npar}); "
                              f"got {arr.shape}")
    _finite(name, arr)
    return np.ascontiguousarray(arr)


def _vector(name: str, val: np.ndarray, n: int) -> np.ndarray:
    arr = np.asarray(val, dtype=float).ravel()
    if arr.shape != (n,):
        raise SimulationError(f"{name} must have {n} entries; got shape {np.shape(val)}")
    _finite(name, arr)
    return arr


def _finite(name: str, arr: np.ndarray) -> None:
    if not np.all(np.isfinite(arr)):
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise SimulationError(f"{name} has a non-finite entry {float(arr[idx])!r} at {idx}")

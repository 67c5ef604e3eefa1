"""Closed-loop simulation: RK4 plant, sampled controller with zero-order hold.

The plant is the generated ``dynamics`` (form (2) of the derived model) integrated by fixed-step
RK4 with ``substeps`` steps per control period; the controller is evaluated once per period and
its torques held. The plant may differ from the controller's model: its own parameters (per
step, so a payload can change mid-run), an actuator limit per wheel, and viscous friction at
each wheel (torque -c times the wheel's spin rate relative to the body), which the controllers'
model does not have.

One control period is built as a CasADi expression graph (controller + saturation + RK4),
generated as flat C by CasADi and driven by a small C loop (``csrc/closed_loop.c``) that writes
each step's outputs in place; the library is compiled once and cached by content hash
(``runtime.cbuild``). (A CasADi ``mapaccum`` over the run generates nested copies of the
accumulated outputs and ran about 2x slower.) When the robot falls (|alpha| > ``fall_angle``)
or the state or torque stops being finite, the step is flagged and the run stops there.

With ``SimConfig.output = "voltage"`` (a robot with DC motors, issue #11) the controller's
torques go through the generated ``output_stage`` (the controller's motor model, the measured
relative wheel rates, the supply) to motor voltages held over the period, and the plant is the
generated ``dynamics_motors`` (currents as states, ``inductive``) or ``dynamics_motors_l0``
(inductance neglected) with the plant's own motors; the motor vectors and the drive settings
travel with the gains (``MotorDrive``), so one compiled loop serves every motor set. With
``output = "torque"`` the torques are applied as they are (ideal torque actuators, e.g. a
current-controlled driver); the rotors' inertia is in p either way.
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

import casadi as ca
import numpy as np

from . import artifacts, cbuild, layout
from .controllers import PERIOD_GAIN, Controller
from .errors import InputError
from .schema import Integer, Loc, Number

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
    #: voltage output: (n, 9) per period, columns ``MOTOR_SERIES`` (voltages and duties held
    #: over the period, currents and motor torques at its end, 1 where the output stage could
    #: not give the commanded torque); None for torque output
    motor: np.ndarray | None = None

    @property
    def fell(self) -> bool:
        return self.status != STATUS_COMPLETED

    @property
    def theta_t(self) -> np.ndarray:
        """Times of the rows of ``theta`` [s]."""
        dt = self.t[1] - self.t[0] if self.t.size > 1 else 0.0
        n = 0 if self.theta is None else self.theta.shape[0]
        return np.arange(n) * self.theta_every * dt


def _rk4(dyn: ca.Function, x: ca.SX, u: ca.SX, p: ca.SX, h: float) -> ca.SX:
    k1 = dyn(x, u, p)
    k2 = dyn(x + h / 2 * k1, u, p)
    k3 = dyn(x + h / 2 * k2, u, p)
    k4 = dyn(x + h * k3, u, p)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _friction_torque(x: ca.SX, p: ca.SX, c: float) -> ca.SX:
    # Relative spin of each wheel: (v +- b omega)/R - omega_alpha (derive.mechanics); the right
    # wheel (+) first, as u.
    ps, xs = layout.parameters(), layout.state()
    R, b = p[ps.index("R")], p[ps.index("b")]
    om_a, v, om = x[xs.index("omega_alpha")], x[xs.index("v")], x[xs.index("omega")]
    return -c * ca.vertcat((v + b * om) / R - om_a, (v - b * om) / R - om_a)


def build_step(controller: Controller, cfg: SimConfig) -> ca.Function:
    """One control period as an SX Function.

    (z[n_state + 1 + n_theta], ref[n_ref], p_plant[n_params], p_ctrl[n_params], gains) ->
    (z_next, log) with z = [x; alive; theta] and log = [u_applied(n_input); diag; ok(1)].
    Voltage output: z = [x; alive; currents (2, if inductive); theta], gains followed by
    ``MotorDrive.vector()``, log = [u (commanded); diag; motor (``MOTOR_SERIES``); ok].
    """
    if cfg.output == "voltage":
        return _build_motor_step(controller, cfg)
    dyn = artifacts.function("dynamics")
    nx, nu, npar = len(layout.state()), len(layout.inputs()), len(layout.parameters())
    nt = controller.n_theta
    z = ca.SX.sym("z", nx + 1 + nt)
    ref = ca.SX.sym("ref", len(layout.reference()))
    pp = ca.SX.sym("p_plant", npar)
    pc = ca.SX.sym("p_ctrl", npar)
    gains = ca.SX.sym("gains", len(controller.gain_names))
    x, alive, theta = z[:nx], z[nx], z[nx + 1:]
    u, theta_next, diag = controller.step_sx(x, ref, pc, gains, theta)
    u_act = ca.fmin(cfg.torque_limit, ca.fmax(-cfg.torque_limit, u))
    h = cfg.dt / cfg.substeps
    xn = x
    for _ in range(cfg.substeps):
        tau = u_act + _friction_torque(xn, pp, cfg.friction) if cfg.friction else u_act
        xn = _rk4(dyn, xn, tau, pp, h)
    ok, code = _status(x, alive, [xn[k] for k in range(nx)] + [u[k] for k in range(nu)], xn, cfg)
    z_next = ca.if_else(ok, ca.vertcat(xn, 1, theta_next), ca.vertcat(x, 0, theta))
    log = ca.vertcat(u_act, diag, code)
    return ca.Function("cl_step", [z, ref, pp, pc, gains], [z_next, log])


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


def _build_motor_step(controller: Controller, cfg: SimConfig) -> ca.Function:
    """The voltage-output period (``build_step``): controller -> output_stage -> motor plant."""
    nx, nu, npar = len(layout.state()), len(layout.inputs()), len(layout.parameters())
    nm, nc, nt = n_motor(), (2 if cfg.inductive else 0), controller.n_theta
    ng = len(controller.gain_names)
    z = ca.SX.sym("z", nx + 1 + nc + nt)
    ref = ca.SX.sym("ref", len(layout.reference()))
    pp = ca.SX.sym("p_plant", npar)
    pc = ca.SX.sym("p_ctrl", npar)
    g_all = ca.SX.sym("gains", ng + 2 * nm + 2)
    gains, m_p, m_c = g_all[:ng], g_all[ng:ng + nm], g_all[ng + nm:ng + 2 * nm]
    drive = g_all[ng + 2 * nm:]
    x, alive, cur, theta = z[:nx], z[nx], z[nx + 1:nx + 1 + nc], z[nx + 1 + nc:]
    u, theta_next, diag = controller.step_sx(x, ref, pc, gains, theta)
    rates = artifacts.function("wheel_rates")
    V, duty, _, tau_exp = artifacts.function("output_stage")(u, rates(x, pp), pc, m_c, drive)
    h = cfg.dt / cfg.substeps
    if cfg.inductive:
        dyn = artifacts.function("dynamics_motors")

        def f(s: ca.SX) -> ca.SX:
            return dyn(s, V, pp, m_p)

        s = ca.vertcat(x, cur)
    else:
        dyn0 = artifacts.function("dynamics_motors_l0")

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
    curn = s[nx:] if cfg.inductive else artifacts.function("dynamics_motors_l0")(
        xn, V, pp, m_p)[1]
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


class ClosedLoop:
    """A compiled closed loop for one controller and one ``SimConfig``."""

    def __init__(self, controller: Controller, cfg: SimConfig | None = None) -> None:
        self.controller = controller
        self.cfg = cfg or SimConfig()
        self.cfg.validate()
        self.runner = compiled_runner(controller, self.cfg)

    def run(
        self,
        x0: np.ndarray,
        ref: np.ndarray,
        p_plant: np.ndarray,
        p_ctrl: np.ndarray,
        gains: np.ndarray,
        theta0: np.ndarray | None = None,
        theta_every: int = THETA_EVERY,
        drive: MotorDrive | None = None,
    ) -> SimResult:
        """Simulate len(ref) - 1 control periods.

        x0 (n_state,); ref (n+1, n_ref) sampled at k dt; p_plant and p_ctrl (n_params,) or
        (n, n_params), one row per period (a payload change mid-run; a controller told the
        truth); gains as the controller's layout (an adaptive controller's ``dt`` gain must be
        the control period); theta0 the initial adaptive state (required if the controller is
        adaptive), logged every ``theta_every`` periods (SimResult.theta_t gives the times);
        drive: the motors (required with ``output = "voltage"``; the currents start at 0).
        Sizes are those of ``generated/parameters.json``, ``controllers.json`` and
        ``motors.json``.
        """
        ctl = self.controller
        args = check_run_args(ctl.name, ctl.gain_names, ctl.n_theta, x0, ref, p_plant,
                              p_ctrl, gains, theta0, theta_every, self.cfg.dt)
        voltage = self.cfg.output == "voltage"
        if voltage != (drive is not None):
            raise SimulationError("a MotorDrive is required with output = 'voltage' and "
                                  "only then")
        nc = 2 if self.cfg.inductive else 0
        g = np.concatenate([args.gains, drive.vector()]) if drive is not None else args.gains
        z0 = np.concatenate([args.x0, [1.0], np.zeros(nc), args.theta0])
        X, LOG, TH, done = self.runner(z0, np.ascontiguousarray(args.ref[:-1]), args.pp,
                                       args.pc, g, theta_every)
        return assemble_result(self.cfg, args, X[:done].T, LOG[:done].T, TH[:, nc:],
                               ctl.diag_names)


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


def assemble_result(cfg: SimConfig, args: RunArgs, X: np.ndarray, LOG: np.ndarray,
                    TH: np.ndarray, diag_names: tuple[str, ...]) -> SimResult:
    """A SimResult from a loop's outputs: X (n_state + 1, done) = [x; alive], LOG (n_input +
    n_diag + 1, done) = [u; diag; code], TH (done // theta_every, n_theta); stops at the first
    bad code."""
    codes = LOG[-1]
    bad = np.flatnonzero(codes < 0.5)
    m = codes.size if bad.size == 0 else int(bad[0])
    status, message = STATUS_COMPLETED, ""
    if bad.size:
        status = STATUS_FELL if codes[m] == -1 else STATUS_NONFINITE
        t_stop = (m + 1) * cfg.dt
        message = (f"robot fell (|alpha| > {cfg.fall_angle} rad) at t = {t_stop:.3f} s"
                   if status == STATUS_FELL else
                   f"state or torque became non-finite at t = {t_stop:.3f} s")
    nd, nx, nu = len(diag_names), len(layout.state()), len(layout.inputs())
    motor = (LOG[nu + nd:nu + nd + len(MOTOR_SERIES), :m].T if cfg.output == "voltage"
             else None)
    return SimResult(
        t=np.arange(m + 1) * cfg.dt,
        x=np.vstack([args.x0, X[:nx, :m].T]),
        u=LOG[:nu, :m].T,
        diag=LOG[nu:nu + nd, :m].T,
        ref=args.ref[:m + 1],
        theta=np.vstack([args.theta0, TH[: m // args.theta_every]]) if args.theta0.size
        else None,
        status=status,
        message=message,
        diag_names=diag_names,
        theta_every=args.theta_every,
        motor=motor,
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

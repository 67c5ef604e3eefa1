"""One control period of the closed loop as a CasADi expression graph (``build_step``), with
the loop's optional stages: sensors (sampling, sensor errors, encoder counts), estimator,
delay, and the output stage of the motors.

Here, once each: the RK4 step (``rk4``), the status check (``status``), the plant's rate under
a held input (``plant_rate``), the motor series (``motor_log``) and the layout of the loop's
state z (``z_parts``); the encoder count is ``sbtwr.estimation.sensors.count_resolution``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import casadi as ca

from ..control.controllers import Controller
from ..core import artifacts, layout
from ..estimation import estimators, measurement
from ..estimation.sensors import count_resolution
from . import track_stage
from .config import LoopShape, SimConfig, n_motor
from .result import CODE_FELL, CODE_NONFINITE


def sens_columns(faults: bool = False) -> dict[str, slice]:
    """The columns of a measured loop's per-period input row (``SensorErrors.rows()``): the
    additive errors of z's non-counter entries and each sample group's valid flag
    (``sbtwr.estimation.measurement.error_columns``, from the generated layout); with
    ``faults`` (``LoopShape.faults``) then the fault flags of the period
    (``sbtwr.sim.faults.host_errors``): hold (per component of z: its sample repeats the last
    one, a counter's its count stays; a stuck sample group), overrun (the output misses its
    slot), reset (held in reset), boot (the first period after a reset)."""
    out = dict(measurement.error_columns())
    k = measurement.n_errors()
    if faults:
        for name, size in (("hold", measurement.n_z()), ("overrun", 1), ("reset", 1),
                           ("boot", 1)):
            out[name] = slice(k, k + size)
            k += size
    return out


def rk4(f: Callable[[ca.SX], ca.SX], s: ca.SX, h: float) -> ca.SX:
    """One classical Runge-Kutta step of ds/dt = f(s) over h [s] (the loop's only
    integrator; the input is held over the step)."""
    k1 = f(s)
    k2 = f(s + h / 2 * k1)
    k3 = f(s + h / 2 * k2)
    k4 = f(s + h * k3)
    return s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def status(alive: ca.SX, values: Sequence[ca.SX], alpha_next: ca.SX, fall_angle: float
           ) -> tuple[ca.SX, ca.SX, ca.SX]:
    """(ok, code, finite): the step is kept if alive, every entry of ``values`` finite and the
    robot standing (|alpha| < fall_angle after the step). Code per step: 1 ok, 0 already
    stopped, -1 fell, -2 non-finite."""
    # A NaN fails every comparison, so "|v| < 1e300" is false for NaN and for inf.
    finite = ca.SX(1)
    for v in values:
        for k in range(v.numel()):
            finite = ca.logic_and(finite, ca.fabs(v[k]) < 1e300)
    standing = ca.fabs(alpha_next) < fall_angle
    ok = ca.logic_and(alive > 0.5, ca.logic_and(finite, standing))
    code = ca.if_else(alive < 0.5, 0, ca.if_else(ok, 1, ca.if_else(finite, CODE_FELL,
                                                                   CODE_NONFINITE)))
    return ok, code, finite


def friction_torque(x: ca.SX, p: ca.SX, c: float, wheels: ca.SX | None = None) -> ca.SX:
    """Viscous wheel friction -c w [N m], w the relative spin of each wheel (v +- b omega)/R -
    omega_alpha (derived: derive.model's wheel kinematics; unequal wheels: each on its own
    radius, derive/model/wheels.py); the right wheel (+) first, as u."""
    ps, xs = layout.parameters(), layout.state()
    R, b = p[ps.index("R")], p[ps.index("b")]
    R_r, R_l = (R, R) if wheels is None else (wheels[0], wheels[1])
    om_a, v, om = x[xs.index("omega_alpha")], x[xs.index("v")], x[xs.index("omega")]
    return -c * ca.vertcat((v + b * om) / R_r - om_a, (v - b * om) / R_l - om_a)


def true_wheel_rates(x: ca.SX, pp: ca.SX, wheels: ca.SX | None) -> ca.SX:
    """The plant's wheel rates relative to the body: the generated ``wheel_rates``, or with
    unequal wheels the spin rates minus omega_alpha (derive/model/sensor_models.py: the
    encoders read phi - alpha)."""
    if wheels is None:
        return artifacts.function("wheel_rates")(x, pp)
    nx = len(layout.state())
    return (artifacts.function("spin_rates_wheels")(x[:nx], pp, wheels)
            - x[layout.state().index("omega_alpha")])


def _plant_fn(name: str, wheels: ca.SX | None) -> Callable[..., ca.SX]:
    """The generated plant function ``name``, or its unequal-wheels twin ``<name>_wheels``
    with the radii as its last argument."""
    if wheels is None:
        return artifacts.function(name)
    fn = artifacts.function(f"{name}_wheels")
    return lambda *args: fn(*args, wheels)


def _motor_index(name: str) -> int:
    return [str(r["name"]) for r in artifacts.load_json("motors.json")["parameters"]].index(name)


def motor_friction(w: ca.SX, m: ca.SX) -> ca.SX:
    """Gearbox friction at the wheel (derived: derive.actuators.friction), for the logged
    motor torque: c_v w + c_c tanh(w / omega_s)."""
    c_v, c_c, w_s = (m[_motor_index(n)] for n in ("viscous", "coulomb", "coulomb_speed"))
    return c_v * w + c_c * ca.tanh(w / w_s)


def motor_log(u: ca.SX, V: ca.SX, duty: ca.SX, i_end: ca.SX, xn: ca.SX, pp: ca.SX, m_p: ca.SX,
              tau_exp: ca.SX, wheels: ca.SX | None = None) -> ca.SX:
    """The motor series of a period (``MOTOR_SERIES``): voltages and duties of the output
    stage, currents and motor torques at the period's end, saturated (the output stage's
    expected torque differs from the command)."""
    k_t = m_p[_motor_index("torque_constant")]
    # the wheel-side gear factor |N| (derived: derive.model.actuators.N_e; signs at the wheel)
    ratio = ca.fabs(pp[layout.parameters().index("gear_ratio")])
    tau_m = ratio * k_t * i_end - motor_friction(true_wheel_rates(xn, pp, wheels), m_p)
    sat = ca.logic_or(ca.fabs(tau_exp[0] - u[0]) > 1e-9 * (1 + ca.fabs(u[0])),
                      ca.fabs(tau_exp[1] - u[1]) > 1e-9 * (1 + ca.fabs(u[1])))
    return ca.vertcat(V, duty, i_end, tau_m, sat)


def n_voltage() -> int:
    """Motor voltages the output stage gives (``generated/motors.json``, output_stage)."""
    return artifacts.function("output_stage").size1_out(0)


def z_parts(controller: Controller, cfg: SimConfig, shape: LoopShape) -> list[tuple[str, int]]:
    """The layout of the loop's state z, (name, size) in order; the one definition.

    [x; alive; cur (the motor currents, inductive motors only); <measured: phi (absolute wheel
    angles), counts_last (the encoder counts last delivered), u0 .. u{d+1} (the queue entries
    of the last d + 2 periods: the torque [and the motor voltages], d = delay // substeps)>;
    est (the estimator's state); theta (the adaptive parameters); <track stage: track
    (``track_stage``)>; <measured with faults: z_last (z's non-counter samples of the last
    period, what a stuck group repeats),
    boot_age (periods since the last boot, at most d + 2), theta0 (what a boot restarts theta
    from)>].
    """
    nx, nu = len(layout.state()), len(layout.inputs())
    parts = [("x", nx), ("alive", 1), ("cur", cfg.n_current)]
    n_est = 0
    if shape.measured:
        n_w = artifacts.function("spin_rates").size1_out(0)
        nq = nu + (n_voltage() if cfg.voltage else 0)
        d = shape.delay_steps // cfg.substeps
        parts += [("phi", n_w), ("counts_last", measurement.n_counts()),
                  *((f"u{i}", nq) for i in range(d + 2))]
        if shape.estimator != "ideal":
            n_est = estimators.load(shape.estimator).n_est
    parts += [("est", n_est), ("theta", controller.n_theta)]
    parts += [("track", track_stage.n_z())] if shape.track else []
    if shape.measured and shape.faults:
        n_held = sum(e.size for e in _sampled_entries())
        parts += [("z_last", n_held), ("boot_age", 1), ("theta0", controller.n_theta)]
    return parts


@dataclass
class _Period:
    """The symbols of one period: the step's inputs and z split by ``z_parts``."""

    z: ca.SX
    ref: ca.SX
    pp: ca.SX
    pc: ca.SX
    g_all: ca.SX
    sens: ca.SX
    consts: ca.SX
    part: dict[str, ca.SX]
    gains: ca.SX
    m_p: ca.SX
    m_c: ca.SX
    drive: ca.SX
    wheels: ca.SX | None  # the plant's radii (``SimConfig.wheels``), else None

    @property
    def inputs(self) -> list[ca.SX]:
        return [self.z, self.ref, self.pp, self.pc, self.g_all, self.sens, self.consts]

    def queue(self, n: int) -> list[ca.SX]:
        """The delay queue u_{k-n}, ..., u_{k-1}."""
        return [self.part[f"u{i}"] for i in range(n)]


def _symbols(controller: Controller, cfg: SimConfig, shape: LoopShape) -> _Period:
    parts = z_parts(controller, cfg, shape)
    npar = len(layout.parameters())
    ng, nm = len(controller.gain_names), (n_motor() if cfg.voltage else 0)
    nd = 2 * nm + len(drive_names()) if cfg.voltage else 0  # the motor drive's entries
    g_all = ca.SX.sym("gains", ng + nd + cfg.n_wheels)
    n_sens = n_consts = 0
    if shape.measured:
        n_sens = list(sens_columns(shape.faults).values())[-1].stop
        est = None if shape.estimator == "ideal" else estimators.load(shape.estimator)
        n_consts = _n_mount() + 1 + (0 if est is None else len(est.config_names))
        n_consts += track_stage.n_consts() if shape.track else 0
    z = ca.SX.sym("z", sum(n for _, n in parts))
    part, k0 = {}, 0
    for name, n in parts:
        part[name] = z[k0:k0 + n]
        k0 += n
    n_sens += len(layout.inputs()) if shape.dither else 0  # the dither after the errors
    return _Period(z, ca.SX.sym("ref", len(layout.reference())), ca.SX.sym("p_plant", npar),
                   ca.SX.sym("p_ctrl", npar), g_all, ca.SX.sym("sens", n_sens),
                   ca.SX.sym("consts", n_consts), part, g_all[:ng], g_all[ng:ng + nm],
                   g_all[ng + nm:ng + 2 * nm], g_all[ng + 2 * nm:ng + nd],
                   g_all[ng + nd:] if cfg.wheels else None)


def drive_names() -> list[str]:
    return [str(r["name"]) for r in artifacts.load_json("motors.json")["drive"]]


def _n_mount() -> int:
    return artifacts.function("sensors").size1_in(3)


def held_input(cfg: SimConfig, pp: ca.SX, s: ca.SX, q: ca.SX, wheels: ca.SX | None = None
               ) -> ca.SX:
    """What the plant holds over one RK4 step from state s under queue entry q: the torque
    (with the wheel friction at s), or the motor voltages (q's tail)."""
    nu = len(layout.inputs())
    if cfg.voltage:
        return q[nu:]
    return q + friction_torque(s, pp, cfg.friction, wheels) if cfg.friction else q


def plant_rate(cfg: SimConfig, pp: ca.SX, m_p: ca.SX, s: ca.SX, held: ca.SX,
               wheels: ca.SX | None = None) -> ca.SX:
    """d[x; cur]/dt under the held input: the generated ``dynamics`` (torque output),
    ``dynamics_motors`` (inductive motors) or ``dynamics_motors_l0``; with the plant's own
    ``wheels`` their unequal-wheels twins (derive/model/wheels.py)."""
    if not cfg.voltage:
        return _plant_fn("dynamics", wheels)(s, held, pp)
    if cfg.inductive:
        return _plant_fn("dynamics_motors", wheels)(s, held, pp, m_p)
    return _plant_fn("dynamics_motors_l0", wheels)(s, held, pp, m_p)[0]


@dataclass
class _Samples:
    """What the sensors deliver at t_k (after their errors): the stage a fault injector or a
    sensor-log writer plugs into, between the sensors and the estimator."""

    z: ca.SX  # the measurement vector (the generated layout, ``sbtwr.estimation.measurement``)
    readings: ca.SX  # what the log keeps: z with each counter's counts for its increments
    valid: ca.SX  # one flag per sample group
    counts: ca.SX  # every counter's counts, in z's order
    counts_next: ca.SX  # the counts last delivered after this period

    def entry(self, name: str) -> ca.SX:
        """One entry of z by name."""
        return self.z[measurement.entry(name).slice]

    @property
    def sampled(self) -> ca.SX:
        """z's non-counter entries (what a stuck group repeats: z's ``z_last``)."""
        return ca.vertcat(*(self.z[e.slice] for e in _sampled_entries()))

    @property
    def accel(self) -> ca.SX:
        return self.entry("accel")


def _sampled_entries() -> list[measurement.ZEntry]:
    """z's non-counter entries (the fault model holds their last samples; a counter holds
    its last delivered counts)."""
    return [e for e in measurement.z_entries() if not e.counter]


def _sample(io: _Period, cfg: SimConfig, shape: LoopShape) -> _Samples:
    """The sensors at t_k, generically over the registry's z: the generated ``readings``
    (the accelerometer with the state derivative under the entry in effect just before t_k,
    u_{k-d-1} = queue[1]; the motor currents at t_k), the run's errors added to every
    non-counter entry, the counters truncated to counts and their increments since the last
    delivered counts times one count; with faults the stuck groups (``_faulted``)."""
    nx = len(layout.state())
    cols = sens_columns(shape.faults)
    x, cur, phi = io.part["x"], io.part["cur"], io.part["phi"]
    q1 = io.queue(2)[1]
    s = ca.vertcat(x, cur)
    xdot = plant_rate(cfg, io.pp, io.m_p, s, held_input(cfg, io.pp, s, q1, io.wheels),
                      io.wheels)[:nx]
    mount, cpr = io.consts[:_n_mount()], io.consts[_n_mount()]
    reading = artifacts.function("readings")(x, xdot, io.pp, mount, phi,
                                             sample_currents(cfg, io.pp, io.m_p, s, q1,
                                                             io.wheels))
    count = count_resolution(cpr)
    valid = ca.vertcat(*(io.sens[cols[f"valid_{g.name}"]] for g in measurement.groups()))
    gidx = {g.name: g.index for g in measurement.groups()}
    # per entry: the reading with its error, or a counter's counts (truncation)
    raw = {e.name: ca.floor(reading[e.slice] / count) if e.counter
           else reading[e.slice] + io.sens[cols[e.name]] for e in measurement.z_entries()}
    counts_last = io.part["counts_last"]
    if shape.faults:
        counts_last = _faulted(io, cols, raw, counts_last)
    z, logged, counts, counts_next, k = [], [], [], [], 0
    for e in measurement.z_entries():
        v = raw[e.name]
        logged.append(v)
        if not e.counter:
            z.append(v)
            continue
        last = counts_last[k:k + e.size]
        z.append((v - last) * count)
        counts.append(v)
        counts_next.append(ca.if_else(valid[gidx[e.group]] > 0.5, v, last))
        k += e.size
    return _Samples(ca.vertcat(*z), ca.vertcat(*logged), valid, ca.vertcat(*counts),
                    ca.vertcat(*counts_next))


def _faulted(io: _Period, cols: dict[str, slice], raw: dict[str, ca.SX], counts_last: ca.SX
             ) -> ca.SX:
    """The faults' changes of the samples (``raw`` in place), generically over z: a held
    component of a sample repeats the last period's sample (``z_last``), of a counter its
    last delivered count; returns the counts the increments start from (a boot starts them
    from the counts it reads)."""
    hold, last = io.sens[cols["hold"]], {"z": io.part["z_last"], "c": counts_last}
    at = {"z": 0, "c": 0}
    for e in measurement.z_entries():
        src = "c" if e.counter else "z"
        k, v = at[src], raw[e.name]
        raw[e.name] = ca.vertcat(*(ca.if_else(hold[e.slice.start + i] > 0.5,
                                              last[src][k + i], v[i]) for i in range(e.size)))
        at[src] += e.size
    counts = ca.vertcat(*(raw[e.name] for e in measurement.counters()))
    return ca.if_else(io.sens[cols["boot"]] > 0.5, counts, counts_last)


def sample_currents(cfg: SimConfig, pp: ca.SX, m_p: ca.SX, s: ca.SX, q: ca.SX,
                    wheels: ca.SX | None = None) -> ca.SX:
    """The plant's motor currents [A] (2,) at the sampling instant, from s = [x; cur] under
    queue entry q: the states (inductive motors), the algebraic ones of
    ``dynamics_motors_l0`` (zero inductance), zeros without motors."""
    if not cfg.voltage:
        return ca.SX.zeros(n_voltage())
    nx = len(layout.state())
    if cfg.inductive:
        return s[nx:]
    return _plant_fn("dynamics_motors_l0", wheels)(s[:nx], q[len(layout.inputs()):], pp,
                                                   m_p)[1]


def _est_config(io: _Period, shape: LoopShape) -> ca.SX:
    """The estimator's settings in consts (after the mount and the counts per revolution;
    the track stage's constants follow them)."""
    assert shape.estimator is not None and shape.estimator != "ideal"
    k0 = _n_mount() + 1
    return io.consts[k0:k0 + len(estimators.load(shape.estimator).config_names)]


def _booted(io: _Period, shape: LoopShape, smp: _Samples) -> _Period:
    """The period's parts after a boot (the first period after a watchdog reset, as the
    firmware: docs/firmware.md): the estimator restarted at the accelerometer's tilt
    atan2(-a_x, a_z) (at rest a = g [-sin alpha, 0, cos alpha], derive.model's sensors) with
    every other state zero, theta at theta0, the torque history emptied (boot_age 0)."""
    boot = io.sens[sens_columns(True)["boot"]] > 0.5
    part = dict(io.part)
    if shape.estimator != "ideal":
        x0 = [ca.SX(0)] * len(layout.state())
        x0[layout.state().index("alpha")] = ca.atan2(-smp.accel[0], smp.accel[2])
        est0 = estimators.load(shape.estimator).init_function(ca.vertcat(*x0),
                                                              _est_config(io, shape))
        part["est"] = ca.if_else(boot, est0, part["est"])
    part["theta"] = ca.if_else(boot, part["theta0"], part["theta"])
    part["boot_age"] = ca.if_else(boot, 0, part["boot_age"])
    return replace(io, part=part)


def _estimate(io: _Period, cfg: SimConfig, shape: LoopShape, smp: _Samples
              ) -> tuple[ca.SX, ca.SX]:
    """(est_next, xhat): the estimator fuses z with the mean torque of the last period (and
    with motors the voltages in effect at t_k and the controller's motor model); "ideal"
    gives the true state."""
    nu, S = len(layout.inputs()), cfg.substeps
    r = shape.delay_steps % S
    q = io.queue(2)
    if shape.estimator == "ideal":
        return io.part["est"], io.part["x"]
    q0, q1 = q
    if shape.faults:  # after a boot the firmware's history holds only what followed
        L, age = shape.delay_steps // S + 2, io.part["boot_age"]
        q0, q1 = ca.if_else(age >= L, q0, 0), ca.if_else(age >= L - 1, q1, 0)
    u_last = (r * q0[:nu] + (S - r) * q1[:nu]) / S  # mean torque, last period
    V = q1[nu:] if cfg.voltage else ca.SX.zeros(n_voltage())
    m = io.m_c if cfg.voltage else ca.SX.zeros(n_motor())
    est_cfg = _est_config(io, shape)
    return estimators.load(shape.estimator).function(
        io.part["est"], u_last, V, m, smp.z, smp.valid, io.pc, est_cfg)


def _track(io: _Period, cfg: SimConfig, shape: LoopShape, smp: _Samples
           ) -> tuple[ca.SX, ca.SX]:
    """(z's track part after the period, the consts with the estimator's odometry from the
    track stage) (``sbtwr.sim.track_stage``)."""
    assert shape.estimator is not None
    est = estimators.load(shape.estimator)
    k0 = _n_mount() + 1
    k1 = k0 + len(est.config_names)
    est_cfg = io.consts[k0:k1]
    alpha = io.part["est"][est.index("alpha")]  # the estimate at the period's start
    gyro_z = smp.entry("gyro")[2]  # the gyro's body z (the sensors' layout: x, y, z)
    part, est_cfg = track_stage.stage(io.part["track"], io.consts[k1:], est_cfg,
                                      est.config_names, io.pc, gyro_z, smp.entry("dphi"), smp.valid,
                                      alpha, cfg.dt)
    return part, ca.vertcat(io.consts[:k0], est_cfg, io.consts[k1:])


def _output(io: _Period, cfg: SimConfig, shape: LoopShape, u: ca.SX, xhat: ca.SX
            ) -> tuple[ca.SX, tuple[ca.SX, ...]]:
    """(q, motor outputs): the queue entry of this period (the torque clipped to
    ``torque_limit``; voltage output: [expected torque; voltages] of the output stage, which
    sees the plant's exact wheel rates, or in a measured loop those of the estimate) and
    (V, duty, tau_expected) with voltage output."""
    if not cfg.voltage:
        return ca.fmin(cfg.torque_limit, ca.fmax(-cfg.torque_limit, u)), ()
    w = (artifacts.function("wheel_rates")(xhat, io.pc) if shape.measured
         else true_wheel_rates(io.part["x"], io.pp, io.wheels))
    V, duty, _, tau_exp = artifacts.function("output_stage")(u, w, io.pc, io.m_c, io.drive)
    return ca.vertcat(tau_exp, V), (V, duty, tau_exp)


def _integrate(io: _Period, cfg: SimConfig, shape: LoopShape, before: ca.SX, after: ca.SX
               ) -> ca.SX:
    """[x; cur; <measured: phi>] after ``substeps`` RK4 steps, holding the queue entry
    ``before`` (u_{k-d-1}) for the first delay_steps % substeps of them, then ``after``
    (u_{k-d}); without a delay stage both are this period's."""
    nx, nc = len(layout.state()), cfg.n_current
    r = shape.delay_steps % cfg.substeps
    rates = _plant_fn("spin_rates", io.wheels)
    zn = ca.vertcat(io.part["x"], io.part["cur"], *([io.part["phi"]] if shape.measured else []))
    for j in range(cfg.substeps):
        held = held_input(cfg, io.pp, zn[:nx], before if j < r else after, io.wheels)

        def rhs(zz: ca.SX, held: ca.SX = held) -> ca.SX:
            dx = plant_rate(cfg, io.pp, io.m_p, zz[:nx + nc], held, io.wheels)
            return ca.vertcat(dx, rates(zz[:nx], io.pp)) if shape.measured else dx

        zn = rk4(rhs, zn, cfg.h)
    return zn


class _FaultedPeriod:
    """What a period's fault flags change after the controller (as the firmware,
    docs/firmware.md): in reset nothing runs (zero actuation, command, estimate and logs; the
    estimator's and the controller's states kept for the boot to replace); in an overrun the
    output misses its slot (the queue repeats its newest entry: the actuators keep the last
    output and the estimator is told so)."""

    def __init__(self, io: _Period, io_in: _Period, shape: LoopShape, d: int, smp: _Samples,
                 q: ca.SX, motor: tuple[ca.SX, ...]) -> None:
        cols = sens_columns(True)
        self.io, self.io_in, self.smp, self.L = io, io_in, smp, d + 2
        self.reset = io.sens[cols["reset"]] > 0.5
        late = io.sens[cols["overrun"]] > 0.5
        newest = io.part[f"u{d + 1}"]
        nu = len(layout.inputs())
        self.q = ca.if_else(self.reset, 0, ca.if_else(late, newest, q))
        self.motor = motor
        if motor:  # (V, duty, tau_expected): the expected torque is the held one when late
            V, duty, tau_e = motor
            self.motor = (ca.if_else(self.reset, 0, V), ca.if_else(self.reset, 0, duty),
                          ca.if_else(self.reset, 0, ca.if_else(late, newest[:nu], tau_e)))
        self.counts_next = ca.if_else(self.reset, io.part["counts_last"], smp.counts_next)

    def held(self, u: ca.SX, diag: ca.SX, est_next: ca.SX, theta_next: ca.SX
             ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """(u, diag, est_next, theta_next) with the reset's: zero outputs, states kept."""
        rs, part = self.reset, self.io.part
        return (ca.if_else(rs, 0, u), ca.if_else(rs, 0, diag) if diag.numel() else diag,
                ca.if_else(rs, part["est"], est_next) if est_next.numel() else est_next,
                ca.if_else(rs, part["theta"], theta_next) if theta_next.numel() else theta_next)

    def z_tail(self) -> list[ca.SX]:
        """z's fault parts after the period: z_last, boot_age, theta0."""
        age = ca.fmin(self.io_in.part["boot_age"] + 1, self.L)
        return [self.smp.sampled, age, self.io.part["theta0"]]


def build_step(controller: Controller, cfg: SimConfig, shape: LoopShape | None = None
               ) -> ca.Function:
    """One control period as an SX Function ``loop_step``.

    (z (``z_parts``), ref[n_ref], p_plant[n_params], p_ctrl[n_params], gains, sens, consts) ->
    (z_next, log, slow), log and slow as ``sbtwr.sim.result.Layout``. gains: the
    controller's, then with voltage output ``MotorDrive.vector()``; sens (measured loop only):
    the run's errors of one period (``SensorErrors.rows()``), then with ``shape.dither`` the
    period's torque dither (n_input) [N m], added to the controller's output (so logged in u
    and, with voltage output, in the voltages); consts (measured only): [mount,
    counts_per_rev, estimator config].
    """
    shape = shape or LoopShape()
    io = _symbols(controller, cfg, shape)
    nx, nu, nc = len(layout.state()), len(layout.inputs()), cfg.n_current
    x, alive = io.part["x"], io.part["alive"]
    smp = _sample(io, cfg, shape) if shape.measured else None
    faulted = smp is not None and shape.faults
    io_in = _booted(io, shape, smp) if faulted else io
    track_next: list[ca.SX] = []
    if shape.track and smp:  # the estimator runs on the track stage's odometry
        part_next, consts = _track(io_in, cfg, shape, smp)
        track_next, io_in = [part_next], replace(io_in, consts=consts)
    est_next, xhat = _estimate(io_in, cfg, shape, smp) if smp else (io.part["est"], x)
    u, theta_next, diag = controller.step_sx(xhat, io.ref, io.pc, io.gains,
                                             io_in.part["theta"])
    if shape.dither:  # the torque dither stage: added to the controller's output torques
        u = u + io.sens[io.sens.shape[0] - len(layout.inputs()):]
    q, motor = _output(io, cfg, shape, u, xhat)
    d = shape.delay_steps // cfg.substeps
    fs = _FaultedPeriod(io, io_in, shape, d, smp, q, motor) if faulted else None
    if fs is not None:
        q, motor = fs.q, fs.motor
        u, diag, est_next, theta_next = fs.held(u, diag, est_next, theta_next)
    # the delay queue u_{k-d-2}, ..., u_k: the plant gets u_{k-d-1} (``before``) until the delay
    # has passed within this period, then u_{k-d} (``after``)
    ext = [*io.queue(d + 2), q] if smp else [q, q, q]
    before, after = ext[1], ext[2]
    zn = _integrate(io, cfg, shape, before, after)
    xn, curn, phin = zn[:nx], zn[nx:nx + nc], zn[nx + nc:]
    S, r = cfg.substeps, shape.delay_steps % cfg.substeps
    if cfg.voltage:
        u_applied = u  # the command (the motors' torques are in the motor series)
        i_end = curn if cfg.inductive else _plant_fn("dynamics_motors_l0", io.wheels)(
            xn, after[nu:], io.pp, io.m_p)[1]
        mlog = motor_log(u, motor[0], motor[1], i_end, xn, io.pp, io.m_p, motor[2], io.wheels)
    else:
        u_applied = (r * before + (S - r) * after) / S if smp else q
        mlog = ca.SX(0, 1)
    ok, code, _ = status(alive, [zn, u, *([xhat] if smp else [])], xn[layout.state()
                                                                      .index("alpha")],
                         cfg.fall_angle)
    counts_next = fs.counts_next if fs is not None else smp.counts_next if smp else None
    sensing = [phin, counts_next, *ext[1:]] if smp else []
    moved = ca.vertcat(xn, 1, curn, *sensing, est_next, theta_next, *track_next,
                       *([] if fs is None else fs.z_tail()))
    z_next = ca.if_else(ok, moved, ca.vertcat(x, 0, io.z[nx + 1:]))
    xhat_log = xhat if fs is None else ca.if_else(fs.reset, 0, xhat)
    readings = [xhat_log, smp.readings] if smp else []
    log = ca.vertcat(ca.if_else(ok, xn, x), ca.if_else(ok, 1, 0), u_applied, diag, *readings,
                     mlog, code)
    slow = ca.vertcat(est_next, theta_next, *track_next)
    if fs is not None:  # the firmware held in reset writes zeros
        slow = ca.if_else(fs.reset, 0, slow)
    outs = ca.cse([z_next, log, slow])
    return ca.Function("loop_step", io.inputs, outs)

"""DC motors and gearboxes in the derived model (issue #11, phase 1): derived, audited, generated.

Each wheel is driven through a gearbox of ratio N by a brushed DC motor whose stator is fixed to
the body. Conventions (beside those of ``derive.model.symbols``):

* w_r, w_l: each wheel's rate relative to the body, w = phi_dot - alpha_dot [rad/s]
  (``derive.model.mechanics``: w = (v +- b omega)/R - omega_alpha). This is what an encoder on the
  motor shaft or on the wheel (its stator on the body) measures, divided by N and its counts per
  turn, and it is the "measured wheel rate" of the output stage.
* The rotor turns relative to the body N times as fast as its wheel, in the same sense (a
  gearbox that reverses the direction changes only the sign of the O(1/N) cross term below;
  the wiring is taken such that a positive voltage drives the wheel forward). Its absolute spin
  about a_y is alpha_dot + N (phi_dot - alpha_dot); it also turns with the body's yaw rate about
  a_z. The rotor is a body of the Lagrangian (``derive.model.mechanics.derive_lagrange(rotors)``)
  with
  spin inertia J_m (motor side); its mass and its inertia about the other two axes are part of
  the body's Mb, Ixx, Izz, and its spin inertia is not part of Iyy.
* Electrical equation (per motor): L di/dt = V - R_a i - k_e N w; with L = 0 (allowed) the
  current is algebraic, i = (V - k_e N w)/R_a (first-order model).
* The electromagnetic torque k_t i acts on the rotor (reaction on the stator, i.e. the body); the
  ideal gear passes N k_t i to the wheel (the Lagrangian finds the factor N, it is not put in).
* Gearbox friction at the wheel, between wheel and body: tau_f(w) = c_v w + c_c tanh(w/w_s), the
  Coulomb term smoothed by tanh with the speed w_s (``coulomb_speed``; the tanh reaches 96 % of
  c_c at 2 w_s). The smoothing keeps the right-hand side smooth for RK4; its slope at w = 0,
  c_c / w_s, is a stiffness: an explicit step h needs h < 2.78 J_eff w_s / c_c (RK4), J_eff the
  inertia on the relative wheel coordinate (about N^2 J_m + I_wa).
* The supply clips the voltage: the plant applies clip(V, -V_max, V_max).

The rotor kinetic energy, per wheel, from the Lagrangian (``derive_motor_model`` checks it):

    T_m = 1/2 J_m (alpha_dot + N w)^2
        = 1/2 N^2 J_m w^2  +  N J_m alpha_dot w  +  1/2 J_m alpha_dot^2,

so it is not N^2 J_m added to the wheel (1/2 N^2 J_m phi_dot^2): the reflected inertia goes with
the rate relative to the body, and the cross term N J_m alpha_dot w couples it to the tilt rate.
In the reduced speeds nu = [omega_alpha, v, omega] both rotors add to the mass matrix

    dM = J_m [[2 (N - 1)^2, -2 N (N - 1)/R, 0], [-2 N (N - 1)/R, 2 N^2/R^2, 0],
              [0, 0, 2 N^2 b^2/R^2]],

where the naive model adds only the (v, v) and (omega, omega) entries: it misses the tilt inertia
2 J_m (N - 1)^2 and the coupling -2 J_m N (N - 1)/R, both of the order of the reflected inertia
itself.

The rotors are part of the model every controller is derived from (``rotor_mechanics``):
rotor_inertia (J_m) and gear_ratio (N) are the last two entries of p
(``derive.model.symbols.PARAMS``,
defaults 0 and 1), so the model, the controllers, their linearisation and the steady state all
see the reflected inertia and its tilt coupling; with J_m = 0 every function is the paper's.

Generated (``motor_programs``), p the parameters as everywhere (13, with J_m and N), m the
motor vector (the electrical and friction side) in the order of ``MOTOR_PARAMS``:

* ``dynamics_motors(x[9], V[2], p[13], m[9]) -> xdot[9]``, x = [state (1), i_r, i_l] (L > 0);
* ``dynamics_motors_l0(x[7], V[2], p[13], m[9]) -> (xdot[7], i[2])`` (L = 0, current
  algebraic);
* ``energy_motors(x[9], p[13], m[9]) -> E[3]`` = [bodies (kinetic + potential), rotors
  (kinetic), windings (magnetic, L (i_r^2 + i_l^2)/2)] [J];
* ``power_motors(x[9], V[2], p[13], m[9]) -> power[4]`` = [electrical in sum V i, resistive
  sum R_a i^2, friction sum tau_f w, sum (k_e - k_t) N w i] [W]: d/dt sum(E) = P0 - P1 - P2 - P3
  (the last is 0 for k_e = k_t, the SI identity of an ideal machine);
* ``wheel_rates(x[7], p[13]) -> w[2]``: the relative wheel rates;
* ``output_stage(tau[2], w[2], p[13], m[9], drive[2]) -> (V[2], duty[2], i_expected[2],
  tau_expected[2])``: torque command to voltage and PWM duty (see ``output_stage_program``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sp

from ..codegen.program import Arg, Clip, Out, Program
from ..functions import P, X, compact_model
from . import symbols as s
from .forms import Model
from .mechanics import Mechanics, Rotors, derive_rotors


@dataclass(frozen=True)
class MotorParam:
    """One entry of the motor vector m: symbol, unit, constraint, default, TOML key or not."""

    name: str
    symbol: sp.Symbol
    unit: str
    description: str
    constraint: str  # "positive" (> 0) or "nonnegative" (>= 0)
    default: float | str | None  # None: required; a name: defaults to that entry
    key: bool = True  # a key of the parameter files' [motors] table (issue #11)
    example: float = 0.0  # a value for tests and documentation


def _m(name: str, latex: str, unit: str, description: str, constraint: str = "positive",
       default: float | str | None = None, key: bool = True, example: float = 0.0) -> MotorParam:
    assumptions = {"positive": True} if constraint == "positive" else {"nonnegative": True}
    return MotorParam(name, sp.Symbol(latex, **assumptions), unit, description, constraint,
                      default, key, example)


# Order is the contract of every generated function's m argument: the electrical and friction
# side of the motors. The gear ratio and the rotor inertia are mechanics: they are entries of p
# (``derive.model.symbols.PARAMS``), so every derived function that takes p (the model, the
# controllers, their linearisation) sees the rotors.
MOTOR_PARAMS: tuple[MotorParam, ...] = (
    _m("resistance", "R_a", "ohm", "winding (terminal) resistance", example=2.4),
    _m("torque_constant", "k_t", "N m/A", "torque per ampere, motor side", example=0.018),
    _m("back_emf_constant", "k_e", "V s/rad", "back-EMF per rad/s of the rotor, motor side",
       default="torque_constant", example=0.018),
    _m("inductance", "L_a", "H", "winding inductance; 0 = neglected (dynamics_motors_l0)",
       "nonnegative", default=0.0, example=0.0),
    _m("voltage_max", "V_max", "V", "supply: the applied voltage is clipped to +-voltage_max",
       example=12.0),
    _m("current_max", "i_max", "A", "current limit of the output stage (driver)", example=3.0),
    _m("viscous", "c_v", "N m s/rad", "viscous gearbox friction at the wheel", "nonnegative",
       default=0.0, example=0.0),
    _m("coulomb", "c_c", "N m", "Coulomb gearbox friction at the wheel (smoothed)",
       "nonnegative", default=0.0, example=0.0),
    _m("coulomb_speed", "omega_s", "rad/s",
       "numerical, not a motor datum: tanh smoothing speed of the Coulomb friction",
       default=0.05, key=False, example=0.05),
)
MOTOR_SYMBOLS: tuple[sp.Symbol, ...] = tuple(mp.symbol for mp in MOTOR_PARAMS)
R_a, k_t, k_e, L_a, V_max, i_max, c_v, c_c, w_s = MOTOR_SYMBOLS
J_m, N_g = s.J_m, s.N_g
#: The gear factor of the electrical model, |N| (derived, issue #18 item 10): signs are defined
#: at the wheel, so a gearbox that turns the rotor against the wheel (N < 0, an odd number of
#: external meshes) has its motor wired the other way round: the rotor's torque is
#: tau_m = sign(N) k_t i, the wheel's N tau_m = |N| k_t i, and the back-EMF of the rotor's rate
#: relative to the body N w is k_e sign(N) N w = k_e |N| w. A positive voltage and current then
#: drive forward whatever the gearbox; the mechanics keep the signed N (the rotor's absolute
#: rate alpha_dot + N w, its kinetic energy and its coupling with the body's pitch rate).
N_e = sp.Abs(N_g)

#: The [motors] table of a parameter file (issue #11), in the issue's order: key -> the vector
#: it fills ("m" the motor vector, "p" the parameter vector) and its [motors] default (None:
#: required; a name: that key's value).
MOTOR_TABLE: tuple[tuple[str, str, float | str | None], ...] = (
    ("resistance", "m", None),
    ("torque_constant", "m", None),
    ("back_emf_constant", "m", "torque_constant"),
    ("gear_ratio", "p", None),
    ("rotor_inertia", "p", None),
    ("inductance", "m", 0.0),
    ("voltage_max", "m", None),
    ("current_max", "m", None),
    ("viscous", "m", 0.0),
    ("coulomb", "m", 0.0),
)
#: Example values of the p entries of the table (tests, audit points).
ROTOR_EXAMPLE = {"gear_ratio": 30.0, "rotor_inertia": 1.1e-6}

# Motor-side electromagnetic torques on the rotors, currents, voltages, relative wheel rates.
tau_mr, tau_ml = sp.symbols("tau_mr tau_ml", real=True)
i_r, i_l = sp.symbols("i_r i_l", real=True)
V_r, V_l = sp.symbols("V_r V_l", real=True)
w_r, w_l = sp.symbols("w_r w_l", real=True)
CURRENTS = (i_r, i_l)
VOLTAGES = (V_r, V_l)
WHEEL_RATES = (w_r, w_l)
MOTOR_STATE = (*s.STATE, i_r, i_l)
MOTOR_STATE_NAMES = (*s.STATE_NAMES, "i_r", "i_l")
MOTOR_STATE_UNITS = (*s.STATE_UNITS, "A", "A")

XM = Arg("x", MOTOR_STATE, "state [x, y, theta, alpha, omega_alpha, v, omega, i_r, i_l] "
         "(m, m, rad, rad, rad/s, m/s, rad/s, A, A)")
VIN = Arg("V", VOLTAGES, "motor voltages [V_r, V_l] (V), clipped to +-voltage_max by the supply")
M = Arg("m", MOTOR_SYMBOLS, "motor parameters [" + ", ".join(mp.name for mp in MOTOR_PARAMS)
        + "] (SI, motors.json)")


def friction(w: sp.Expr) -> sp.Expr:
    """Gearbox friction torque at the wheel, opposing w: c_v w + c_c tanh(w / w_s) [N m]."""
    return c_v * w + c_c * sp.tanh(w / w_s)


@dataclass(frozen=True)
class MotorModel:
    """The mechanics with the rotors as bodies, and what the audit and the docs show."""

    mech: Mechanics  # with rotors: mass (J_m, N), forcing in tau_r, tau_l, tau_mr, tau_ml
    plain: Mechanics  # the torque-input model (no rotors)
    delta_mass: sp.Matrix  # the rotors' mass terms (derived)
    naive_delta_mass: sp.Matrix  # N^2 J_m added to each wheel's spin inertia
    rotor_kinetic_per_wheel: sp.Expr  # 1/2 J_m (alpha_dot + N w)^2 in alpha_dot and w


def rotor_ke_in_w(alpha_dot: sp.Symbol, w: sp.Symbol) -> sp.Expr:
    return sp.Rational(1, 2) * J_m * (alpha_dot + N_g * w) ** 2


def derive_motor_model(plain: Mechanics) -> MotorModel:
    """The mechanics with the rotors as bodies: the torque-input model plus the rotors' share
    (``derive.model.mechanics.derive_rotors``, same frames, coordinates and constraints; the sum is
    ``derive_lagrange(rotors)``, checked in the tests), and checks of that share.

    Checks (each raises if it fails): the rotors' mass terms are the Hessian of their kinetic
    energy in nu (constant: no velocity-product terms); each rotor's absolute spin is
    alpha_dot + N w; the generalised forces of tau_m on the rotors are those of N tau_m on the
    wheels (the gear ratio found by the Lagrangian, not assumed).
    """
    rot = derive_rotors(Rotors(J_m, N_g, (tau_mr, tau_ml)))
    nu = sp.Matrix([s.omega_alpha, s.v, s.omega])
    if (rot.mass - sp.hessian(rot.kinetic, nu)).applyfunc(sp.expand) != sp.zeros(3, 3):
        raise RuntimeError("the rotors' mass terms are not the Hessian of their energy")
    if rot.forcing.has(*s.STATE):
        raise RuntimeError("the rotors add velocity-dependent forcing")
    for rate, w in zip(rot.rotor_rates, plain.wheel_rates_relative, strict=True):
        if sp.expand(rate - (s.omega_alpha + N_g * w)) != 0:
            raise RuntimeError(f"rotor spin is not alpha_dot + N w: {rate}")
    drift = plain.forcing.xreplace({s.tau_r: 0, s.tau_l: 0})
    by_wheel = plain.forcing.xreplace({s.tau_r: N_g * tau_mr, s.tau_l: N_g * tau_ml}) - drift
    if (rot.forcing - by_wheel).applyfunc(sp.expand) != sp.zeros(3, 1):
        raise RuntimeError("motor torque on the rotor is not N times the torque on the wheel")
    mech = Mechanics(
        mass=(plain.mass + rot.mass).applyfunc(sp.expand),
        forcing=(plain.forcing + rot.forcing).applyfunc(sp.expand),
        speeds=plain.speeds,
        kinetic=sp.expand(plain.kinetic + rot.kinetic),
        potential=plain.potential,
        wheel_rates_relative=plain.wheel_rates_relative,
        rotor_kinetic=rot.kinetic,
        rotor_rates=rot.rotor_rates,
    )
    delta = rot.mass.applyfunc(sp.factor)
    naive = sp.diag(0, 2 * N_g**2 * J_m / s.R**2, 2 * N_g**2 * J_m * s.b**2 / s.R**2)
    a_dot, w = sp.symbols("alpha_dot w", real=True)
    return MotorModel(mech, plain, delta, naive, rotor_ke_in_w(a_dot, w))


# --- Programs --------------------------------------------------------------------------------

_Va = sp.symbols("Va_r Va_l", real=True)
_tf = sp.symbols("tauf_r tauf_l", real=True)
_ia = sp.symbols("ia_r ia_l", real=True)
_tw = sp.symbols("tauw_r tauw_l", real=True)


def rotor_mechanics(mm: MotorModel) -> Mechanics:
    """The controllers' model with the rotors (derived): the mass matrix with the rotors'
    terms, the forcing in the wheel torques u = [tau_r, tau_l] that the gearboxes deliver
    (N k_t i - tau_f; ``derive_motor_model`` checks that the rotors' forcing is the wheels'
    with tau = N tau_m). With J_m = 0 it is the torque-input model exactly."""
    plain = mm.plain
    return Mechanics(
        mass=mm.mech.mass, forcing=plain.forcing, speeds=plain.speeds,
        kinetic=mm.mech.kinetic, potential=plain.potential,
        wheel_rates_relative=plain.wheel_rates_relative,
        rotor_kinetic=mm.mech.rotor_kinetic, rotor_rates=mm.mech.rotor_rates)


def _wheel_rate_steps(rates: tuple[sp.Expr, sp.Expr]) -> list[tuple[sp.Symbol, sp.Expr]]:
    return [(w, rate) for w, rate in zip(WHEEL_RATES, rates, strict=True)]


def _mechanics_steps(model: Model, currents: tuple[sp.Expr, sp.Expr]
                     ) -> tuple[list[tuple[sp.Symbol, sp.Expr]], sp.Matrix]:
    """The rotor model's form (2) (``derive.functions.compact_model``: one Cramer solve for
    the model and the motors) driven by the wheel torques N k_t i - tau_f."""
    cm = compact_model(model)
    steps, tw = wheel_torque_steps(currents)
    return [*steps, *cm.steps], cm.f2 + cm.g2 * tw


def _common_steps(rates: tuple[sp.Expr, sp.Expr]) -> list[tuple[sp.Symbol, sp.Expr]]:
    return [*_wheel_rate_steps(rates),
            *((va, Clip(v, -V_max, V_max)) for va, v in zip(_Va, VOLTAGES, strict=True)),
            *((tf, friction(w)) for tf, w in zip(_tf, WHEEL_RATES, strict=True))]


def _kinematics(plain: Mechanics) -> sp.Matrix:
    return sp.Matrix(plain.speeds[:4])  # x_dot, y_dot, theta_dot, alpha_dot


def power_terms(currents: tuple[sp.Expr, sp.Expr], voltages: tuple[sp.Expr, sp.Expr],
                rates: tuple[sp.Expr, sp.Expr], frictions: tuple[sp.Expr, sp.Expr]) -> sp.Matrix:
    """[electrical in, resistive, friction, (k_e - k_t) N w i] summed over the motors [W]."""
    pairs = list(zip(currents, voltages, rates, frictions, strict=True))
    return sp.Matrix([
        sp.Add(*(v * i for i, v, _, _ in pairs)),
        sp.Add(*(R_a * i**2 for i, _, _, _ in pairs)),
        sp.Add(*(tf * w for _, _, w, tf in pairs)),
        sp.Add(*((k_e - k_t) * N_e * w * i for i, _, w, _ in pairs)),
    ])


MechanicsSteps = Callable[[tuple[sp.Expr, sp.Expr]],
                          tuple[list[tuple[sp.Symbol, sp.Expr]], sp.Matrix]]


def motor_dynamics_programs(kinematics: sp.Matrix, rates: tuple[sp.Expr, sp.Expr],
                            mechanics: MechanicsSteps, extra: tuple[Arg, ...] = (),
                            suffix: str = "", **program: str) -> tuple[Program, Program]:
    """``dynamics_motors`` and ``dynamics_motors_l0`` (+ ``suffix``): the robot's x_dot
    through the motors. ``kinematics``: x_dot[:4]; ``rates``: the wheels' rates relative to the
    body; ``mechanics(currents)``: (steps, nu_dot) with the wheel torques N k_t i - tau_f;
    ``extra``: arguments after m (the plant's wheels, ``derive.model.wheels``); ``program``:
    more ``Program`` fields (source, title)."""
    common = _common_steps(rates)
    # L > 0: the currents are states.
    mech_steps, nud = mechanics(CURRENTS)
    di = sp.Matrix([(va - R_a * i - k_e * N_e * w) / L_a
                    for va, i, w in zip(_Va, CURRENTS, WHEEL_RATES, strict=True)])
    xdot = sp.Matrix.vstack(kinematics, nud, di)
    dyn = Program(f"dynamics_motors{suffix}", (XM, VIN, P, M, *extra),
                  (Out("xdot", xdot, "derived: derive.actuators (rotors in the Lagrangian, "
                       "L di/dt = V - R i - k_e N w)"),),
                  tuple(common + mech_steps),
                  doc="robot with DC motors and gearboxes, currents as states (inductance > 0)",
                  **program)
    # L = 0: the currents are algebraic.
    static = [(ia, algebraic_current(va, w)) for ia, va, w in zip(_ia, _Va, WHEEL_RATES,
                                                                   strict=True)]
    mech_steps0, nud0 = mechanics(_ia)
    dyn0 = Program(f"dynamics_motors_l0{suffix}", (X, VIN, P, M, *extra),
                   (Out("xdot", sp.Matrix.vstack(kinematics, nud0),
                        "derived: derive.actuators with L = 0"),
                    Out("i", sp.Matrix(_ia), "motor currents [i_r, i_l] (A), algebraic")),
                   tuple(common + static + mech_steps0),
                   doc="robot with DC motors and gearboxes, inductance neglected (first order)",
                   **program)
    return dyn, dyn0


def algebraic_current(V: sp.Expr, w: sp.Expr, m: dict[sp.Symbol, sp.Expr] | None = None
                      ) -> sp.Expr:
    """The motor current with the inductance neglected, i = (V - k_e |N| w) / R_a (derived:
    L di/dt = V - R_a i - k_e |N| w at L = 0, ``N_e``), at the applied voltage V and the
    wheel's rate relative to the body w; ``m`` replaces motor symbols (the estimator's guarded
    ones)."""
    i = (V - k_e * N_e * w) / R_a
    return i if m is None else i.xreplace(m)


def wheel_torque_steps(currents: tuple[sp.Expr, sp.Expr]
                       ) -> tuple[list[tuple[sp.Symbol, sp.Expr]], sp.Matrix]:
    """Steps of the wheel torques N k_t i - tau_f and their symbols [tau_w_r, tau_w_l]."""
    steps = [(tw, N_e * k_t * i - tf) for tw, i, tf in zip(_tw, currents, _tf, strict=True)]
    return steps, sp.Matrix(_tw)


def motor_programs(mm: MotorModel, model: Model) -> list[Program]:
    """dynamics_motors, dynamics_motors_l0, energy_motors, power_motors, wheel_rates,
    output_stage: the motor functions ``generated/casadi/`` holds. ``model``: form (2) of
    ``rotor_mechanics(mm)`` (``derive.model.build_model``)."""
    plain = mm.plain
    common = _common_steps(plain.wheel_rates_relative)
    dyn, dyn0 = motor_dynamics_programs(
        _kinematics(plain), plain.wheel_rates_relative,
        lambda currents: _mechanics_steps(model, currents))
    e_bodies = plain.kinetic + plain.potential
    e_mag = L_a * (i_r**2 + i_l**2) / 2
    energy = Program("energy_motors", (XM, P, M),
                     (Out("E", sp.Matrix([e_bodies, mm.mech.rotor_kinetic, e_mag]),
                          "[bodies (kinetic + potential from the ground), rotors (kinetic), "
                          "windings (magnetic)] (J)"),),
                     doc="energies of the robot with motors, derived (derive.actuators)")
    power = Program("power_motors", (XM, VIN, P, M),
                    (Out("power", power_terms(CURRENTS, _Va, WHEEL_RATES, _tf),
                         "[electrical in, resistive, friction, (k_e - k_t) N w i] (W)"),),
                    tuple(common),
                    doc="power balance: d/dt sum(energy_motors) = P0 - P1 - P2 - P3")
    rates = Program("wheel_rates", (X, P),
                    (Out("w", sp.Matrix(plain.wheel_rates_relative),
                         "wheel rates relative to the body [w_r, w_l] (rad/s)"),),
                    doc="what the encoders measure (derive.mechanics)")
    return [dyn, dyn0, energy, power, rates, output_stage_program()]


# --- Output stage: torque command -> voltage, PWM duty ---------------------------------------

tau_cr, tau_cl = sp.symbols("tau_cmd_r tau_cmd_l", real=True)
w_mr, w_ml = sp.symbols("w_meas_r w_meas_l", real=True)
supply, fric_comp = sp.symbols("V_supply k_f", real=True)
TAU_CMD = Arg("tau", (tau_cr, tau_cl), "wheel torque commands [tau_r, tau_l] (N m), e.g. the "
              "controller's u")
W_MEAS = Arg("w", (w_mr, w_ml), "measured wheel rates relative to the body [w_r, w_l] (rad/s)")
DRIVE = Arg("drive", (supply, fric_comp),
            "[supply voltage (V, measured; <= 0 gives zero output), friction compensation "
            "(0 none .. 1 full)]")
_i_req = sp.symbols("ireq_r ireq_l", real=True)
_i_cmd = sp.symbols("icmd_r icmd_l", real=True)
_V_cmd = sp.symbols("Vcmd_r Vcmd_l", real=True)
_i_exp = sp.symbols("iexp_r iexp_l", real=True)
_V_lim = sp.Symbol("V_lim", real=True)


def output_stage_program() -> Program:
    """The inverse of the motor model with the current and voltage limits (derived).

    Per wheel, from the measured relative rate w (steady state of L di/dt = V - R i - k_e N w,
    i.e. L neglected: with L/R below the control period the current settles within a period):

    * i_req = (tau + k_f tau_f(w)) / (N k_t): the current whose torque, less the gearbox friction
      (compensated by the fraction k_f), is the command;
    * i_cmd = clip(i_req, -current_max, current_max);
    * V = clip(R i_cmd + k_e N w, -V_lim, V_lim), V_lim = clip(supply, 0, voltage_max);
    * duty = V / supply (in [-1, 1]; 0 if supply <= 0);
    * i = (V - k_e N w) / R, tau = N k_t i - tau_f(w): what the motor is expected to give at V.
      |i| can exceed current_max only when the back-EMF alone exceeds the supply (the wheel
      driven faster than the motor's no-load speed), which no voltage can prevent.
    """
    steps: list[tuple[sp.Symbol, sp.Expr]] = [(_V_lim, Clip(supply, 0, V_max))]
    outs_i, outs_tau = [], []
    for tau, w, ir, ic, vc, ie in zip((tau_cr, tau_cl), (w_mr, w_ml), _i_req, _i_cmd, _V_cmd,
                                      _i_exp, strict=True):
        steps += [
            (ir, (tau + fric_comp * friction(w)) / (N_e * k_t)),
            (ic, Clip(ir, -i_max, i_max)),
            (vc, Clip(R_a * ic + k_e * N_e * w, -_V_lim, _V_lim)),
            (ie, (vc - k_e * N_e * w) / R_a),
        ]
        outs_i.append(ie)
        outs_tau.append(N_e * k_t * ie - friction(w))
    duty = [sp.Piecewise((vc / supply, supply > 0), (0, True)) for vc in _V_cmd]
    return Program(
        "output_stage", (TAU_CMD, W_MEAS, P, M, DRIVE),
        (Out("V", sp.Matrix(_V_cmd), "motor voltages [V_r, V_l] (V), within the limits"),
         Out("duty", sp.Matrix(duty), "PWM duties [-1, 1] for the given supply"),
         Out("i_expected", sp.Matrix(outs_i), "expected currents at V (A)"),
         Out("tau_expected", sp.Matrix(outs_tau), "expected wheel torques at V (N m)")),
        tuple(steps),
        doc="torque command -> motor voltage and PWM duty (inverse motor model with limits)",
    )


# --- Audit at random points with 30 digits ---------------------------------------------------

def _inline(program: Program) -> list[sp.Matrix]:
    return program.inlined()


def _random_points(rng: np.random.Generator, n: int) -> list[dict[sp.Symbol, sp.Float]]:
    """Random states, currents, voltages, body and motor parameters (exact binary floats)."""
    pts = []
    for _ in range(n):
        st = rng.uniform([-5, -5, -3, -1.2, -3, -3, -2, -5, -5], [5, 5, 3, 1.2, 3, 3, 2, 5, 5])
        pv = np.array([p.value for p in s.PARAMS]) * rng.uniform(0.5, 1.5, len(s.PARAMS))
        pv[s.PARAM_SYMBOLS.index(J_m)] = rng.uniform(1e-6, 1e-4)
        pv[s.PARAM_SYMBOLS.index(N_g)] = ROTOR_EXAMPLE["gear_ratio"] * rng.uniform(0.5, 1.5)
        mv = np.array([mp.example for mp in MOTOR_PARAMS]) * rng.uniform(0.5, 1.5,
                                                                          len(MOTOR_PARAMS))
        mv[MOTOR_SYMBOLS.index(L_a)] = rng.uniform(1e-4, 1e-2)
        mv[MOTOR_SYMBOLS.index(c_v)] = rng.uniform(0, 0.5)
        mv[MOTOR_SYMBOLS.index(c_c)] = rng.uniform(0, 0.5)
        mv[MOTOR_SYMBOLS.index(V_max)] = 1e3  # the clip inactive: a smooth point
        pt = {sym: sp.Float(float(v), 30) for sym, v in zip(MOTOR_STATE, st, strict=True)}
        pt.update({sym: sp.Float(float(v), 30) for sym, v in zip(s.PARAM_SYMBOLS, pv,
                                                                  strict=True)})
        pt.update({sym: sp.Float(float(v), 30) for sym, v in zip(MOTOR_SYMBOLS, mv,
                                                                  strict=True)})
        pt.update({v: sp.Float(float(x), 30) for v, x in zip(VOLTAGES, rng.uniform(-12, 12, 2),
                                                             strict=True)})
        pts.append(pt)
    return pts


def _max_abs(exprs: list[sp.Expr], points: list[dict[sp.Symbol, sp.Float]]) -> float:
    worst = sp.Float(0, 30)
    for pt in points:
        for e in exprs:
            worst = max(worst, abs(sp.N(e.xreplace(pt), 30)))
    return float(worst)


def audit_motors(mm: MotorModel, model: Model, model_f: sp.Matrix, model_g: sp.Matrix,
                 n_points: int = 8) -> dict[str, object]:
    """Numeric audit at random points with 30 significant digits (the symbolic versions are in
    tests/test_actuators.py):

    * torque_input: with J_m = 0 the mechanical rows of dynamics_motors equal form (2) of the
      torque-input model driven by u = N k_t i - tau_f(w);
    * energy_balance: d/dt(bodies + rotors + windings) - (V i - R i^2 - tau_f w - (k_e - k_t)
      N w i) along dynamics_motors;
    * l0_current: dynamics_motors_l0 equals dynamics_motors at i = (V - k_e N w)/R.
    """
    progs = {p.name: p for p in motor_programs(mm, model)}
    rng = np.random.default_rng(11)
    points = _random_points(rng, n_points)
    (xdot,) = _inline(progs["dynamics_motors"])
    rel = mm.plain.wheel_rates_relative
    u = sp.Matrix([N_e * k_t * i - friction(w) for i, w in zip(CURRENTS, rel, strict=True)])
    torque_model = model_f + model_g * u
    diff_torque = [(xdot[k] - torque_model[k]).xreplace({J_m: 0}) for k in range(7)]
    (E,) = _inline(progs["energy_motors"])
    (Pw,) = _inline(progs["power_motors"])
    x = sp.Matrix(MOTOR_STATE)
    dE = (sp.Matrix([sum(E)]).jacobian(x) * xdot)[0]
    balance = dE - (Pw[0] - Pw[1] - Pw[2] - Pw[3])
    xdot0, i0 = _inline(progs["dynamics_motors_l0"])
    at_i0 = {i_r: i0[0], i_l: i0[1]}
    diff_l0 = [xdot0[k] - xdot[k].xreplace(at_i0) for k in range(7)]
    scale_xdot = _max_abs(list(xdot[:7]), points)
    scale_power = _max_abs(list(Pw[:3]), points)
    return {
        "points": n_points,
        "digits": 30,
        "torque_input_max_abs": _max_abs(diff_torque, points),
        "torque_input_scale": scale_xdot,
        "energy_balance_max_abs_W": _max_abs([balance], points),
        "energy_balance_scale_W": scale_power,
        "l0_current_max_abs": _max_abs(diff_l0, points),
    }


# --- What generated/motors.json and motors.md hold --------------------------------------------

SIGNATURES = {
    "dynamics_motors": "dynamics_motors(x[9], V[2], p[{NP}], m[{NM}]) -> xdot[9]; requires "
                       "inductance > 0",
    "dynamics_motors_l0": "dynamics_motors_l0(x[7], V[2], p[{NP}], m[{NM}]) -> (xdot[7], i[2]); "
                          "inductance ignored (L = 0)",
    "energy_motors": "energy_motors(x[9], p[{NP}], m[{NM}]) -> E[3] = [bodies, rotors, windings] "
                     "(J)",
    "power_motors": "power_motors(x[9], V[2], p[{NP}], m[{NM}]) -> power[4] = [electrical in, "
                    "resistive, friction, (k_e - k_t) N w i] (W); d/dt sum(E) = P0 - P1 - P2 - P3",
    "wheel_rates": "wheel_rates(x[7], p[{NP}]) -> w[2] (rad/s), relative to the body",
    "output_stage": "output_stage(tau[2], w[2], p[{NP}], m[{NM}], drive[2]) -> (V[2], duty[2], "
                    "i_expected[2], tau_expected[2])",
}


def _table_records() -> list[dict[str, object]]:
    """The [motors] keys of a parameter file: where each goes (m or p), unit, constraint,
    default and description."""
    by_m = {mp.name: mp for mp in MOTOR_PARAMS}
    by_p = {p.name: p for p in s.PARAMS}
    out: list[dict[str, object]] = []
    for name, vector, default in MOTOR_TABLE:
        if vector == "m":
            mp = by_m[name]
            unit, constraint, desc = mp.unit, mp.constraint, mp.description
            index = MOTOR_PARAMS.index(mp)
        else:
            pp = by_p[name]
            unit, desc = pp.unit, pp.description
            constraint = ("nonnegative" if pp.nonnegative else "nonzero" if pp.nonzero
                          else "positive")
            index = s.PARAMS.index(pp)
        out.append({"name": name, "vector": vector, "index": index, "unit": unit,
                    "constraint": constraint, "default": default, "description": desc})
    return out


def motors_payload(mm: MotorModel, audit: dict[str, object]) -> dict[str, object]:
    """Layouts (m, state, inputs), the derived rotor terms and the audit figures."""
    return {
        "parameters": [
            {"index": i, "name": mp.name, "symbol": str(mp.symbol), "unit": mp.unit,
             "constraint": mp.constraint, "default": mp.default, "toml_key": mp.key,
             "description": mp.description}
            for i, mp in enumerate(MOTOR_PARAMS)
        ],
        "state": [{"index": i, "name": n, "unit": u} for i, (n, u) in
                  enumerate(zip(MOTOR_STATE_NAMES, MOTOR_STATE_UNITS, strict=True))],
        "state_l0": [{"index": i, "name": n, "unit": u} for i, (n, u) in
                     enumerate(zip(s.STATE_NAMES, s.STATE_UNITS, strict=True))],
        "input": [{"index": 0, "name": "V_r", "unit": "V"}, {"index": 1, "name": "V_l",
                                                              "unit": "V"}],
        "wheel_rates": [{"index": 0, "name": "w_r", "unit": "rad/s"},
                        {"index": 1, "name": "w_l", "unit": "rad/s"}],
        "drive": [{"index": 0, "name": "supply", "unit": "V"},
                  {"index": 1, "name": "friction_compensation", "unit": "1"}],
        "table": _table_records(),
        "functions": {name: sig.format(NP=len(s.PARAMS), NM=len(MOTOR_PARAMS))
                      for name, sig in SIGNATURES.items()},
        "rotor": {
            "spin_rates": [str(r) for r in mm.mech.rotor_rates],
            "kinetic_energy_per_wheel": str(mm.rotor_kinetic_per_wheel.expand()),
            "delta_mass": [[str(e) for e in row] for row in mm.delta_mass.tolist()],
            "naive_delta_mass": [[str(e) for e in row] for row in mm.naive_delta_mass.tolist()],
            "missed_by_naive": [[str(sp.factor(e)) for e in row] for row in
                                (mm.delta_mass - mm.naive_delta_mass).tolist()],
            "mass_order": "nu = [omega_alpha, v, omega]",
        },
        "friction": "tau_f(w) = c_v w + c_c tanh(w / coulomb_speed), at the wheel, opposing "
                    "the relative rate w",
        "audit": audit,
    }

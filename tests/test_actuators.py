"""DC motors and gearboxes (issue #11, phase 1): the rotor's cross term, the audit against the
torque-input model, the energy balance (symbolic and along a simulated trajectory), the output
stage and the generated CasADi functions."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from conftest import ProgramEvaluator, derived, random_states
from sbtwr.core import artifacts
from sbtwr.derive.audit.engine import is_zero_symbolic
from sbtwr.derive.model import actuators as act
from sbtwr.derive.model import symbols as s
from sbtwr.derive.model.mechanics import Rotors, derive_lagrange
from scipy.integrate import solve_ivp

# A small robot with a 12 V gearmotor (test values; the bundled data are runtime/robot/robots/).
# p: the body, then rotor_inertia and gear_ratio (the rotors, in p since issue #11 phase 2).
P_SMALL = np.array([8.25e-3, 6.45e-3, 2.19e-3, 0.04, 0.0666, 4.65e-5, 2.37e-5, 0.9, 0.05, 0.1,
                    9.81, 3.8e-6, 30.0])
M_SMALL = {"resistance": 2.18, "torque_constant": 0.0112, "back_emf_constant": 0.0112,
           "inductance": 0.01, "voltage_max": 12.0, "current_max": 3.0, "viscous": 0.002,
           "coulomb": 0.067, "coulomb_speed": 0.5}


def m_vector(**changes: float) -> np.ndarray:
    vals = {**M_SMALL, **changes}
    return np.array([vals[mp.name] for mp in act.MOTOR_PARAMS])


pytestmark = pytest.mark.xdist_group("actuators")  # one worker derives the motor model, once


@pytest.fixture(scope="module")
def motor_model(mech, tmp_path_factory, worker_id):
    return derived(tmp_path_factory, worker_id, "motor_model",
                   lambda: act.derive_motor_model(mech))


@pytest.fixture(scope="module")
def rotor_model(motor_model, tmp_path_factory, worker_id):
    from sbtwr.derive.model.forms import build_model

    return derived(tmp_path_factory, worker_id, "rotor_model", lambda: build_model(
        act.rotor_mechanics(motor_model), groupings=False))


@pytest.fixture(scope="module")
def programs(motor_model, rotor_model):
    return {p.name: p for p in act.motor_programs(motor_model, rotor_model)}


def inline_except(program, opaque: set[sp.Symbol]) -> list[sp.Matrix]:
    """The program's outputs with every step inlined except those assigning ``opaque``."""
    env: dict[sp.Symbol, sp.Expr] = {}
    for sym, expr in program.steps:
        if sym not in opaque:
            env[sym] = expr.xreplace(env)
    return [o.exprs.xreplace(env) for o in program.outs]


def test_rotors_in_the_full_lagrangian_equal_the_separate_share(mech, motor_model,
                                                                tmp_path_factory, worker_id):
    """derive_lagrange(rotors) (all five bodies in one Lagrangian) = derive_lagrange() plus
    derive_rotors(): the cheap path the pipeline takes is the full derivation."""
    full = derived(tmp_path_factory, worker_id, "mech_rotors", lambda: derive_lagrange(
        Rotors(act.J_m, act.N_g, (act.tau_mr, act.tau_ml))))
    combined = motor_model.mech
    assert (full.mass - combined.mass).applyfunc(sp.expand) == sp.zeros(3, 3)
    assert (full.forcing - combined.forcing).applyfunc(sp.expand) == sp.zeros(3, 1)
    assert sp.expand(full.kinetic - combined.kinetic) == 0
    assert sp.expand(full.rotor_kinetic - combined.rotor_kinetic) == 0
    assert full.rotor_rates == combined.rotor_rates


def test_rotor_cross_term(motor_model):
    """The rotors add the tilt inertia 2 J_m (N-1)^2 and the coupling -2 J_m N (N-1)/R that
    N^2 J_m on the wheels would miss; their energy is 1/2 J_m (alpha_dot + N w)^2 per wheel."""
    J, N, R, b = act.J_m, act.N_g, s.R, s.b
    expected = sp.Matrix([[2 * J * (N - 1) ** 2, -2 * J * N * (N - 1) / R, 0],
                          [-2 * J * N * (N - 1) / R, 2 * J * N**2 / R**2, 0],
                          [0, 0, 2 * J * N**2 * b**2 / R**2]])
    assert (motor_model.delta_mass - expected).applyfunc(sp.expand) == sp.zeros(3, 3)
    missed = (motor_model.delta_mass - motor_model.naive_delta_mass).applyfunc(sp.factor)
    assert missed[0, 0] != 0 and missed[0, 1] != 0 and missed[1, 1] == 0 and missed[2, 2] == 0
    w_r, w_l = motor_model.plain.wheel_rates_relative
    per_wheel = sum(act.J_m / 2 * (s.omega_alpha + act.N_g * w) ** 2 for w in (w_r, w_l))
    assert sp.expand(motor_model.mech.rotor_kinetic - per_wheel) == 0


def test_torque_input_model_when_motor_terms_vanish(model, programs):
    """Symbolic: with J_m = 0 the mechanical rows of dynamics_motors are form (2) of the
    torque-input model driven by u = |N| k_t i - tau_f (friction kept as an opaque symbol;
    |N|: the wheel-side convention, derive.model.actuators.N_e)."""
    prog = programs["dynamics_motors"]
    tf = tuple(sym for sym, _ in prog.steps if str(sym) in ("tauf_r", "tauf_l"))
    (xdot,) = inline_except(prog, set(tf))
    u = sp.Matrix([act.N_e * act.k_t * act.i_r - tf[0], act.N_e * act.k_t * act.i_l - tf[1]])
    torque = model.f + model.g * u
    # each sign of the gear ratio in turn (N = +-n, n > 0: |N| = n), so that the check
    # simplifies polynomials instead of |N| (195 s of SymPy with |N| left in)
    n = sp.Symbol("n", positive=True)
    for sign in (1, -1):
        case = {act.N_g: sign * n}
        for k in range(7):
            assert is_zero_symbolic((xdot[k] - torque[k]).xreplace({act.J_m: 0})
                                    .xreplace(case)), (sign, k)
        # and not trivially: with the rotors the tilt row differs
        assert not is_zero_symbolic((xdot[4] - torque[4]).xreplace(case)), sign


def test_energy_balance_symbolic(programs):
    """d/dt(bodies + rotors + windings) = V i - R i^2 - tau_f w - (k_e - k_t) N w i, for any
    friction law (tau_f opaque) and any applied voltage (the supply clip opaque)."""
    dyn, energy, power = programs["dynamics_motors"], programs["energy_motors"], \
        programs["power_motors"]
    opaque = {sym for sym, _ in dyn.steps if str(sym).startswith(("tauf_", "Va_"))}
    (xdot,) = inline_except(dyn, opaque)
    (E,) = energy.inlined()
    (Pw,) = inline_except(power, opaque)
    x = sp.Matrix(act.MOTOR_STATE)
    dE = (sp.Matrix([sum(E)]).jacobian(x) * xdot)[0]
    assert is_zero_symbolic(dE - (Pw[0] - Pw[1] - Pw[2] - Pw[3]))
    # the mismatch term is needed when k_e != k_t, and a sign slip is caught
    assert not is_zero_symbolic(dE - (Pw[0] - Pw[1] - Pw[2]))
    assert not is_zero_symbolic(dE - (Pw[0] - Pw[1] + Pw[2] - Pw[3]))


def _balance_run(with_inductance: bool, m: np.ndarray, t_end: float = 1.0):
    """Integrate the plant with an energy accumulator; returns (E(t) - E(0), accumulated power
    integral) on the output grid."""
    dyn = artifacts.function("dynamics_motors" if with_inductance else "dynamics_motors_l0")
    energy, power = artifacts.function("energy_motors"), artifacts.function("power_motors")
    n = 9 if with_inductance else 7

    def volts(t: float) -> np.ndarray:
        return np.array([9.0 * np.sin(7 * t) + 2.0, 6.0 * np.cos(11 * t) - 3.0])

    def full_state(z: np.ndarray, V: np.ndarray) -> np.ndarray:
        if with_inductance:
            return z[:9]
        _, i = dyn(z[:7], V, P_SMALL, m)
        return np.concatenate([z[:7], np.asarray(i).ravel()])

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        V = volts(t)
        out = dyn(z[:n], V, P_SMALL, m)
        xdot = np.asarray(out[0] if isinstance(out, tuple) else out).ravel()
        P = np.asarray(power(full_state(z, V), V, P_SMALL, m)).ravel()
        return np.concatenate([xdot, [P[0] - P[1] - P[2] - P[3]]])

    x0 = np.zeros(n + 1)
    x0[3], x0[4], x0[5], x0[6] = 0.2, -0.5, 0.3, 0.4
    ts = np.linspace(0.0, t_end, 51)
    sol = solve_ivp(rhs, (0.0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-12, t_eval=ts)
    assert sol.success
    E = np.array([float(np.asarray(energy(full_state(z, volts(t)), P_SMALL, m)).sum())
                  for t, z in zip(sol.t, sol.y.T, strict=True)])
    return E - E[0], sol.y[-1], sol


@pytest.mark.parametrize("with_inductance", [True, False], ids=["L>0", "L=0"])
def test_energy_balance_along_a_trajectory(with_inductance):
    """Along a 1 s run driven by varying voltages (friction, k_e != k_t), the energy change
    equals the integrated electrical power in minus resistive, friction and mismatch losses."""
    m = m_vector(back_emf_constant=0.0125) if with_inductance else m_vector(inductance=0.0)
    dE, work, sol = _balance_run(with_inductance, m)
    assert np.max(np.abs(dE)) > 0.05  # the robot really moved: energy changed by > 50 mJ
    assert np.abs(sol.y[5]).max() > 0.1  # and drove
    np.testing.assert_allclose(dE, work, atol=1e-8 * np.max(np.abs(dE)))


def test_l0_equals_inductive_model_at_its_current(rng):
    dyn, dyn0 = artifacts.function("dynamics_motors"), artifacts.function("dynamics_motors_l0")
    m = m_vector()
    for x in random_states(rng, 50):
        V = rng.uniform(-12, 12, 2)
        xdot0, i = dyn0(x, V, P_SMALL, m)
        xdot = dyn(np.concatenate([x, np.asarray(i).ravel()]), V, P_SMALL, m)
        np.testing.assert_allclose(np.asarray(xdot0).ravel(), np.asarray(xdot).ravel()[:7],
                                   rtol=1e-12, atol=1e-12)
        # at the algebraic current, the current's rate is zero
        np.testing.assert_allclose(np.asarray(xdot).ravel()[7:], 0.0, atol=1e-9)


def test_generated_functions_match_sympy(programs, rng):
    """Every generated motor function equals its SymPy Program at random inputs."""
    m = m_vector()
    for name, prog in programs.items():
        fn = artifacts.function(name)
        assert fn.name_in() == [a.name for a in prog.args], name
        ref = ProgramEvaluator(prog)
        for _ in range(100):
            vals = {"x": rng.uniform(-2, 2, len(prog.args[0].symbols)),
                    "V": rng.uniform(-15, 15, 2),
                    "p": P_SMALL * rng.uniform(0.7, 1.3, P_SMALL.size),
                    "m": m * rng.uniform(0.7, 1.3, m.size), "tau": rng.uniform(-2, 2, 2),
                    "w": rng.uniform(-40, 40, 2), "drive": [rng.uniform(6, 14), 1.0]}
            args = [vals[a.name] for a in prog.args]
            got = fn(*args)
            got = got if isinstance(got, tuple) else (got,)
            for out, want in zip(got, ref(*args), strict=True):
                np.testing.assert_allclose(np.asarray(out).reshape(want.shape), want,
                                           rtol=1e-11, atol=1e-11, err_msg=name)


def test_wheel_rates_are_the_relative_rates(rng):
    fn = artifacts.function("wheel_rates")
    R, b = P_SMALL[3], P_SMALL[9]
    for x in random_states(rng, 20):
        want = [(x[5] + b * x[6]) / R - x[4], (x[5] - b * x[6]) / R - x[4]]
        np.testing.assert_allclose(np.asarray(fn(x, P_SMALL)).ravel(), want, rtol=1e-13)


def _stage(tau, w, m, supply=12.0, comp=1.0):
    V, duty, i, tq = artifacts.function("output_stage")(tau, w, P_SMALL, m, [supply, comp])
    return tuple(np.asarray(o).ravel() for o in (V, duty, i, tq))


def test_output_stage_inverts_the_motor_model(rng):
    """Within the limits the plant (L = 0) gives back the commanded torque at the voltage the
    output stage computes, friction compensated; the duty is V / supply."""
    m = m_vector(inductance=0.0)
    dyn0 = artifacts.function("dynamics_motors_l0")
    rates = artifacts.function("wheel_rates")
    for x in random_states(rng, 100) * np.array([1, 1, 1, 0.3, 0.3, 0.1, 0.3]):
        w = np.asarray(rates(x, P_SMALL)).ravel()
        tau = rng.uniform(-0.3, 0.3, 2)
        V, duty, i, tq = _stage(tau, w, m)
        assert np.all(np.abs(V) < 12.0) and np.all(np.abs(i) < 3.0)
        np.testing.assert_allclose(tq, tau, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(duty, V / 12.0, rtol=1e-14)
        _, i_plant = dyn0(x, V, P_SMALL, m)
        np.testing.assert_allclose(np.asarray(i_plant).ravel(), i, rtol=1e-12, atol=1e-13)
    # without compensation the friction is not made up for
    _, _, _, tq = _stage([0.2, 0.2], [10.0, -10.0], m, comp=0.0)
    np.testing.assert_allclose(tq, [0.2 - (0.002 * 10 + 0.067 * np.tanh(20.0)),
                                    0.2 + (0.002 * 10 + 0.067 * np.tanh(20.0))], rtol=1e-12)


def test_output_stage_limits():
    m = m_vector(inductance=0.0)
    nk = 30.0 * 0.0112
    # current limit: a large torque at rest asks 3 A at most
    V, duty, i, tq = _stage([5.0, -5.0], [0.0, 0.0], m)
    np.testing.assert_allclose(i, [3.0, -3.0], rtol=1e-12)
    np.testing.assert_allclose(tq, [nk * 3.0, -nk * 3.0], rtol=1e-12)
    # voltage limit: at speed the back-EMF leaves less than R i_max of headroom
    w_fast = 30.0  # rad/s at the wheel: back-EMF 10.08 V
    V, duty, i, tq = _stage([5.0, 5.0], [w_fast, w_fast], m)
    np.testing.assert_allclose(V, 12.0)
    np.testing.assert_allclose(duty, 1.0)
    np.testing.assert_allclose(i, (12.0 - 0.0112 * 30 * w_fast) / 2.18, rtol=1e-12)
    # a sagging supply: the limit follows it, the duty stays within [-1, 1]
    V, duty, _, _ = _stage([5.0, -5.0], [w_fast, -w_fast], m, supply=10.5)
    np.testing.assert_allclose(V, [10.5, -10.5])
    np.testing.assert_allclose(duty, [1.0, -1.0])
    # no supply (0, negative or NaN): zero voltage and duty, never a NaN
    for bad in (0.0, -3.0, float("nan")):
        V, duty, _, _ = _stage([0.5, -0.5], [1.0, 1.0], m, supply=bad)
        assert np.all(V == 0.0) and np.all(duty == 0.0), bad


def test_layouts_in_motors_json():
    spec = artifacts.load_json("motors.json")
    names = [p["name"] for p in spec["parameters"]]
    assert names == [mp.name for mp in act.MOTOR_PARAMS]
    keys = [p["name"] for p in spec["table"]]
    assert keys == ["resistance", "torque_constant", "back_emf_constant", "gear_ratio",
                    "rotor_inertia", "inductance", "voltage_max", "current_max", "viscous",
                    "coulomb"]
    # the mechanical keys are entries of p, the rest of m, at the indices the table gives
    pnames = [p["name"] for p in artifacts.load_json("parameters.json")["parameters"]]
    for rec in spec["table"]:
        where = pnames if rec["vector"] == "p" else names
        assert where[rec["index"]] == rec["name"]
    assert {r["name"] for r in spec["table"] if r["vector"] == "p"} == {"gear_ratio",
                                                                       "rotor_inertia"}
    assert [x["name"] for x in spec["state"]] == [*s.STATE_NAMES, "i_r", "i_l"]
    fn = artifacts.function("dynamics_motors")
    assert fn.size_in(0) == (len(spec["state"]), 1)
    assert fn.size_in(2) == (len(pnames), 1)
    assert fn.size_in(3) == (len(spec["parameters"]), 1)
    audit = spec["audit"]
    assert audit["torque_input_max_abs"] < 1e-25 * audit["torque_input_scale"]
    assert audit["energy_balance_max_abs_W"] < 1e-25 * audit["energy_balance_scale_W"]


def test_positive_voltage_drives_forward():
    m = m_vector()
    xdot = np.asarray(artifacts.function("dynamics_motors")(np.zeros(9), [6.0, 6.0], P_SMALL,
                                                            m)).ravel()
    assert xdot[7] > 0 and xdot[8] > 0  # currents rise
    x = np.zeros(9)
    x[7:] = 1.0
    xdot = np.asarray(artifacts.function("dynamics_motors")(x, [0.0, 0.0], P_SMALL, m)).ravel()
    assert xdot[5] > 0  # positive current accelerates forward
    x[7:] = [1.0, -1.0]
    xdot = np.asarray(artifacts.function("dynamics_motors")(x, [0.0, 0.0], P_SMALL, m)).ravel()
    assert xdot[6] > 0  # right faster than left turns left

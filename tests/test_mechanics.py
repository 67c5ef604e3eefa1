"""The derived equations of motion: energy, power balance, planar limit, Kane, equilibrium."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from conftest import random_params, random_states
from kane_reference import derive_kane
from sbtwr.core import artifacts
from sbtwr.derive.audit.engine import is_zero_symbolic
from sbtwr.derive.model import symbols as s
from scipy.integrate import solve_ivp


def test_energy_conserved_without_torque(p_table1):
    """(a) u = 0: total energy is conserved from a tilted, moving, turning state over 5 s."""
    dyn, energy = artifacts.function("dynamics"), artifacts.function("energy")
    x0 = np.array([0.0, 0.0, 0.2, 0.3, 0.5, 1.0, 0.8])
    u0 = np.zeros(2)

    def rhs(_t, x):
        return np.asarray(dyn(x, u0, p_table1)).ravel()

    sol = solve_ivp(rhs, (0.0, 5.0), x0, method="DOP853", rtol=1e-13, atol=1e-13,
                    dense_output=False, t_eval=np.linspace(0, 5, 101))
    assert sol.success
    e = np.array([float(energy(xk, p_table1)) for xk in sol.y.T])
    assert abs(sol.y[3]).max() > 1.0  # the robot really fell and swung: a demanding run
    drift = np.max(np.abs(e - e[0])) / abs(e[0])
    assert drift < 1e-9, drift


def test_power_balance_symbolic(model):
    """(b) dE/dt = sum over wheels of torque times spin rate relative to the body."""
    x = sp.Matrix(s.STATE)
    u = sp.Matrix(s.INPUT)
    xdot = model.f + model.g * u
    dE = (sp.Matrix([model.energy]).jacobian(x) * xdot)[0]
    power = s.tau_r * model.wheel_rates_relative[0] + s.tau_l * model.wheel_rates_relative[1]
    assert is_zero_symbolic(dE - power)
    # and it is not trivially true: a wrong sign on one wheel breaks it
    wrong = s.tau_r * model.wheel_rates_relative[0] - s.tau_l * model.wheel_rates_relative[1]
    assert not is_zero_symbolic(dE - wrong)


def test_power_balance_numeric(rng, p_table1):
    """(b) the same identity through the generated CasADi functions."""
    import casadi as ca

    dyn, energy = artifacts.function("dynamics"), artifacts.function("energy")
    xs = ca.SX.sym("x", 7)
    ps = ca.SX.sym("p", p_table1.size)
    grad = ca.Function("gradE", [xs, ps], [ca.gradient(energy(xs, ps), xs)])
    R, b = p_table1[3], p_table1[9]
    for x in random_states(rng, 50):
        u = rng.uniform(-20, 20, 2)
        de = float(ca.dot(grad(x, p_table1), dyn(x, u, p_table1)))
        om_a, v, om = x[4], x[5], x[6]
        power = u[0] * ((v + b * om) / R - om_a) + u[1] * ((v - b * om) / R - om_a)
        assert de == pytest.approx(power, rel=1e-10, abs=1e-10)


def _cart_pole():
    """Planar wheeled pendulum derived here by hand: coordinates (s, alpha)."""
    t = sp.Symbol("t")
    sq = sp.Function("sq")(t)
    al = sp.Function("al")(t)
    sd, ad = sq.diff(t), al.diff(t)
    # body: centre of mass at (s + c_z sin(alpha), c_z cos(alpha)) above the axle
    xg = sq + s.cz * sp.sin(al)
    zg = s.cz * sp.cos(al)
    T = (sp.Rational(1, 2) * s.Mb * (xg.diff(t) ** 2 + zg.diff(t) ** 2)
         + sp.Rational(1, 2) * s.Iyy * ad**2
         + 2 * (sp.Rational(1, 2) * s.Mw * sd**2 + sp.Rational(1, 2) * s.Iwa * (sd / s.R) ** 2))
    V = s.Mb * s.g * zg
    L = T - V
    C = s.tau_r + s.tau_l
    # virtual work of the motors: C (delta s / R - delta alpha)
    Q = {sq: C / s.R, al: -C}
    eqs = [sp.diff(L.diff(qd), t) - L.diff(q) - Q[q] for q, qd in ((sq, sd), (al, ad))]
    sdd, add = sp.symbols("sdd add")
    back = {al.diff(t, 2): add, sq.diff(t, 2): sdd}
    eqs = sp.Matrix([e.subs(back) for e in eqs]).subs({al: s.alpha, ad: s.omega_alpha, sd: s.v})
    acc = sp.Matrix([add, sdd])
    M = eqs.jacobian(acc)
    rhs = -(eqs - M * acc)
    sol = M.adjugate() * rhs / M.det()  # 2x2 linear system: Cramer's rule, no solve()
    return sol[0], sol[1]


def test_planar_case_is_the_cart_pole(model):
    """(c) with omega = 0 the pitch/forward rows equal an independently derived cart-pole."""
    a_dd, s_dd = _cart_pole()
    planar = {s.omega: 0}
    u = sp.Matrix(s.INPUT)
    rows = (model.f2 + model.g2 * u).xreplace(planar)
    assert is_zero_symbolic(rows[0] - a_dd)
    assert is_zero_symbolic(rows[1] - s_dd)


def test_upright_equilibrium_and_tilt_poles(model, p_table1):
    """(d) f2 = 0 at alpha = omega_alpha = 0 for any v, omega; one real pair of tilt poles."""
    upright = {s.alpha: 0, s.omega_alpha: 0}
    for k in range(3):
        assert sp.simplify(model.f2[k].xreplace(upright)) == 0
    import casadi as ca

    f = artifacts.function("f")
    xs = ca.SX.sym("x", 7)
    jac = ca.Function("A", [xs], [ca.jacobian(f(xs, p_table1), xs)])
    for v, om in ((0.0, 0.0), (0.8, 0.0), (0.5, 0.4), (-1.0, -0.6)):
        x0 = np.array([0.3, -0.2, 0.7, 0.0, 0.0, v, om])
        assert np.allclose(np.asarray(f(x0, p_table1)).ravel()[4:], 0.0, atol=1e-14)
        eig = np.linalg.eigvals(np.asarray(jac(x0)))
        nonzero = eig[np.abs(eig) > 1e-9]
        assert nonzero.size == 2, eig
        assert np.allclose(nonzero.imag, 0.0) and nonzero.real.min() < 0 < nonzero.real.max()
        assert nonzero.real.sum() == pytest.approx(0.0, abs=1e-9)


def test_lagrange_and_kane_agree(mech, rng, p_table1):
    """(h) Kane's method on the same bodies gives the same accelerations at random states."""
    km, kf = derive_kane()
    lag = sp.lambdify([s.STATE, s.INPUT, s.PARAM_SYMBOLS],
                      mech.mass.LUsolve(mech.forcing), "numpy")
    phi = sp.symbols("phi_r phi_l")
    kane = sp.lambdify([s.STATE, s.INPUT, s.PARAM_SYMBOLS, phi], [km, kf], "numpy")
    for x, p in zip(random_states(rng, 200), random_params(rng, 200, p_table1), strict=True):
        u = rng.uniform(-30, 30, 2)
        a_lag = np.asarray(lag(x, u, p), dtype=float).ravel()
        M6, F6 = (np.asarray(m, dtype=float) for m in kane(x, u, p, rng.uniform(-3, 3, 2)))
        a_kane = np.linalg.solve(M6, F6.ravel())[:3]
        np.testing.assert_allclose(a_lag, a_kane, rtol=1e-12, atol=1e-12)

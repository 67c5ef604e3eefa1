"""The derived Jacobians, sbtwr.linearize (a python-control StateSpace) and the LQR baseline."""

from __future__ import annotations

import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
import sbtwr
import sympy as sp
from conftest import random_params, random_states
from sbtwr.control import controllers, lqr
from sbtwr.core import artifacts
from sbtwr.derive.model import symbols as s
from sbtwr.derive.model.linear import jacobians_reference

BALANCE = ["alpha", "omega_alpha", "v", "omega"]


def test_generated_jacobians_equal_the_expanded_models_and_casadis_ad(model, rng, p_table1):
    """The chain rule through the compact solve equals differentiating the expanded form (2)
    symbolically, and CasADi's automatic differentiation of the generated dynamics."""

    fn = artifacts.function("jacobians")
    ref = [sp.lambdify([s.STATE, s.INPUT, s.PARAM_SYMBOLS], J, "numpy")
           for J in jacobians_reference(model)]
    x, u, p = ca.SX.sym("x", 7), ca.SX.sym("u", 2), ca.SX.sym("p", len(s.PARAMS))
    xdot = artifacts.function("dynamics")(x, u, p)
    ad = ca.Function("ad", [x, u, p], [ca.jacobian(xdot, x), ca.jacobian(xdot, u)])
    for xs, ps in zip(random_states(rng, 50), random_params(rng, 50, p_table1), strict=True):
        us = rng.uniform(-20, 20, 2)
        A, B = (np.asarray(m) for m in fn(xs, us, ps))
        for got, want in zip((A, B), (r(xs, us, ps) for r in ref), strict=True):
            np.testing.assert_allclose(got, np.asarray(want, dtype=float), rtol=1e-10,
                                       atol=1e-10)
        A2, B2 = (np.asarray(m) for m in ad(xs, us, ps))
        np.testing.assert_allclose(A, A2, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(B, B2, rtol=1e-10, atol=1e-10)


def test_linearize_returns_a_named_statespace_at_an_equilibrium():
    import control  # here, not at collection: python-control imports pyplot and scipy.signal

    sys_ = sbtwr.linearize(v=0.5, omega=0.3)
    assert isinstance(sys_, control.StateSpace)
    assert sys_.state_labels == ["x", "y", "theta", "alpha", "omega_alpha", "v", "omega"]
    assert sys_.input_labels == ["tau_r", "tau_l"] and sys_.A.shape == (7, 7)
    # the kinematic rows: x_dot = v cos(theta), y_dot = v sin(theta), theta_dot = omega
    assert sys_.A[1, 2] == pytest.approx(0.5) and sys_.A[0, 5] == pytest.approx(1.0)
    # the upright is unstable: one real eigenvalue sqrt(A[4,3]) > 0 of the pitch dynamics
    sub = sbtwr.linearize(states=BALANCE)
    assert sub.A.shape == (4, 4) and sub.B.shape == (4, 2)
    assert max(np.linalg.eigvals(sub.A).real) == pytest.approx(np.sqrt(sub.A[1, 0]))
    # equal torques only pitch and drive, opposite torques only turn
    assert sub.B[3, 0] == pytest.approx(-sub.B[3, 1]) and sub.B[2, 0] == pytest.approx(
        sub.B[2, 1])
    # at the operating point the rates of the balanced states are zero with u0 = 0
    xdot = np.asarray(artifacts.function("dynamics")(sys_.x0, sys_.u0,
                                                     sbtwr.load_parameters().vector()))
    assert np.allclose(xdot.ravel()[3:], 0.0)


def test_linearize_matches_finite_differences_of_the_simulated_plant():
    p = sbtwr.load_parameters({**sbtwr.load_parameters().as_dict(), "Mb": 50.0})
    sys_ = sbtwr.linearize(0.2, -0.4, p)
    f = artifacts.function("dynamics")
    h = 1e-6
    for k in range(7):
        dx = np.zeros(7)
        dx[k] = h
        fd = (np.asarray(f(sys_.x0 + dx, sys_.u0, p.vector())) -
              np.asarray(f(sys_.x0 - dx, sys_.u0, p.vector()))).ravel() / (2 * h)
        np.testing.assert_allclose(sys_.A[:, k], fd, rtol=1e-6, atol=1e-6)


def test_linearize_refuses_bad_input():
    with pytest.raises(sbtwr.InputError, match="states = \\['alpah'\\]: must be state names"):
        sbtwr.linearize(states=["alpah"])
    with pytest.raises(sbtwr.InputError, match="v = nan: must be a finite number"):
        sbtwr.linearize(v=float("nan"))
    with pytest.raises(sbtwr.InputError, match="params"):
        sbtwr.linearize(params=[1.0, 2.0])


def test_lqr_gains_are_control_lqr_on_the_linearisation_and_stabilise_it():
    import control

    ctl = controllers.load("lqr")
    g = dict(zip(ctl.gain_names, ctl.gains(), strict=True))
    sub = sbtwr.linearize(states=BALANCE)
    Q = np.diag([g[f"q_{z}"] for z in BALANCE])
    K, _, _ = control.lqr(sub.A, sub.B, Q, g["r_tau"] * np.eye(2))
    got = np.array([[g[f"K_{u}_{z}"] for z in BALANCE] for u in ("tau_r", "tau_l")])
    np.testing.assert_array_equal(got, K)  # control.lqr's computation, call for call
    assert max(np.linalg.eigvals(sub.A - sub.B @ got).real) < -1.0
    # designed on the controller's model: another body mass gives other gains
    p = sbtwr.load_parameters({**sbtwr.load_parameters().as_dict(), "Mb": 35.0}).vector()
    assert not np.allclose(ctl.gains(p=p), ctl.gains())


def test_lqr_design_does_not_import_python_control():
    """A run with the LQR baseline designs its gains from ``linear_matrices``: python-control
    (a second and a half of start-up, with matplotlib.pyplot and scipy.signal) is not loaded."""
    code = ("import sys\nfrom sbtwr.control import controllers\n"
            "assert len(controllers.load('lqr').gains()) > 8\n"
            "assert 'control' not in sys.modules, 'the LQR design imported python-control'")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_lqr_weights_without_a_stabilising_design_are_an_input_error():
    """Found by the property tests: q_omega_alpha = 4e29 leaves the Riccati equation without
    a finite solution (scipy's LinAlgError); that is the user's input, one line."""
    with pytest.raises(sbtwr.InputError, match="lqr gains: its design has no stabilising "
                                               "solution"):
        controllers.load("lqr").gains({"q_omega_alpha": 4.0214323578136254e+29})


def test_lqr_gains_cannot_be_set_by_hand_and_weights_are_checked():
    with pytest.raises(sbtwr.InputError, match="K_tau_r_alpha = 1: lqr computes it"):
        controllers.check_gains("lqr", {"K_tau_r_alpha": 1})
    with pytest.raises(sbtwr.InputError, match="q_v = -1"):
        controllers.check_gains("lqr", {"q_v": -1})
    assert "lqr" in controllers.kinds()


def test_lqr_is_a_controller_kind_of_scenarios_and_tracks(tmp_path):
    sc = sbtwr.load_scenario({"base": "line", "duration": 8.0,
                              "controller": {"kind": "lqr", "gains": {"q_v": 500.0}}})
    res = sbtwr.run_scenario(sc)
    assert res.controller == "lqr" and res.status == "completed"
    assert res.gains["q_v"] == 500.0 and res.gain_set == "scenario"
    e2 = res.series("e2")
    assert abs(e2[-1]) < 0.5 * abs(e2[0])  # converging onto the line
    # the torque law is u = sat(-K (z - z_c)) with z_c = [0, 0, phi2, phi3]
    k = 2000
    K = np.array([[res.gains[f"K_{u}_{z}"] for z in BALANCE] for u in ("tau_r", "tau_l")])
    z = np.array([res.x[k, res.state_names.index(n)] for n in BALANCE])
    zc = np.array([0.0, 0.0, res.series("phi2")[k], res.series("phi3")[k]])
    np.testing.assert_allclose(res.u[k], -K @ (z - zc), rtol=1e-9, atol=1e-9)
    # as a variant of another controller's scenario it takes the gains it shares
    res8 = sbtwr.run_scenario(sbtwr.load_scenario("figure8", {"duration": 1.0}), "lqr")
    assert res8.gains["k1"] == 1.0 and res8.gain_set == "scenario"


def test_lqr_layout_is_complete():
    spec = lqr.spec()
    names = [g["name"] for g in spec["gains"]]
    assert len(names) == len(set(names)) == lqr.function().size1_in(3)
    assert spec["diag"] == list(lqr.DIAG) and lqr.function().size1_out(1) == len(lqr.DIAG)

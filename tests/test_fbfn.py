"""The FBFN-adaptive controller (Section IV): basis and Jacobians, update laws, the generated
function, boundedness over a long run, and the sliding conditions along a run."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import sympy as sp
from conftest import ProgramEvaluator
from sbtwr.control import controllers
from sbtwr.core import artifacts
from sbtwr.derive.audit.engine import is_zero_symbolic
from sbtwr.derive.control import fbfn as fb
from sbtwr.derive.control.adaptive import fbfn_program
from sbtwr.derive.control.kinematic import derive_kinematic, kappa
from sbtwr.derive.control.sliding import derive_sliding
from sbtwr.derive.model import symbols as s
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop
from sbtwr.studies import study


@pytest.fixture(scope="module")
def ctl():
    return controllers.load("fbfn")


@pytest.fixture(scope="module")
def adaptive(model):
    return fbfn_program(model, derive_kinematic(), derive_sliding(model))


def test_basis_and_jacobians_against_finite_differences(rng):
    d = 4
    z = sp.symbols("z0:4")
    c = sp.symbols("c0:4")
    w = sp.Symbol("w", positive=True)
    phi = fb.basis(z, c, w)
    A, B = fb.jacobians(phi, c, w)
    f_phi = sp.lambdify([z, c, w], phi)
    f_A = sp.lambdify([z, c, w], A)
    f_B = sp.lambdify([z, c, w], B)
    h = 1e-6
    for _ in range(50):
        zz, cc, ww = rng.uniform(-1, 1, d), rng.uniform(-1, 1, d), rng.uniform(0.2, 3)
        assert f_phi(zz, cc, ww) == pytest.approx(np.exp(-ww * np.sum((zz - cc) ** 2)))
        for j in range(d):
            e = np.eye(d)[j] * h
            fd = (f_phi(zz, cc + e, ww) - f_phi(zz, cc - e, ww)) / (2 * h)
            assert f_A(zz, cc, ww)[j] == pytest.approx(fd, rel=1e-6, abs=1e-9)
        fd = (f_phi(zz, cc, ww + h) - f_phi(zz, cc, ww - h)) / (2 * h)
        assert f_B(zz, cc, ww) == pytest.approx(fd, rel=1e-6, abs=1e-9)


def test_update_laws_leave_only_the_robust_and_error_terms():
    laws = fb.derive_update_laws(s.S1)
    rest = fb.Delta_sym * s.S1 * fb.eps_star - s.K_s1 * s.S1 * s.sw_1 - s.K_s2 * s.S1**2
    assert is_zero_symbolic(laws.V_dot - rest)
    # realisable: no ideal (tilde) quantity in any law
    for law in (laws.W_rate, laws.C_rate, laws.w_rate):
        assert not law.has(fb.W_tld, fb.W_star, fb.C_tld, fb.w_tld)


def _numpy_step(ctl, x, ref, p, gains, theta):
    """theta_next by hand: Gaussian basis, finite-difference Jacobians, projected Euler step."""
    g = dict(zip(ctl.gain_names, gains, strict=True))
    _, _, diag = ctl.step(x, ref, p, gains, theta)
    dn = list(ctl.diag_names)
    n = controllers.spec(ctl.name)["n_rules"]
    # Delta_p from the controller's diag; Delta_y = g23 = R b / G_alpha of the nominal model
    delta_y = float(np.asarray(artifacts.function("decoupled")(x, p)[1])[2, 1])
    out = []
    off = 0
    for name, d, surface, delta, lam in (
        ("p", 4, "S1", diag[dn.index("Delta_p")], ("lambda_Wp", "lambda_Cp", "lambda_wp")),
        ("y", 5, "S_eta", delta_y, ("lambda_Wy", "lambda_Cy", "lambda_wy")),
    ):
        W = theta[off:off + n]
        C = theta[off + n: off + n + n * d].reshape(n, d)
        w = theta[off + n + n * d: off + n * (d + 2)]
        off += n * (d + 2)
        sig = np.array([g[f"sigma_{name}{j + 1}"] for j in range(d)])
        zz = np.array(_network_inputs(ctl, x, ref, gains, diag, name)) / sig

        def basis(C, w, zz=zz):
            return np.exp(-w * np.sum((zz - C) ** 2, axis=1))

        phi = basis(C, w)
        k = g["dt"] * delta * diag[dn.index(surface)]
        h = 1e-7
        A = np.zeros((n, d))
        for j in range(d):
            e = np.zeros(d)
            e[j] = h
            A[:, j] = (basis(C + e, w) - basis(C - e, w)) / (2 * h)
        B = (basis(C, w + h) - basis(C, w - h)) / (2 * h)
        Wn = np.clip(W + g[lam[0]] * k * phi, -g["W_max"], g["W_max"])
        Cn = np.clip(C + g[lam[1]] * k * W[:, None] * A, -g["c_max"], g["c_max"])
        wn = np.clip(w + g[lam[2]] * k * W * B, g["width_min"], g["width_max"])
        out += [Wn, Cn.ravel(), wn]
    return np.concatenate(out)


@functools.cache
def _kinematic():
    return derive_kinematic()


def _network_inputs(ctl, x, ref, gains, diag, name):
    """(alpha, omega_alpha, theta_dot, phi2_dot) or (alpha, omega_alpha, theta_dot, v,
    phi3_dot), with phi2_dot and phi3_dot evaluated from the SymPy kinematic law."""
    kin = _kinematic()
    g = dict(zip(ctl.gain_names, gains, strict=True))
    dn = list(ctl.diag_names)
    vals = {s.e1: diag[dn.index("e1")], s.e2: diag[dn.index("e2")], s.e3: diag[dn.index("e3")],
            s.v: x[5], s.omega: x[6], s.v_r: ref[3],
            s.omega_r: ref[4], s.dv_r: ref[5], s.domega_r: ref[6]}
    vals.update({gn.symbol: g[gn.name] for gn in s.GAINS})
    vals[kappa] = float(kin.heading_gain.xreplace(vals))
    if name == "p":
        return [x[3], x[4], x[6], float(kin.dphi2.xreplace(vals))]
    return [x[3], x[4], x[6], x[5], float(kin.dphi3.xreplace(vals))]


def test_generated_update_is_the_projected_euler_step(ctl, rng, p_table1):
    gains = ctl.gains({"lambda_Wp": 400.0, "lambda_Cp": 400.0, "lambda_wp": 400.0,
                       "lambda_Wy": 100.0, "lambda_Cy": 100.0, "lambda_wy": 100.0})
    theta0 = controllers.initial_theta(ctl)
    for _ in range(5):
        x = np.array([0.1, -0.2, 0.3, rng.uniform(-0.1, 0.1), rng.uniform(-0.5, 0.5),
                      rng.uniform(0, 0.8), rng.uniform(-0.4, 0.4)])
        ref = np.array([x[0] + 0.2, x[1] - 0.1, x[2] + 0.1, 0.5, 0.2, 0.1, -0.05])
        theta = theta0 + rng.normal(0, 0.05, theta0.size)
        _, th_next, _ = ctl.step(x, ref, p_table1, gains, theta)
        want = _numpy_step(ctl, x, ref, p_table1, gains, theta)
        np.testing.assert_allclose(th_next, want, rtol=1e-6, atol=1e-9)
        assert np.max(np.abs(th_next - theta)) > 1e-6  # the step really moved something


def test_casadi_fbfn_equals_the_sympy_program(adaptive, ctl, rng, p_table1):
    law = ProgramEvaluator(adaptive.program)
    g = ctl.gains()
    theta0 = controllers.initial_theta(ctl)
    np.testing.assert_allclose(theta0, adaptive.theta0)
    for _ in range(300):
        x = np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(-0.4, 0.4, 2),
                            rng.uniform(-1, 1, 2)])
        ref = x + rng.uniform(-0.5, 0.5, 7)
        theta = theta0 + rng.normal(0, 0.1, theta0.size)
        got = ctl.step(x, ref, p_table1, g, theta)
        want = [o.ravel() for o in law(x, ref, p_table1, g, theta)]
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("name", ["circle_payload", "figure8_payload", "line_friction"])
def test_sliding_variables_decrease_along_a_run(name):
    """S^2/2 decreases at every step outside the boundary layer where the torques are not
    saturated (the Lyapunov argument assumes the commanded torque is applied)."""
    sc = scenarios.load(name)
    res = study.run_variant(sc, "fbfn")
    assert res.metrics["status"] == "completed"
    dn = list(res.diag_names)
    free = np.all(np.abs(res.u[:-1]) < sc.sim.torque_limit - 1e-9, axis=1)
    checked = 0
    for sname, width in (("S1", 0.05), ("S_eta", 0.05)):
        S = res.diag[:, dn.index(sname)]
        outside = (np.abs(S[:-1]) > width) & free
        assert np.all(S[1:][outside] ** 2 < S[:-1][outside] ** 2), sname
        checked += int(outside.sum())
    assert checked > 0  # the runs do leave the boundary layer: the check is not vacuous


def test_parameters_bounded_and_widths_positive_over_300_s(ctl):
    """300 s of the circle with a payload, rates 1e6 x the paper's (far past useful)."""
    sc = scenarios.load("circle_payload").with_changes(duration=300.0)
    res = study.run_variant(sc, "fbfn", study.rates(1e6))
    assert res.metrics["status"] == "completed"
    g = res.gains
    assert g["lambda_Wp"] == pytest.approx(0.04e6)  # the paper's rate times 1e6
    th = res.theta
    assert th.shape[0] > 5000 and np.all(np.isfinite(th))

    def group(*names):
        return np.concatenate([th[:, ctl.theta_index(n)] for n in names], axis=1)

    W, C, w = group("W_p", "W_y"), group("c_p", "c_y"), group("omega_p", "omega_y")
    assert W.shape[1] + C.shape[1] + w.shape[1] == ctl.n_theta
    assert np.abs(W).max() <= g["W_max"] and np.abs(C).max() <= g["c_max"]
    assert w.min() >= g["width_min"] > 0 and w.max() <= g["width_max"]
    assert np.abs(W[-1] - W[0]).max() > 0.1  # it did adapt


def test_residual_network_learns_the_unmodelled_friction():
    """At a fast rate the residual network's output settles at the friction torque the
    nominal model lacks: 2 c v / R on a straight line at v = 0.5 m/s (c = 1 N m s/rad)."""
    sc = scenarios.load("line_friction")
    res = study.run_variant(sc, "fbfn:nominal_weight=1",
                            {**study.layer_gains(1.0), **study.rates(1e4)})
    assert res.gains["nominal_weight"] == 1.0 and res.gains["phi_s"] == 1.0
    dn = list(res.diag_names)
    learned = res.diag[-5000:, dn.index("fhat_p")] - res.diag[-5000:, dn.index("f_p_nominal")]
    friction = 2 * sc.friction * 0.5 / sc.plant["R"]
    assert np.mean(learned) == pytest.approx(-friction, rel=0.05)


def test_comparison_under_the_payload_step_is_computed():
    rows = study.comparison(["circle_payload"])
    st = study.bundled_adaptive()
    labels = {(r["phi"], r["variant"]) for r in rows}
    layered = [v for v in st["variants"] if study.has_layer(v.controller)]
    # a controller without a boundary layer (the LQR baseline) runs once, phi None
    assert labels == {(phi, v.label) for phi in (0.05, 1.0) for v in layered} | {
        (None, v.label) for v in st["variants"] if v not in layered}
    assert {r["controller"] for r in rows} == {"smc", "fbfn", "lqr"}
    for r in rows:
        for k in ("rms_position_error_m", "final_position_error_m", "max_abs_alpha_rad",
                  "control_effort_n2m2s"):
            assert np.isfinite(r[k])
    # the ideal controller really was told the payload: its model differs from the nominal run
    ideal = next(r for r in rows if r["variant"] == "smc:model=plant" and r["phi"] == 1.0)
    nominal = next(r for r in rows if r["variant"] == "smc" and r["phi"] == 1.0)
    assert ideal["control_effort_n2m2s"] != nominal["control_effort_n2m2s"]
    assert "weights_max_abs_change" in next(r for r in rows if r["variant"] == "fbfn")


def test_theta_logging(ctl):
    sc = scenarios.load("circle").with_changes(duration=1.0)
    p = sc.plant.vector()
    res = ClosedLoop(ctl, sc.sim).run(sc.x0, sc.reference_samples(), p, p, ctl.gains(),
                                      controllers.initial_theta(ctl), theta_every=100)
    assert res.theta.shape == (11, ctl.n_theta)
    np.testing.assert_allclose(res.theta_t, np.arange(11) * 0.1)
    np.testing.assert_array_equal(res.theta[0], controllers.initial_theta(ctl))

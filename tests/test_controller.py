"""The sliding-mode controller: CasADi vs SymPy, the sliding conditions, Lyapunov, singular
points, and the sliding-surface check."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from c_support import random_inputs
from conftest import ProgramEvaluator
from sbtwr.control import controllers
from sbtwr.control.surface import zero_dynamics
from sbtwr.core import artifacts, layout
from sbtwr.derive.audit.engine import is_zero_symbolic
from sbtwr.derive.control.kinematic import (
    derive_kinematic,
    kappa,
    paper_lyapunov_rate_regularised,
    paper_phi3_regularised,
)
from sbtwr.derive.control.laws import controller_program
from sbtwr.derive.control.sliding import derive_sliding
from sbtwr.derive.model import symbols as s

N = 1000


@pytest.fixture(scope="module")
def kin():
    return derive_kinematic()


@pytest.fixture(scope="module")
def program(model, kin):
    return controller_program(model, kin, derive_sliding(model))


@pytest.fixture(scope="module")
def ctl():
    return controllers.load("smc")


def test_casadi_controller_equals_the_sympy_law(program, ctl, rng, p_table1):
    """CasADi ``controller`` == the SymPy law (the same Program, inlined) at 1000 states."""
    law = ProgramEvaluator(program)
    x, ref, p, g = random_inputs(rng, N, p_table1, ctl.gains())
    g[:, -1] = 1e6  # no torque saturation: compare the laws themselves
    for k in range(N):
        u_c, d_c = (np.asarray(o).ravel() for o in ctl.function(x[k], ref[k], p[k], g[k]))
        u_s, d_s = (o.ravel() for o in law(x[k], ref[k], p[k], g[k]))
        np.testing.assert_allclose(u_c, u_s, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(d_c, d_s, rtol=1e-10, atol=1e-10)


def _surface_rates(ctl: controllers.Controller):
    """S1_dot and S_eta_dot along the generated model under the controller's own torques."""
    dyn = artifacts.function("dynamics")
    x, ref = ca.SX.sym("x", 7), ca.SX.sym("ref", 7)
    p, g = ca.SX.sym("p", len(layout.parameters())), ca.SX.sym("g", len(ctl.gain_names))
    u, diag = ctl.function(x, ref, p, g)
    xdot = dyn(x, u, p)
    # reference rates: (8) for the pose, v_r_dot for v_r; the controller reads omega_r only
    # through phi3, whose rate needs omega_r_dot too.
    ref_dot = ca.vertcat(ref[3] * ca.cos(ref[2]), ref[3] * ca.sin(ref[2]), ref[4], ref[5],
                         ref[6], 0, 0)
    names = ctl.diag_names
    out = []
    for name in ("S1", "S_eta"):
        S = diag[names.index(name)]
        out.append(ca.jtimes(S, x, xdot) + ca.jtimes(S, ref, ref_dot))
    return ca.Function("rates", [x, ref, p, g], [*out, diag])


def test_laws_satisfy_their_sliding_conditions(ctl, rng, p_table1):
    """S1_dot = -K_s1 sat(S1/phi_s) - K_s2 S1 and S_eta_dot likewise, along the model.

    This checks phi2_dot, phi3_dot (chain rule through (12)), the solved laws, the torque split
    (3) and the model entries together. The one deviation is the regularised 1/Delta_p: the
    implemented C_theta is rho times the exact one, rho = Delta_p^2/(Delta_p^2 + eps^2), so
    S1_dot = rho * target + (1 - rho) * h with h = S1_dot at C_theta = 0 (exact identity).
    """
    rates = _surface_rates(ctl)
    dec = artifacts.function("decoupled")
    x, ref, p, g = random_inputs(rng, 300, p_table1, ctl.gains())
    gi = {n: i for i, n in enumerate(ctl.gain_names)}
    g[:, gi["tau_max"]] = 1e9
    checked = 0
    for k in range(300):
        s1_dot, se_dot, diag = (np.asarray(o).ravel() for o in rates(x[k], ref[k], p[k], g[k]))
        S1, Se = diag[ctl.diag_names.index("S1")], diag[ctl.diag_names.index("S_eta")]
        gk = dict(zip(ctl.gain_names, g[k], strict=True))
        want1 = -gk["K_s1"] * np.clip(S1 / gk["phi_s"], -1, 1) - gk["K_s2"] * S1
        wante = -gk["K_eta1"] * np.clip(Se / gk["phi_eta"], -1, 1) - gk["K_eta2"] * Se
        assert se_dot == pytest.approx(wante, rel=1e-9, abs=1e-9)
        B = np.asarray(dec(x[k], p[k])[1])
        delta_p = gk["r1"] * B[1, 0] + gk["r2"] * B[0, 0]
        rho = delta_p**2 / (delta_p**2 + gk["eps_delta"] ** 2)
        h = s1_dot - delta_p * diag[ctl.diag_names.index("C_theta")]
        assert s1_dot == pytest.approx(rho * want1 + (1 - rho) * h, rel=1e-9, abs=1e-9)
        if abs(delta_p) > 100 * gk["eps_delta"]:
            assert s1_dot == pytest.approx(want1, rel=1e-3, abs=1e-6)
        checked += 1
    assert checked == 300


def test_lyapunov_identity(kin):
    """The paper's design: V = (e1^2 + e2^2 + ebar3^2)/2 under (15) with k3: V_dot = -k1 e1^2
    - k2 ebar3^2."""
    target = -s.k1 * s.e1**2 - s.k2 * (s.e3 + s.k3 * s.e2) ** 2
    assert is_zero_symbolic(kin.lyapunov_rate - target)
    assert not is_zero_symbolic(kin.lyapunov_rate - (-s.k1 * s.e1**2 - s.k2 * s.e3**2))


def test_implemented_law_lyapunov_rate(kin):
    """The implemented law: V = (e1^2 + e2^2)/2 + (1 - cos e3)/k3^2, V_dot = -k1 e1^2 - kappa
    sin^2(e3)/k3^2 for any v_r, and the closed form of the law is as documented."""
    target = -s.k1 * s.e1**2 - kappa * sp.sin(s.e3) ** 2 / s.k3**2
    assert is_zero_symbolic(kin.law_lyapunov_rate - target)
    # recomputed here from (12), not taken from the derivation
    de1, de2, de3 = kin.error_rates
    V = (s.e1**2 + s.e2**2) / 2 + (1 - sp.cos(s.e3)) / s.k3**2
    law = {s.v: s.v_r * sp.cos(s.e3) + s.k1 * s.e1,
           s.omega: s.omega_r + kappa * sp.sin(s.e3) + s.k3**2 * s.v_r * s.e2}
    V_dot = sum((sp.diff(V, e) * d for e, d in zip((s.e1, s.e2, s.e3), (de1, de2, de3),
                                                  strict=True)), sp.Integer(0))
    assert is_zero_symbolic(V_dot.xreplace(law) - target)
    assert sp.expand(kin.law_phi3 - law[s.omega]) == 0
    assert sp.expand(kin.phi2 - law[s.v]) == 0
    assert sp.simplify(kin.heading_gain - sp.sqrt(s.k2**2 + s.k3**2 * s.v_r**2)) == 0


def test_implemented_law_is_periodic_in_e3(kin):
    """phi2, phi3 and their rates are unchanged by e3 -> e3 + 2 pi: no jump at e3 = +-pi."""
    for expr in (kin.phi2, kin.law_phi3, kin.dphi2, kin.dphi3, kin.V):
        shifted = expr.xreplace({s.e3: s.e3 + 2 * sp.pi})
        assert sp.simplify(sp.expand_trig(shifted - expr)) == 0
    # (15) is not: phi3 jumps by 2 pi k2 / (1 + k3 e1) across e3 = pi
    jump = (kin.phi3.xreplace({s.ebar3: kin.ebar3}).xreplace({s.e3: sp.pi})
            - kin.phi3.xreplace({s.ebar3: kin.ebar3}).xreplace({s.e3: -sp.pi}))
    assert sp.simplify(jump - 2 * sp.pi * s.k2 / (1 + s.k3 * s.e1)) == 0


def test_paper_regularised_lyapunov_rate(kin):
    """(15) as formerly implemented (regularised): its V_dot is the closed form below, whose
    last term is >= 0 for v_r < 0 near ebar3 = 0 (where e3 ~ -k3 e2, e2 sin e3 <= 0): the
    reason (15) does not track backwards."""
    eps_e3, eps_f, eps_den = sp.symbols("eps_e3 eps_f eps_den", positive=True)
    phi3 = paper_phi3_regularised(kin, eps_e3, eps_f, eps_den)
    rate = paper_lyapunov_rate_regularised(kin, phi3)
    d = 1 + s.k3 * s.e1
    rho = d**2 / (d**2 + eps_den**2)
    q = (eps_e3 * s.e2) ** 2 + eps_f**2
    last = s.v_r * s.e2 * sp.sin(s.e3) * (1 - rho * s.ebar3**2 / (s.ebar3**2 + q))
    documented = (-s.k1 * s.e1**2 - rho * s.k2 * s.ebar3**2
                  + (1 - rho) * s.ebar3 * (s.omega_r + s.k3 * s.v_r * sp.sin(s.e3)) + last)
    args = [s.e1, s.e2, s.e3, s.ebar3, s.v_r, s.omega_r, s.k1, s.k2, s.k3, eps_den, eps_e3,
            eps_f]
    f = sp.lambdify(args, rate - documented, "numpy")
    rng = np.random.default_rng(3)
    vals = rng.uniform(-1, 1, (12, 500))
    vals[6:] = np.abs(vals[6:]) + 0.05
    assert np.max(np.abs(f(*vals))) < 1e-12
    f_last = sp.lambdify(args, last, "numpy")
    e2 = np.linspace(0.05, 2.0, 40)
    on_manifold = [0.0, e2, -0.75 * e2, 0.0, -0.5, 0.0, 0.2, 0.3, 0.75, 0.01, 0.05, 1e-6]
    assert np.all(f_last(*on_manifold) > 0)


@pytest.mark.parametrize(
    ("e1", "e2", "e3"),
    [
        (0.1, 0.3, -0.75 * 0.3),  # (15)'s ebar3 = 0 with e2 sin(e3) != 0
        (-1 / 0.75, 0.2, 0.4),  # (15)'s 1 + k3 e1 = 0
        (-1 / 0.75, 0.3, -0.75 * 0.3),  # both at once
        (0.0, 0.0, 0.0),  # on the reference
        (0.0, 0.1, np.pi),  # facing against the reference
    ],
)
def test_controller_finite_and_bounded_at_former_singular_points(ctl, p_table1, e1, e2, e3):
    """Robot at the origin facing +X, so e = (x_r, y_r, theta_r); u and diag stay finite and
    |phi3| <= |omega_r| + kappa + k3^2 |v_r e2| (the law has no singular point)."""
    g = ctl.gains()
    gi = dict(zip(ctl.gain_names, g, strict=True))
    for v_r in (0.5, -0.5, 2.0, 0.0):
        ref = np.array([e1, e2, e3, v_r, 0.3, 0.1, -0.1])
        for x in (np.zeros(7), np.array([0, 0, 0, 0.1, -0.3, 0.4, 0.2])):
            u, _, diag = ctl.step(x, ref, p_table1, g)
            assert np.all(np.isfinite(u)) and np.all(np.isfinite(diag))
            phi3 = diag[ctl.diag_names.index("phi3")]
            kap = np.hypot(gi["k2"], gi["k3"] * v_r)
            bound = 0.3 + kap + gi["k3"] ** 2 * abs(v_r * e2)
            assert abs(phi3) <= bound * (1 + 1e-12)


def test_sliding_surface_stable_for_paper_gains(p_table1, ctl):
    gi = dict(zip(ctl.gain_names, ctl.gains(), strict=True))
    chk = zero_dynamics(p_table1, gi["r1"], gi["r2"], gi["k_alpha"])
    assert chk.stable and chk.delta_p < 0
    assert np.allclose(chk.eigenvalues, [-3.35057758 + 5.5822283j, -3.35057758 - 5.5822283j],
                       atol=1e-6)
    # a surface that weights tilt too little is unstable: the check can fail
    assert not zero_dynamics(p_table1, 1.0, 0.1, 2.0).stable


def test_report_has_the_surface_check_for_derived_and_printed():
    data = artifacts.load_json("model_check.json")["checks"]
    surf = data["Sliding-surface check (zero dynamics on S1 = 0)"]
    assert surf["derived_stable"] is True and surf["printed_stable"] is False
    assert data["Lyapunov check of the kinematic law (15)"]["lyapunov_identity_holds"] is True
    law = data["The implemented kinematic law (any sign of v_r, periodic in e3)"]
    assert law["lyapunov_identity_holds"] is True and law["periodic_in_e3"] is True
    assert law["denominators"] == ["kappa"]
    back = data["What (15) does with v_r < 0 and at e3 = +-pi"]
    assert back["spurious_equilibrium_e2_m"] == pytest.approx(-np.pi / 0.75)
    assert back["phi3_jump_at_pi_rad_s"] == pytest.approx(2 * np.pi * 0.3)


def test_bad_gains_are_named(ctl):
    with pytest.raises(controllers.GainError, match=r"^gains.k2 = -1\.0: must be a number > 0 "
                                                    r"\[1/s\]$"):
        ctl.gains({"k2": -1.0})
    with pytest.raises(controllers.GainError, match=r"gains.kk = 1.0: not a gain of smc; "
                                                    r"gains: k1, k2"):
        ctl.gains({"kk": 1.0})
    with pytest.raises(controllers.GainError, match=r"gains.phi_s = nan: not finite"):
        ctl.gains({"phi_s": float("nan")})
    with pytest.raises(controllers.GainError, match="did you mean 'k_alpha'"):
        ctl.gains({"k_alfa": 1.0})

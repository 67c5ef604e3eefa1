"""Robot-invariant learning rates (issue #11, item 4): the linearised adaptation loop, and
fbfn_rates against the controller it feeds."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from sbtwr.control import controllers
from sbtwr.core import artifacts
from sbtwr.derive.control import fbfn
from sbtwr.robot import motors, params

LAMBDAS = fbfn.LAMBDA_NAMES


def test_linearised_loop_has_the_derived_stiffness():
    rs = fbfn.derive_rate_scaling()
    K, kappa = fbfn.K_lin, rs.stiffness
    target = fbfn.s_lap**2 * (fbfn.s_lap**2 + K * fbfn.s_lap + kappa)
    assert sp.expand((fbfn.s_lap * sp.eye(4) - rs.matrix).det() - target) == 0  # the loop's
    assert sp.expand(rs.characteristic - target) == 0  # and the form written to generated/
    # kappa carries each rate with the square of what multiplies it in its law
    d, W = fbfn.Delta_sym, fbfn.W_hat
    assert sp.diff(kappa, fbfn.lam_W_sym) == d**2 * fbfn.Phi_hat**2
    assert sp.diff(kappa, fbfn.lam_C_sym) == d**2 * W**2 * fbfn.A_p**2
    assert sp.diff(kappa, fbfn.lam_w_sym) == d**2 * W**2 * fbfn.B_p**2


def _scales(p: np.ndarray, gains: np.ndarray, rho: np.ndarray):
    lam, sc = artifacts.function("fbfn_rates")(p, gains, rho)
    return np.asarray(lam).ravel(), np.asarray(sc).ravel()


def robots() -> dict[str, np.ndarray]:
    return {"table1": params.table_i().vector(),
            "hobby": params.load(motors.ROBOT_DIR / "hobby.toml").vector()}


def test_rates_round_trip_and_delta_is_the_controllers():
    """lambda = rho / Delta_0^2 (weights), rho / a^2 (centres, widths); Delta_p0 is the Delta_p
    the generated controller computes at the upright rest, F = a / |Delta_0|."""
    ctl = controllers.load("fbfn")
    g = ctl.gains()
    theta = controllers.initial_theta(ctl)
    rho = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    for p in robots().values():
        lam, sc = _scales(p, g, rho)
        dp, ap, fp, dy, ay, fy = sc
        np.testing.assert_allclose(lam * np.array([dp**2, ap**2, ap**2, dy**2, ay**2, ay**2]),
                                   rho, rtol=1e-12)
        np.testing.assert_allclose([fp, fy], [ap / abs(dp), ay / abs(dy)], rtol=1e-12)
        ref = np.zeros(7)
        _, _, diag = ctl.step(np.zeros(7), ref, p, g, theta)
        assert diag[ctl.diag_names.index("Delta_p")] == pytest.approx(dp, rel=1e-12)
        # the yaw gain at rest: the decoupled model's (6) entry for C_y
        _, B = artifacts.function("decoupled")(np.zeros(7), p)
        assert np.asarray(B)[2, 1] == pytest.approx(dy, rel=1e-12)
    spec = artifacts.load_json("learning_rates.json")["table1"]["scales"]
    _, sc = _scales(params.table_i().vector(), g, rho)
    np.testing.assert_allclose([spec[k] for k in ("Delta_p0", "a_p", "Delta_y0", "a_y")],
                               sc[[0, 1, 3, 4]], rtol=1e-12)


def _loop_eigs(lam: float, delta: float, k: float = 20.0, phi: float = 0.5) -> np.ndarray:
    """Eigenvalues of the linearised (S, W~) loop of one rule (the weights' part)."""
    A = np.array([[-k, delta * phi], [-lam * delta * phi, 0.0]])
    return np.sort_complex(np.linalg.eigvals(A))


def test_same_rho_same_loop_on_every_robot():
    """The paper's lambda give loops ~100x apart in frequency on Table I's and the hobby robot
    (Delta_0 ratio ~140 with the rotors in the model, ~1000 without); the same rho gives the
    same loop."""
    g = controllers.load("fbfn").gains()
    paper = g[[controllers.load("fbfn").gain_names.index(n) for n in LAMBDAS]]
    eig_paper, eig_rho = {}, {}
    for name, p in robots().items():
        lam, sc = _scales(p, g, np.full(6, fbfn.RHO_PROPOSED))
        eig_paper[name] = _loop_eigs(paper[0], sc[0])
        eig_rho[name] = _loop_eigs(lam[0], sc[0])
    np.testing.assert_allclose(eig_rho["table1"], eig_rho["hobby"], rtol=1e-10)
    kappa = {n: np.prod(e).real for n, e in eig_paper.items()}
    d0 = {n: _scales(p, g, np.full(6, fbfn.RHO_PROPOSED))[1][0] for n, p in robots().items()}
    # the loop's stiffness goes with Delta_0^2: (Delta_hobby / Delta_table1)^2 ~ 1e4
    assert kappa["hobby"] / kappa["table1"] == pytest.approx((d0["hobby"] / d0["table1"]) ** 2,
                                                             rel=1e-9)
    assert kappa["hobby"] / kappa["table1"] > 5e3


def test_proposal_recorded():
    prop = artifacts.load_json("learning_rates.json")["proposal"]
    assert prop["rho"] == fbfn.RHO_PROPOSED
    assert prop["initial_weights_in_F"]["p"] == pytest.approx(7.8e-5, rel=0.01)
    assert prop["initial_weights_in_F"]["y"] == pytest.approx(0.0104, rel=0.01)

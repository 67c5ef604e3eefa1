"""The steady-tilt relation (derive/model/steady.py): the generated ``steady`` function holds the
tilt
under the generated dynamics, and its closed form and slope are those derived."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from conftest import derived
from sbtwr.core import artifacts
from sbtwr.derive.model import symbols as s
from sbtwr.derive.model.steady import steady_relation


def test_steady_torques_hold_the_tilt(rng, p_table1):
    """At x = (0, 0, 0, alpha, 0, v, omega) the torques of ``steady`` give omega_alpha_dot = 0,
    v_dot = steady's v_dot and omega_dot = the requested yaw acceleration."""
    steady, dyn = artifacts.function("steady"), artifacts.function("dynamics")
    for _ in range(200):
        alpha, v, om, omd = rng.uniform(-0.5, 0.5), rng.uniform(-2, 2), rng.uniform(-2, 2), \
            rng.uniform(-3, 3)
        p = p_table1 * rng.uniform(0.7, 1.3, p_table1.size)
        vdot, tau = (np.asarray(o).ravel() for o in steady(alpha, v, om, omd, p))
        xdot = np.asarray(dyn([0, 0, 0, alpha, 0, v, om], tau, p)).ravel()
        assert xdot[4] == pytest.approx(0.0, abs=1e-9)
        assert xdot[5] == pytest.approx(vdot[0], rel=1e-9, abs=1e-9)
        assert xdot[6] == pytest.approx(omd, rel=1e-9, abs=1e-9)


def test_closed_form_and_slope(model, p_table1, tmp_path_factory, worker_id):
    rel = derived(tmp_path_factory, worker_id, "steady_relation", lambda: steady_relation(model))
    steady = artifacts.function("steady")
    f = sp.lambdify((s.alpha, s.omega), rel.acceleration.xreplace(s.TABLE_I), "math")
    for alpha, om in ((0.1, 0.0), (-0.3, 1.2), (0.2, -0.7)):
        assert float(steady(alpha, 0.4, om, 0.0, p_table1)[0]) == pytest.approx(f(alpha, om))
    slope = float(rel.slope.xreplace(s.TABLE_I))
    h = 1e-6
    fd = (float(steady(h, 0, 0, 0, p_table1)[0]) - float(steady(-h, 0, 0, 0, p_table1)[0])) / (
        2 * h)
    assert slope == pytest.approx(fd, rel=1e-7) and slope == pytest.approx(4.428, abs=1e-3)

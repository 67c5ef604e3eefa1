"""Odometry exact in float (issue #20 item 5): the generated C estimators in float and in double
fed the same samples of a robot that drives 1 km on a circle while turning 1,000 times agree
on the position within 1 mm (and on the heading within float's resolution of it).

The samples are those of an exact motion of the model: upright (alpha = 0, omega_alpha = 0),
v and omega constant, no torque (at alpha = 0 that is a solution of the derived dynamics: the
pitch and speed accelerations vanish), the IMU readings the generated sensor model gives, the
encoders the truncated wheel angles. The filters sample at 100 Hz (config dt) so that 50,000
steps cover the 500 s.
"""

from __future__ import annotations

import math

import c_support
import numpy as np
import pytest
from sbtwr.core import artifacts, layout
from sbtwr.estimation import estimators
from sbtwr.host_c import estimators as cest
from sbtwr.robot.params import table_i

pytestmark = pytest.mark.tools("cc")

V, TURNS, DISTANCE, DT = 2.0, 1000, 1000.0, 0.01  # m/s, turns, m, s


def drive(v: float = V, turns: int = TURNS, distance: float = DISTANCE, dt: float = DT):
    """(p, samples, pose, x0): the samples [u(2), gyro(3), accel(3), dphi(2)] of each step, the
    true final pose [x, y, theta] and the initial state."""
    p = table_i().vector()
    names = layout.parameters()
    R, b = p[names.index("R")], p[names.index("b")]
    duration = distance / v
    omega = 2 * math.pi * turns / duration
    n = round(duration / dt)
    x = np.array([0.0, 0.0, 0.0, 0.0, 0.0, v, omega])
    xdot = np.zeros(7)
    gyro, accel, _ = (np.asarray(a, dtype=float).ravel() for a in artifacts.function(
        "sensors")(x, xdot, p, np.array([0.0, 0.0, 0.10, 0.0]), np.zeros(2)))  # aligned IMU
    count = 2 * math.pi / 2048
    rates = np.asarray(artifacts.function("spin_rates")(x, p), dtype=float).ravel()
    assert rates == pytest.approx([(v + b * omega) / R, (v - b * omega) / R])
    k = np.arange(n + 1)[:, None]
    counts = np.floor(k * dt * rates[None, :] / count)
    dphi = np.diff(counts, axis=0) * count
    rows = np.hstack([np.zeros((n, 2)), np.tile(gyro, (n, 1)), np.tile(accel, (n, 1)), dphi])
    radius = v / omega
    theta = omega * duration
    pose = np.array([radius * math.sin(theta), radius * (1 - math.cos(theta)), theta])
    return p, rows, pose, x


def run(lib: cest.CEstimatorLibrary, p: np.ndarray, rows: np.ndarray, x0: np.ndarray
        ) -> np.ndarray:
    """The final estimate of x after stepping the EKF from x0 through ``rows`` (every step
    SBTWR_OK: nothing rejected for long, no re-initialisation)."""
    c = lib.estimator("ekf")
    est = estimators.load("ekf")
    cfg = est.config(dt=DT)
    st = c.new_state()
    assert c.init(st, p, cfg, x0) == 0
    mask = c.valid_mask(True, True)
    x = np.zeros(7)
    for r in rows:
        status, x = c.step(st, r[0:2], c.pack(gyro=r[2:5], accel=r[5:8], dphi=r[8:10]), mask)
        assert status == 0
    return x


@pytest.mark.slow
def test_float_odometry_equals_double_within_1_mm_after_1_km_and_1000_turns():
    c_support.cdir()
    p, rows, pose, x0 = drive()
    xf = run(cest.library("float"), p, rows, x0)
    xd = run(cest.library("double"), p, rows, x0)
    assert np.hypot(xf[0] - xd[0], xf[1] - xd[1]) < 1e-3, (xf[:3], xd[:3])
    assert abs(xf[2] - xd[2]) < 2e-3  # float's resolution at 6,283 rad is 4.9e-4 rad
    # and both followed the motion (the odometry is right, not only equal): the heading to a
    # few counts of the encoders' resolution, the position within a few cm of a 1 km drive
    assert abs(xd[2] - pose[2]) < 0.05 and np.hypot(*(xd[:2] - pose[:2])) < 0.05


def test_float_odometry_equals_double_on_a_short_fast_spin():
    """The same on 20 turns in 20 s (a small version of the test above, for every run)."""
    c_support.cdir()
    p, rows, pose, x0 = drive(v=1.0, turns=20, distance=20.0)
    xf = run(cest.library("float"), p, rows, x0)
    xd = run(cest.library("double"), p, rows, x0)
    assert np.hypot(xf[0] - xd[0], xf[1] - xd[1]) < 2e-5, (xf[:3], xd[:3])
    assert abs(xf[2] - xd[2]) < 2e-5
    assert abs(xd[2] - pose[2]) < 0.05

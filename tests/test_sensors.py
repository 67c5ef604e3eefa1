"""The derived sensor models (``derive/model/sensor_models.py``, generated ``sensors``,
``spin_rates``)
against a trajectory of the generated ``dynamics`` differentiated numerically.

The trajectory: 0.6 s from a turning, rolling, pitching state under smooth torques, integrated
by scipy's DOP853 at rtol 1e-12 with dense output. The reference quantities are computed from
geometry alone (numpy, not the derivation): the mount point's world position
p_M = [x, y, R] + Rz(theta) Ry(alpha) m and the body's rotation Rz(theta) Ry(alpha), twice and
once differentiated by central differences (h = 1e-4 s: truncation ~h^2 * 10 ~ 1e-7, rounding
~1e-16 / h^2 ~ 1e-8 of the positions).
"""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr.core import artifacts

scipy_integrate = pytest.importorskip("scipy.integrate")

MOUNT = np.array([0.03, -0.02, 0.10])
#: the generated sensors' mount input: the position and an aligned IMU (pitch_offset 0)
MOUNTING = np.r_[MOUNT, 0.0]
H = 1e-4
G = np.array([0.0, 0.0, 9.81])


def _rot(theta: float, alpha: float) -> np.ndarray:
    cz, sz, cy, sy = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    return rz @ ry


def _torque(t: float) -> np.ndarray:
    return np.array([3.0 * np.sin(7 * t) + 1.0, -2.0 * np.cos(5 * t) + 0.5])


@pytest.fixture(scope="module")
def trajectory(p_table1):
    dyn, rates = artifacts.function("dynamics"), artifacts.function("spin_rates")

    def rhs(t, z):
        x = z[:7]
        return np.concatenate([np.asarray(dyn(x, _torque(t), p_table1)).ravel(),
                               np.asarray(rates(x, p_table1)).ravel()])

    z0 = np.array([0.2, -0.1, 0.3, 0.05, -0.2, 0.4, 0.6, 1.0, -0.5])
    sol = scipy_integrate.solve_ivp(rhs, (0.0, 0.6), z0, method="DOP853", rtol=1e-12,
                                    atol=1e-12, dense_output=True)
    assert sol.success
    return sol.sol, rhs


def _mount_position(z: np.ndarray, R: float) -> np.ndarray:
    return np.array([z[0], z[1], R]) + _rot(z[2], z[3]) @ MOUNT


@pytest.mark.parametrize("t", [0.1, 0.25, 0.4, 0.55])
def test_accelerometer_is_the_numerically_differentiated_specific_force(trajectory, p_table1,
                                                                         t):
    sol, rhs = trajectory
    R = p_table1[3]
    pm = [_mount_position(sol(t + k * H), R) for k in (-1, 0, 1)]
    acc_world = (pm[2] - 2 * pm[1] + pm[0]) / H**2
    z = sol(t)
    expected = _rot(z[2], z[3]).T @ (acc_world + G)
    xdot = rhs(t, z)[:7]
    _, accel, _ = artifacts.function("sensors")(z[:7], xdot, p_table1, MOUNTING, z[7:])
    accel = np.asarray(accel).ravel()
    assert np.max(np.abs(accel - expected)) < 1e-5 * (1 + np.max(np.abs(expected)))
    # the test is sharp: the model without its lever-arm terms (mount at the axle) is far off
    _, at_axle, _ = artifacts.function("sensors")(z[:7], xdot, p_table1, np.zeros(4), z[7:])
    assert np.max(np.abs(np.asarray(at_axle).ravel() - expected)) > 1e-2


@pytest.mark.parametrize("t", [0.1, 0.3, 0.5])
def test_gyro_is_the_body_rate_of_the_differentiated_rotation(trajectory, p_table1, t):
    sol, rhs = trajectory
    z = sol(t)
    rot = _rot(z[2], z[3])
    drot = (_rot(*sol(t + H)[2:4]) - _rot(*sol(t - H)[2:4])) / (2 * H)
    skew = rot.T @ drot  # body-frame angular velocity, as a skew matrix
    expected = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
    gyro, _, _ = artifacts.function("sensors")(z[:7], rhs(t, z)[:7], p_table1, MOUNTING, z[7:])
    assert np.max(np.abs(np.asarray(gyro).ravel() - expected)) < 1e-6


def test_encoders_roll_without_slipping(trajectory, p_table1):
    """Each wheel centre's path length is R times its spin (integrated spin_rates), and the
    encoder reads the spin minus the body's pitch."""
    sol, rhs = trajectory
    R, b = p_table1[3], p_table1[9]
    ts = np.linspace(0.0, 0.6, 6001)
    zs = sol(ts)
    for side, sign, row in (("right", -1.0, 7), ("left", 1.0, 8)):
        cx = zs[0] - sign * b * np.sin(zs[2])
        cy = zs[1] + sign * b * np.cos(zs[2])
        speed = np.hypot(np.gradient(cx, ts), np.gradient(cy, ts))
        forward = np.sign(np.gradient(zs[row], ts))
        path = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] * forward[1:]
                                                       + speed[:-1] * forward[:-1])
                                                * np.diff(ts))])
        assert np.max(np.abs(path - R * (zs[row] - zs[row][0]))) < 1e-5, side
    z = sol(0.3)
    _, _, wheel = artifacts.function("sensors")(z[:7], rhs(0.3, z)[:7], p_table1, MOUNTING,
                                                 z[7:])
    assert np.allclose(np.asarray(wheel).ravel(), z[7:] - z[3], atol=1e-15)


@pytest.mark.parametrize("delta", [0.05, -0.2])
def test_a_pitch_offset_turns_the_imu_axes_about_the_axle(trajectory, p_table1, delta):
    """imu.pitch_offset: the gyro and the specific force in the IMU's axes, the body's turned
    by delta about y (a vector's components r_I = R_y(delta)^T r_B); the encoders unchanged."""
    sol, rhs = trajectory
    z = sol(0.5)
    xdot = rhs(0.5, z)[:7]
    fn = artifacts.function("sensors")
    body = [np.asarray(v).ravel() for v in fn(z[:7], xdot, p_table1, MOUNTING, z[7:])]
    imu = [np.asarray(v).ravel() for v in fn(z[:7], xdot, p_table1, np.r_[MOUNT, delta],
                                             z[7:])]
    c, s = np.cos(delta), np.sin(delta)
    turn = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    np.testing.assert_allclose(imu[0], turn @ body[0], atol=1e-12)
    np.testing.assert_allclose(imu[1], turn @ body[1], atol=1e-12)
    np.testing.assert_array_equal(imu[2], body[2])
    # the static specific force (g up the world) seen at a tilt alpha reads as a tilt
    # alpha + delta in the IMU's axes
    assert abs(imu[1][0] - body[1][0]) > 1e-3

"""The robot's sensors, derived from the frames and points of ``derive.model.mechanics``.

* gyro: the body's angular velocity in N, in body axes (B): ``B.ang_vel_in(N)``;
* accelerometer: the specific force at the IMU's mount point M, in body axes: the acceleration
  of M in N (``a2pt_theory`` from the axle midpoint P, whose acceleration follows from the
  rolling constraints) minus the acceleration of gravity (-g N.z), so it holds v_dot, the
  centripetal terms v omega, omega_alpha^2, omega^2, the angular accelerations alpha_ddot and
  omega_dot times the lever arm, and g;
* encoders: each wheel's angle relative to the body about the axle, phi_r - alpha and
  phi_l - alpha (the motor's stator is on the body). Its rate is ``WR.ang_vel_in(B)``; the
  derivation checks that it is the time derivative of phi - alpha.

The mount is given in the body frame from the axle midpoint, m = [m_x, m_y, m_z] (x forward, y
left, z up the body), in metres, with the IMU's misalignment about the axle, ``pitch_offset``
(rad): the IMU's axes I are the body's turned by pitch_offset about B.y (``B.orientnew``), and
the generated ``sensors`` give the gyro and the specific force in I axes (``I.dcm(B)`` times
the body-axis readings; at pitch_offset = 0 they are the body-axis ones). The estimators'
measurement models use the body-axis readings of ``SensorModel`` (an aligned IMU).
The accelerations of the speeds, nu_dot = x_dot[4:7], are an
argument (the simulator and the estimator get them from ``dynamics``), so the accelerometer
model is exact for any plant, including one with friction or a changed payload.

The wheel angles are not in the 7-state x: the simulator carries the absolute wheel angles
phi = [phi_r, phi_l] (the mechanics' coordinates q[4], q[5]) as two more plant states and
integrates their rates ``spin_rates`` = [(v + b omega)/R, (v - b omega)/R] (the null-space
speeds of ``derive.model.mechanics``) with the same RK4 as x.

Generated functions (``sensor_programs``):

    sensors(x[7], xdot[7], p[13], mount[4], phi[2]) -> (gyro[3], accel[3], wheel[2])
    spin_rates(x[7], p[13]) -> (phidot[2])
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp
from sympy.physics import mechanics as me

from ..codegen.program import Arg, Out, Program
from ..functions import P, X
from . import symbols as s
from .mechanics import Mechanics

SOURCE = "derive/model/sensor_models.py (sensor_model, sensor_programs)"

m_x, m_y, m_z = s.IMU_MOUNT
MOUNT_SYMBOLS: tuple[sp.Symbol, ...] = s.IMU_MOUNT
#: The IMU's misalignment about the axle (rad): its axes are the body's turned about B.y.
PITCH_OFFSET = sp.Symbol("pitch_offset", real=True)
XDOT_SYMBOLS: tuple[sp.Symbol, ...] = (
    *sp.symbols("xdot ydot thetadot alphadot", real=True),
    s.omega_alpha_dot, s.v_dot, s.omega_dot)

XDOT = Arg("xdot", XDOT_SYMBOLS,
           "state derivative from dynamics (only its last three entries, nu_dot, are used)")
MOUNT = Arg("mount", (*MOUNT_SYMBOLS, PITCH_OFFSET),
            "IMU mounting: position in the body frame from the axle midpoint [m_x, m_y, m_z] "
            "(m), misalignment about the axle pitch_offset (rad)")
PHI = Arg("phi", (s.phi_r, s.phi_l),
          "absolute wheel angles [phi_r, phi_l] (rad), integrated from spin_rates")

GYRO_NAMES = ("gyro_x", "gyro_y", "gyro_z")
ACCEL_NAMES = ("accel_x", "accel_y", "accel_z")
WHEEL_NAMES = ("wheel_r", "wheel_l")


@dataclass(frozen=True)
class SensorModel:
    """The sensor models in plain symbols (state, nu_dot, parameters, mount, phi)."""

    gyro: sp.Matrix  # 3x1 (rad/s), body axes
    accel: sp.Matrix  # 3x1 (m/s^2), specific force at the mount, body axes
    wheel: sp.Matrix  # 2x1 (rad), wheel angle relative to the body
    spin_rates: sp.Matrix  # 2x1 (rad/s), absolute wheel spin rates d(phi)/dt
    wheel_rates_relative: sp.Matrix  # 2x1 (rad/s), d(wheel)/dt
    imu_axes: sp.Matrix  # 3x3, body-axis components to the IMU's (turned by PITCH_OFFSET)


def _tidy(e: sp.Expr) -> sp.Expr:
    return sp.trigsimp(sp.expand(e))


def sensor_model(mech: Mechanics) -> SensorModel:
    """Derive gyro, accelerometer and encoders from ``mech.kinematics``."""
    k = mech.kinematics
    if k is None:
        raise ValueError("the Mechanics carries no kinematics (use derive_lagrange())")
    N, A, B = k.N, k.A, k.B
    t = me.dynamicsymbols._t
    omega_b = B.ang_vel_in(N)
    gyro = sp.Matrix([omega_b.dot(B.x), omega_b.dot(B.y), omega_b.dot(B.z)])

    M = k.P.locatenew("M", m_x * B.x + m_y * B.y + m_z * B.z)
    k.P.set_acc(N, k.P.vel(N).dt(N))
    acc = M.a2pt_theory(k.P, N, B)
    specific = acc + s.g * N.z  # a - (gravity acceleration -g N.z)
    accel = sp.Matrix([specific.dot(B.x), specific.dot(B.y), specific.dot(B.z)])

    rel_rates = []
    for wheel, q_wheel in ((k.WR, k.q[4]), (k.WL, k.q[5])):
        rate = wheel.ang_vel_in(B).dot(A.y)
        if sp.simplify(rate - (q_wheel - k.q[3]).diff(t)) != 0:
            raise RuntimeError("the wheel's rate relative to the body is not d(phi - alpha)/dt")
        rel_rates.append(rate)
    wheel = sp.Matrix([s.phi_r - s.alpha, s.phi_l - s.alpha])

    def plain(m: sp.Matrix) -> sp.Matrix:
        return m.applyfunc(lambda e: _tidy(k.plainify(e)))

    rates = sp.Matrix([mech.speeds[4], mech.speeds[5]])
    rel = plain(sp.Matrix(rel_rates))
    if (rel - sp.Matrix(mech.wheel_rates_relative)).applyfunc(sp.simplify) != sp.zeros(2, 1):
        raise RuntimeError("relative wheel rates disagree with derive.mechanics")
    imu_axes = B.orientnew("I", "Axis", (PITCH_OFFSET, B.y)).dcm(B)
    return SensorModel(plain(gyro), plain(accel), wheel, rates.applyfunc(_tidy), rel, imu_axes)


def _for_code(m: sp.Matrix) -> sp.Matrix:
    # sin(2 alpha) -> 2 sin(alpha) cos(alpha): one pair of trigonometric calls in the code.
    return m.applyfunc(lambda e: sp.expand(sp.expand_trig(e)))


def sensor_programs(model: SensorModel) -> list[Program]:
    """``sensors`` and ``spin_rates`` as Programs (module docstring). The IMU's turn multiplies
    the body-axis readings unexpanded (cos(d) r_x - sin(d) r_z, ...): at pitch_offset = 0 the
    readings are bit for bit the body-axis ones."""
    return [
        Program("sensors", (X, XDOT, P, MOUNT, PHI),
                (Out("gyro", model.imu_axes * _for_code(model.gyro),
                     "body angular velocity in the IMU's axes [" + ", ".join(GYRO_NAMES) +
                     "] (rad/s)"),
                 Out("accel", model.imu_axes * _for_code(model.accel),
                     "specific force at the mount in the IMU's axes [" +
                     ", ".join(ACCEL_NAMES) + "] (m/s^2)"),
                 Out("wheel", model.wheel,
                     "wheel angles relative to the body [" + ", ".join(WHEEL_NAMES) +
                     "] (rad)")),
                doc="ideal IMU and encoder readings, derived from the mechanics' frames",
                source=SOURCE, title="sensor models"),
        Program("spin_rates", (X, P),
                (Out("phidot", model.spin_rates,
                     "absolute wheel spin rates [phidot_r, phidot_l] (rad/s)"),),
                doc="rates of the wheel angles phi (rolling constraints), for the simulator",
                source=SOURCE, title="wheel spin rates"),
    ]

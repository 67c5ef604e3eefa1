"""State estimators derived from the same model as the plant and the controllers (issue #10).

Both estimators have one signature (their layouts are in ``generated/estimators.json``):

    <name>(est[E], u[2], gyro[3], accel[3], dphi[2], valid[2], p[N_PARAMS], config[C])
        -> (est_next[E], xhat[7])
    <name>_init(x0[7], config[C]) -> (est[E])

est is the estimator's whole state (caller-owned in C), xhat = est_next[0:7] the estimate of
x = [x, y, theta, alpha, omega_alpha, v, omega] the controllers take. u is the torque applied over
the last period (what the firmware commanded, after its delay), gyro and accel the IMU sample in
body axes, dphi the increments of the two encoders' angles (relative to the body) since their
last delivered sample (from integer counter differences, so nothing grows without bound), valid
= [imu, encoders] (1 delivered, 0 missing: that group is then not used, prediction only), p the
nominal model. One step predicts over config[dt] and fuses the samples taken at its end.

``ekf`` (the default): an extended Kalman filter on s = [alpha, omega_alpha, v, omega, e_r, e_l,
b_y, b_z, d_tau]:

* process model: the derived dynamics, omega_alpha_dot, v_dot, omega_dot = f2 + g2 (u + d_tau
  [1, 1]) (``derive.functions.compact_model``), alpha_dot = omega_alpha, e_dot = the wheels'
  rates relative to the body (``derive.model.sensor_models``), biases and d_tau random walks;
  Euler over
  dt. d_tau is a torque disturbance on each wheel (friction, a motor constant off, a payload's
  moment): without it a torque the model does not know would be explained by a wrong tilt
  through the accelerometer model. e_r, e_l are the
  wheel angles minus the angle last measured: each encoder increment is subtracted from them
  (exact), so they stay within a count and the float build never adds small increments to a
  large angle. The Jacobian F = I + dt df/ds is derived symbolically (forward mode through the
  model's steps) and P_pred = F P F^T + Q is generated entry by entry over its nonzero terms
  (the sparsity of F), as PX4's ekf2 does.
* measurements: the registry ``derive.estimation.measurements`` (one entry each, with its gate
  and its sample's full-scale range; ``derive.estimation.robust``): gyro_y = omega_alpha + b_y
  and gyro_z = omega cos(alpha) + b_z (``derive.model.sensor_models``); accel_x = the derived
  specific force at the mount, with nu_dot from the same model evaluation; each encoder's
  residual e in [0, 1 count) (floor quantisation: mean half a count, variance count^2/12).
  Sequential scalar updates linearised
  at the prediction (equivalent to the batch update), each in the Joseph form
  P+ = P - K c^T - c K^T with c = P h^T - (S/2) K, which is (I - K h) P (I - K h)^T + K r K^T
  expanded (valid for any gain, first-order insensitive to rounding in K) and symmetric by
  construction: only the upper triangle is stored.
* health and recovery: ``derive.estimation.ekf``'s docstring (gates, range checks, the
  covariance's L D L^T pivots, re-initialisation after an error or ``reject_limit`` steps in a
  row with a rejected sample).
* position and heading: odometry (kept float-exact: ``derive.estimation.odometry``). With
  rolling, heading and path length are functions of the wheel angles,
  theta - theta0 = R (phi_r - phi_l) / (2 b) and s = R (phi_r + phi_l) / 2 with
  phi = (angle relative to the body) + alpha (``derive.model.sensor_models``). Each step adds
  the increments of the estimated wheel angles (measured increment + change of the residual e)
  and of alpha, so x, y, theta carry the filter's corrections and drift only by the residuals'
  error (a fraction of a count) and not by integrated speed errors (the study reports the
  drift).
* the roll gyro's bias b_x (roll is not in the model; gyro_x = -omega sin(alpha) + b_x) by a
  first-order low-pass of gyro_x + omega sin(alpha).
* accel_y (centripetal v omega) is not fused: the encoders and gyro_z give v and omega better.

``cf``: a complementary filter with odometry, the cheap alternative (an IMU sample out of its
full-scale range is treated as missing; no gates, no re-initialisation): alpha from the gyro above
1/tau_tilt and from the accelerometer's gravity direction below it, the pitch and yaw biases by
integrators, v and omega from critically damped trackers on the encoder residuals.
"""

from __future__ import annotations

import sympy as sp

from ..codegen.program import Arg, Out, Program
from ..model import symbols as s
from ..model.forms import Model
from ..model.sensor_models import SensorModel
from . import odometry
from .common import SOURCE, X0, Estimator, select, settings, step_args
from .ekf import ekf
from .measurements import valid_of, z_of
from .robust import Steps, in_range

__all__ = ["Estimator", "cf", "ekf", "estimators"]


def cf(model: Model, sensors: SensorModel) -> Estimator:
    """The complementary filter with odometry (module docstring): fixed gains, no covariance.

    * tilt: alpha_g = alpha + dt (gyro_y - b_y); the accelerometer's tilt
      alpha_a = atan2(-(accel_x - v_dot), accel_z) with v_dot the encoder tracker's speed change
      (the static specific force is g [-sin(alpha), 0, cos(alpha)], ``derive.model.sensor_models``);
      alpha = alpha_g + (dt / tau_tilt) (alpha_a - alpha_g); the bias integrates the same error,
      b_y -= dt (alpha_a - alpha_g) / (tau_tilt tau_bias) (a PI complementary filter).
    * speed: a critically damped tracker (bandwidth w) on the mean encoder residual e_m (the
      mean relative wheel angle minus its last measurement, rate v / R - omega_alpha): e_m +=
      2 w dt r, v += R w^2 dt r, r = count/2 - e_m.
    * yaw: omega = (gyro_z - b_z) / cos(alpha); the same tracker on the differential residual
      e_d (rate b omega / R) gives omega_enc, and b_z += dt (omega - omega_enc) / tau_bias.
    """
    cfg = settings(s.CF_SETTINGS)
    dt = cfg["dt"]
    b_y, b_z, b_x, e_m, e_d, w_enc = sp.symbols("b_y b_z b_x e_m e_d omega_enc", real=True)
    est_syms = (*s.STATE, b_y, b_z, b_x, e_m, e_d, w_enc, *odometry.SYMBOLS)
    est_names = (*s.STATE_NAMES, "b_y", "b_z", "b_x", "e_m", "e_d", "omega_enc",
                 *odometry.NAMES)
    EST = Arg("est", est_syms, "CF state: " + ", ".join(est_names))
    CONFIG = Arg("config", tuple(cfg.values()), "CF settings (estimators.json 'config')")
    dphi_r, dphi_l = z_of("dphi")
    valid_enc = valid_of("encoders")
    R, b = s.R, s.b
    q = cfg["enc_resolution"]
    w = cfg["wheel_bandwidth"]
    st = Steps()
    # an IMU sample with a component beyond its full-scale range is treated as missing
    g_ok, (gx, gy, gz) = in_range(st, "gyro", z_of("gyro"), cfg["gyro_range"], valid_of("imu"))
    a_ok, (ax, _, az) = in_range(st, "accel", z_of("accel"), cfg["accel_range"],
                                 valid_of("imu"))
    valid_imu = st.add("imu_ok", g_ok * a_ok)
    # encoder trackers
    rel = sensors.wheel_rates_relative
    mean_rate = sp.expand((rel[0] + rel[1]) / 2)
    diff_rate = sp.expand((rel[0] - rel[1]) / 2)
    em_p = st.add("em_pred", e_m + dt * mean_rate - (dphi_r + dphi_l) / 2)
    ed_p = st.add("ed_pred", e_d + dt * diff_rate.xreplace({s.omega: w_enc})
                  - (dphi_r - dphi_l) / 2)
    r_m = st.add("r_m", q / 2 - em_p)
    r_d = st.add("r_d", -ed_p)
    em_n = select(valid_enc, em_p + 2 * w * dt * r_m, e_m + dt * mean_rate)
    ed_n = select(valid_enc, ed_p + 2 * w * dt * r_d,
                   e_d + dt * diff_rate.xreplace({s.omega: w_enc}))
    v_n = st.add("v_next", select(valid_enc, s.v + R * w**2 * dt * r_m, s.v))
    w_enc_n = st.add("omega_enc_next",
                     select(valid_enc, w_enc + (R / b) * w**2 * dt * r_d, w_enc))
    # tilt and pitch rate
    om_a = st.add("om_a", gy - b_y)
    alpha_g = st.add("alpha_gyro", s.alpha + dt * om_a)
    vdot = st.add("vdot_enc", (v_n - s.v) / dt)
    alpha_a = st.add("alpha_acc", sp.atan2(-(ax - vdot), az))
    err = st.add("tilt_error", alpha_a - alpha_g)
    alpha_n = select(valid_imu, alpha_g + dt / cfg["tau_tilt"] * err,
                      s.alpha + dt * s.omega_alpha)
    by_n = select(valid_imu, b_y - dt * err / (cfg["tau_tilt"] * cfg["tau_bias"]), b_y)
    om_a_n = select(valid_imu, om_a, s.omega_alpha)
    # yaw rate
    om = st.add("om_gyro", (gz - b_z) / sp.cos(alpha_g))
    om_n = select(valid_imu, om, s.omega)
    bz_n = select(valid_imu, b_z + dt * (om - w_enc_n) / cfg["tau_bias"], b_z)
    bx_n = select(valid_imu, b_x + dt / cfg["tau_bias_x"] * (gx + om * sp.sin(alpha_g) - b_x),
                   b_x)
    em_n, ed_n, alpha_n = (st.add(n_, e) for n_, e in (("em_next", em_n), ("ed_next", ed_n),
                                                         ("alpha_next", alpha_n)))
    shift_m = select(valid_enc, (dphi_r + dphi_l) / 2, 0)
    shift_d = select(valid_enc, (dphi_r - dphi_l) / 2, 0)
    dw_m, dw_d = shift_m + em_n - e_m, shift_d + ed_n - e_d
    pose, parts = odometry.step(st, dw_m + dw_d, dw_m - dw_d, alpha_n - s.alpha)
    est_next = [*pose, alpha_n, om_a_n, v_n, om_n, by_n, bz_n, bx_n, em_n, ed_n, w_enc_n,
                *parts]
    step, init = _cf_programs(EST, CONFIG, st, est_next, q)
    return Estimator(step, init, est_names, s.CF_SETTINGS, (), len(est_names),
                     "complementary filter (tilt, PI on the gyro bias), encoder trackers, "
                     "odometry")


def _cf_programs(est: Arg, config: Arg, st: Steps, est_next: list[sp.Expr], q: sp.Expr
                 ) -> tuple[Program, Program]:
    """The CF's step and init Programs (``cf``)."""
    step = Program(
        "cf", step_args(est, config),
        (Out("est_next", sp.Matrix(est_next), "the CF state after the step"),
         Out("xhat", sp.Matrix(est_next[:7]),
             "estimate [x, y, theta, alpha, omega_alpha, v, omega]")),
        tuple(st.items),
        doc="complementary filter (tilt) with encoder trackers and odometry",
        source=f"{SOURCE}/filters.py (cf)", title="complementary filter with odometry")
    init_est = [*X0.symbols, 0, 0, 0, q / 2, 0, X0.symbols[6],
                *odometry.initial(*X0.symbols[:3])]
    init = Program("cf_init", (X0, config),
                   (Out("est", sp.Matrix(init_est), "the CF state at x0"),),
                   doc="initial CF state", source=f"{SOURCE}/filters.py (cf)",
                   title="CF initial state")
    return step, init


def estimators(model: Model, sensors: SensorModel) -> list[Estimator]:
    """Every estimator, the default (ekf) first."""
    return [ekf(model, sensors), cf(model, sensors)]

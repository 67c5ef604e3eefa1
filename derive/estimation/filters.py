"""State estimators derived from the same model as the plant and the controllers (issue #10).

Both estimators have one signature (their layouts are in ``generated/estimators.json``):

    <name>(est[E], u[2], gyro[3], accel[3], dphi[2], valid[2], p[13], config[C])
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
* measurements: gyro_y = omega_alpha + b_y and gyro_z = omega cos(alpha) + b_z
  (``derive.model.sensor_models``); accel_x, accel_z = the derived specific force at the mount, with
  nu_dot from the same model evaluation; each encoder's residual e in [0, 1 count) (floor
  quantisation: mean half a count, variance count^2/12). Sequential scalar updates linearised
  at the prediction (equivalent to the batch update), each in the Joseph form
  P+ = P - K c^T - c K^T with c = P h^T - (S/2) K, which is (I - K h) P (I - K h)^T + K r K^T
  expanded (valid for any gain, first-order insensitive to rounding in K) and symmetric by
  construction: only the upper triangle is stored.
* position and heading: odometry. With rolling, heading and path length are functions of the
  wheel angles, theta - theta0 = R (phi_r - phi_l) / (2 b) and s = R (phi_r + phi_l) / 2 with
  phi = (angle relative to the body) + alpha (``derive.model.sensor_models``). Each step adds the
  increments of the estimated wheel angles (measured increment + change of the residual e)
  and of alpha, so x, y, theta carry the filter's corrections and drift only by the residuals'
  error (a fraction of a count) and not by integrated speed errors (the study reports the
  drift).
* the roll gyro's bias b_x (roll is not in the model; gyro_x = -omega sin(alpha) + b_x) by a
  first-order low-pass of gyro_x + omega sin(alpha).
* accel_y (centripetal v omega) is not fused: the encoders and gyro_z give v and omega better.

``cf``: a complementary filter with odometry, the cheap alternative: alpha from the gyro above
1/tau_tilt and from the accelerometer's gravity direction below it, the pitch and yaw biases by
integrators, v and omega from critically damped trackers on the encoder residuals.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from ..codegen.program import Arg, Out, Program
from ..functions import P, U, compact_model
from ..model import symbols as s
from ..model.forms import Model
from ..model.sensor_models import SensorModel

SOURCE = "derive/estimation/filters.py"

GYRO = Arg("gyro", sp.symbols("gyro_x gyro_y gyro_z", real=True),
           "gyro sample in body axes [gyro_x, gyro_y, gyro_z] (rad/s)")
ACCEL = Arg("accel", sp.symbols("accel_x accel_y accel_z", real=True),
            "accelerometer sample in body axes [accel_x, accel_y, accel_z] (m/s^2)")
DPHI = Arg("dphi", sp.symbols("dphi_r dphi_l", real=True),
           "encoder angle increments since the last delivered sample [dphi_r, dphi_l] (rad)")
VALID = Arg("valid", sp.symbols("valid_imu valid_enc", real=True),
            "sample delivered [imu, encoders] (1.0) or missing (0.0)")
X0 = Arg("x0", sp.symbols("x0_x x0_y x0_theta x0_alpha x0_omega_alpha x0_v x0_omega",
                          real=True),
         "initial estimate of x [x, y, theta, alpha, omega_alpha, v, omega]")

EKF_FILTER = ("alpha", "omega_alpha", "v", "e_m", "b_y", "d_tau", "b_ax", "omega", "e_d", "b_z")
#: The covariance's blocks (indices into EKF_FILTER): pitch and forward motion, yaw.
EKF_BLOCKS = ((0, 1, 2, 3, 4, 5, 6), (7, 8, 9))


@dataclass(frozen=True)
class Estimator:
    """One derived estimator: its step and init Programs and its layouts."""

    step: Program
    init: Program
    est_names: tuple[str, ...]
    settings: tuple[s.Gain, ...]
    covariance: tuple[tuple[str, ...], ...]  # blocks of states with a covariance (cf: none)
    covariance_offset: int  # index in est of the first block's packed upper triangle
    summary: str

    @property
    def name(self) -> str:
        return self.step.name

    def layout(self) -> dict[str, object]:
        """The estimator's entry of ``generated/estimators.json``."""
        return {
            "signature": self.step.signature,
            "init": self.init.signature,
            "summary": self.summary,
            "est": list(self.est_names),
            "xhat": list(self.est_names[:7]),
            "config": [{"index": i, "name": g.name, "default": g.default, "unit": g.unit,
                        "positive": g.positive, "source": g.source}
                       for i, g in enumerate(self.settings)],
            "covariance": {"blocks": [list(b) for b in self.covariance],
                           "offset": self.covariance_offset,
                           "packing": "each block's upper triangle row by row, blocks in order; "
                                      "no covariance between blocks"},
            "valid": ["imu", "encoders"],
        }


def packed_index(i: int, j: int, n: int) -> int:
    """Index of P[i, j] (any order) in the upper triangle of an n x n matrix, row by row."""
    if i > j:
        i, j = j, i
    return i * n - i * (i - 1) // 2 + (j - i)


def forward_derivatives(steps: Sequence[tuple[sp.Symbol, sp.Expr]], wrt: Sequence[sp.Symbol],
                        tag: str) -> tuple[list[tuple[sp.Symbol, sp.Expr]],
                                           dict[tuple[sp.Symbol, sp.Symbol], sp.Expr]]:
    """Forward-mode derivatives of every step symbol with respect to ``wrt``.

    Returns new steps (``d<tag>_<step>_<var>``, only the nonzero ones) and a map (step, var)
    -> derivative (a new symbol or 0). The chain rule runs over the step symbols, so shared
    intermediates (the mass matrix, its determinant) are differentiated once.
    """
    deriv: dict[tuple[sp.Symbol, sp.Symbol], sp.Expr] = {}
    out: list[tuple[sp.Symbol, sp.Expr]] = []
    for sym, expr in steps:
        deps = [y for y in expr.free_symbols if any((y, v) in deriv for v in wrt)]
        deps.sort(key=lambda y: y.name)
        for var in wrt:
            d = sp.diff(expr, var) + sp.Add(*(sp.diff(expr, y) * deriv[(y, var)]
                                              for y in deps if deriv[(y, var)] != 0))
            if d == 0:
                deriv[(sym, var)] = sp.Integer(0)
            else:
                dsym = sp.Symbol(f"d{tag}_{sym.name}_{var.name}", real=True)
                out.append((dsym, d))
                deriv[(sym, var)] = dsym
    return out, deriv


def total_derivative(expr: sp.Expr, var: sp.Symbol,
                     deriv: dict[tuple[sp.Symbol, sp.Symbol], sp.Expr]) -> sp.Expr:
    """d expr / d var with the step symbols' derivatives of ``forward_derivatives``."""
    deps = sorted((y for y in expr.free_symbols if (y, var) in deriv), key=lambda y: y.name)
    return sp.diff(expr, var) + sp.Add(*(sp.diff(expr, y) * deriv[(y, var)] for y in deps))


def _settings(gains: Sequence[s.Gain]) -> dict[str, sp.Symbol]:
    return {g.name: g.symbol for g in gains}


def _select(flag: sp.Symbol, yes: sp.Expr, no: sp.Expr) -> sp.Expr:
    return yes if yes == no else sp.Piecewise((yes, flag > sp.Rational(1, 2)), (no, True))


class _Steps:
    """An ordered list of assignments with fresh, readable symbols."""

    def __init__(self) -> None:
        self.items: list[tuple[sp.Symbol, sp.Expr]] = []

    def add(self, name: str, expr: sp.Expr) -> sp.Expr:
        """``name := expr``; returns the symbol (or the expression itself if it is atomic)."""
        if expr.is_Atom:
            return expr
        sym = sp.Symbol(name, real=True)
        self.items.append((sym, expr))
        return sym


def _scalar_update(st: _Steps, tag: str, s_cur: list[sp.Expr], s_lin: list[sp.Expr],
                   Pm: dict[tuple[int, int], sp.Expr], H: list[sp.Expr], z: sp.Expr,
                   h_lin: sp.Expr, r: sp.Expr) -> tuple[list[sp.Expr],
                                                         dict[tuple[int, int], sp.Expr]]:
    """One scalar measurement z = h(s) + noise (variance r), h linearised at s_lin:
    h(s) ~ h_lin + H (s - s_lin); Joseph form (module docstring). Pm holds the stored entries
    (i <= j) of P; an entry it lacks is structurally zero and stays so."""
    n = len(s_cur)
    nz = [k for k in range(n) if H[k] != 0]

    def P(i: int, j: int) -> sp.Expr:
        return Pm.get((min(i, j), max(i, j)), sp.Integer(0))

    pht = [st.add(f"PHt_{tag}_{i}", sp.Add(*(P(i, k) * H[k] for k in nz))) for i in range(n)]
    S = st.add(f"S_{tag}", sp.Add(*(H[k] * pht[k] for k in nz)) + r)
    inv_s = st.add(f"invS_{tag}", 1 / S)
    K = [st.add(f"K_{tag}_{i}", pht[i] * inv_s) for i in range(n)]
    c = [st.add(f"c_{tag}_{i}", pht[i] - sp.Rational(1, 2) * S * K[i]) for i in range(n)]
    y = st.add(f"y_{tag}", z - h_lin - sp.Add(*(H[k] * (s_cur[k] - s_lin[k]) for k in nz)))
    s_new = [st.add(f"s_{tag}_{i}", s_cur[i] + K[i] * y) for i in range(n)]
    P_new = {(i, j): st.add(f"P_{tag}_{i}_{j}", P(i, j) - K[i] * c[j] - c[i] * K[j])
             for (i, j) in Pm}
    return s_new, P_new


def _odometry(st: _Steps, dw_r: sp.Expr, dw_l: sp.Expr, d_alpha: sp.Expr,
              cfg: dict[str, sp.Symbol]) -> list[sp.Expr]:
    """x, y, theta after the step from the increments of the wheel angles relative to the body
    (dw_r, dw_l) and of alpha (module docstring): theta += (R_r dphi_r - R_l dphi_l) / (2 b),
    path ds = (R_r dphi_r + R_l dphi_l) / 2 along the midpoint heading, dphi = dw + d_alpha
    (derive.sensors: the encoders read phi - alpha), R_r = R + d_radius_right, R_l = R +
    d_radius_left, b = p's b + d_half_track (the config's odometry settings, [odometry]).

    Written as p's R times the increments plus the radii's differences times theirs: with the
    differences 0 the second terms are exactly 0 and the EKF's odometry is bit for bit p's
    (checked at random points; the complementary filter's within one rounding: the common-
    subexpression pass regroups a sum of its increments)."""
    dr_r, dr_l = cfg["d_radius_right"], cfg["d_radius_left"]
    half_track = s.b + cfg["d_half_track"]
    dphi_r, dphi_l = dw_r + d_alpha, dw_l + d_alpha
    dth = st.add("odo_dtheta", s.R * (dw_r - dw_l) / (2 * half_track)
                 + (dr_r * dphi_r - dr_l * dphi_l) / (2 * half_track))
    ds = st.add("odo_ds", s.R * ((dw_r + dw_l) / 2 + d_alpha)
                + (dr_r * dphi_r + dr_l * dphi_l) / 2)
    th_mid = s.theta + dth / 2
    return [st.add("odo_x", s.x + ds * sp.cos(th_mid)),
            st.add("odo_y", s.y + ds * sp.sin(th_mid)),
            st.add("odo_theta", s.theta + dth)]


def ekf(model: Model, sensors: SensorModel) -> Estimator:
    """The extended Kalman filter (module docstring), derived."""
    cfg = _settings(s.EKF_SETTINGS)
    dt = cfg["dt"]
    n = len(EKF_FILTER)
    e_m, e_d, b_y, b_z, b_x, d_tau, b_ax = sp.symbols("e_m e_d b_y b_z b_x d_tau b_ax",
                                                     real=True)
    filt = [s.alpha, s.omega_alpha, s.v, e_m, b_y, d_tau, b_ax, s.omega, e_d, b_z]
    ix = {name: i for i, name in enumerate(EKF_FILTER)}
    block = {i: b for b, members in enumerate(EKF_BLOCKS) for i in members}
    pairs = [(i, j) for i in range(n) for j in range(i, n) if block[i] == block[j]]
    P_syms = {(i, j): sp.Symbol(f"P_{EKF_FILTER[i]}_{EKF_FILTER[j]}", real=True)
              for i, j in pairs}
    means = (*s.STATE, e_m, e_d, b_y, b_z, d_tau, b_ax, b_x)
    est_syms = (*means, *(P_syms[k] for k in pairs))
    EST = Arg("est", est_syms, "EKF state: " + ", ".join(map(str, means)) +
              ", then P's blocks (upper triangles, row by row)")
    CONFIG = Arg("config", tuple(cfg.values()), "EKF settings (estimators.json 'config')")
    u = sp.Matrix(s.INPUT)

    # -- the model at the previous estimate: nu_dot and its Jacobian ---------------------
    cm = compact_model(model)
    st = _Steps()
    st.items += list(cm.steps)
    # the torque at the wheels: the commanded one plus the estimated disturbance on each
    nu_dot = cm.f2 + cm.g2 * (u + sp.Matrix([d_tau, d_tau]))
    acc = (s.omega_alpha_dot, s.v_dot, s.omega_dot)
    st.items += [(acc[i], sp.expand(nu_dot[i])) for i in range(3)]
    wrt = [s.alpha, s.omega_alpha, s.v, s.omega, d_tau]  # what the model depends on
    dsteps, deriv = forward_derivatives(st.items, wrt, "f")
    st.items += dsteps
    rel = sensors.wheel_rates_relative
    rates = {s.alpha: s.omega_alpha, s.omega_alpha: acc[0], s.v: acc[1], s.omega: acc[2],
             e_m: sp.expand((rel[0] + rel[1]) / 2), e_d: sp.expand((rel[0] - rel[1]) / 2)}
    f_s = [rates.get(sym, sp.Integer(0)) for sym in filt]
    J = [[total_derivative(f_s[i], filt[k], deriv) if filt[k] in wrt else sp.Integer(0)
          for k in range(n)] for i in range(n)]

    # -- prediction -----------------------------------------------------------------------
    dphi_r, dphi_l = DPHI.symbols
    valid_imu, valid_enc = VALID.symbols
    # a missing encoder sample shifts nothing (its dphi is not used)
    shift = [sp.Integer(0)] * n
    shift[ix["e_m"]] = _select(valid_enc, (dphi_r + dphi_l) / 2, 0)
    shift[ix["e_d"]] = _select(valid_enc, (dphi_r - dphi_l) / 2, 0)
    s_pred = [st.add(f"pred_{EKF_FILTER[i]}", filt[i] + dt * f_s[i] - shift[i])
              for i in range(n)]

    def Pf(i: int, j: int) -> sp.Expr:
        return P_syms.get((min(i, j), max(i, j)), sp.Integer(0))

    M = {(i, j): st.add(f"JP_{i}_{j}", sp.Add(*(J[i][k] * Pf(k, j) for k in range(n)
                                                if J[i][k] != 0)))
         for i in range(n) for j in range(n)}
    noise = {"omega_alpha": cfg["q_pitch"], "v": cfg["q_speed"], "omega": cfg["q_yaw"],
             "e_m": cfg["q_slip"], "e_d": cfg["q_slip"], "b_y": cfg["q_bias"],
             "b_z": cfg["q_bias"], "d_tau": cfg["q_dist"], "b_ax": cfg["q_accel_bias"]}
    P_pred = {}
    for i, j in pairs:  # F P F^T + Q over the stored entries (F's zeros drop out)
        jpj = sp.Add(*(M[(i, k)] * J[j][k] for k in range(n) if J[j][k] != 0))
        e = Pf(i, j) + dt * (M[(i, j)] + M[(j, i)]) + dt**2 * jpj
        if i == j and EKF_FILTER[i] in noise:
            e += noise[EKF_FILTER[i]] ** 2 * dt
        P_pred[(i, j)] = st.add(f"Ppred_{i}_{j}", e)

    # -- measurement models at the prediction -------------------------------------------
    at_pred = dict(zip(filt, s_pred, strict=True))
    gx, gy, gz = GYRO.symbols
    ax = ACCEL.symbols[0]
    r_gyro = cfg["gyro_noise"] ** 2 / dt
    r_accel = cfg["accel_noise"] ** 2 / dt + cfg["accel_model"] ** 2
    q_enc = cfg["enc_resolution"]
    r_enc = q_enc**2 / 24  # the mean (and half the difference) of two residuals

    def model_row(h: sp.Expr, b: int) -> tuple[sp.Expr, list[sp.Expr]]:
        """h at the prediction and its row dh/ds in block b (nu_dot's dependence through J);
        the other block's entries are dropped with the covariance between the blocks."""
        row = []
        for k in range(n):
            if block[k] != b:
                row.append(sp.Integer(0))
                continue
            d = sp.diff(h, filt[k])
            d += sp.Add(*(sp.diff(h, acc[m]) * J[1 + m][k] for m in range(3)))
            row.append(sp.expand(d).xreplace(at_pred))
        return h.xreplace(at_pred), row

    pitch, yaw = 0, 1
    imu = [("gy", gy, sensors.gyro[1] + b_y, r_gyro, pitch),
           ("ax", ax, sensors.accel[0] + b_ax, r_accel, pitch),
           ("gz", gz, sensors.gyro[2] + b_z, r_gyro, yaw)]
    s_cur, P_cur = list(s_pred), dict(P_pred)
    for tag, z, h, r, b in imu:
        h_lin, row = model_row(h, b)
        h_lin = st.add(f"h_{tag}", h_lin)
        row = [st.add(f"H_{tag}_{k}", e) for k, e in enumerate(row)]
        s_cur, P_cur = _scalar_update(st, tag, s_cur, s_pred, P_cur, row, z, h_lin, r)
    s_imu = [st.add(f"imu_{EKF_FILTER[i]}", _select(valid_imu, s_cur[i], s_pred[i]))
             for i in range(n)]
    P_imu = {k: st.add(f"Pimu_{k[0]}_{k[1]}", _select(valid_imu, P_cur[k], P_pred[k]))
             for k in P_pred}
    bx_new = b_x + dt / cfg["tau_bias_x"] * (gx + at_pred[s.omega] * sp.sin(at_pred[s.alpha])
                                             - b_x)
    bx_next = _select(valid_imu, bx_new, b_x)

    s_cur, P_cur = list(s_imu), dict(P_imu)
    for tag, name, z in (("em", "e_m", q_enc / 2), ("ed", "e_d", sp.Integer(0))):
        k = ix[name]
        H = [sp.Integer(1) if m == k else sp.Integer(0) for m in range(n)]
        s_cur, P_cur = _scalar_update(st, tag, s_cur, s_cur, P_cur, H, z, s_cur[k], r_enc)
    s_fin = [st.add(f"fin_{EKF_FILTER[i]}", _select(valid_enc, s_cur[i], s_imu[i]))
             for i in range(n)]
    P_fin = {k: _select(valid_enc, P_cur[k], P_imu[k]) for k in P_imu}
    fin = dict(zip(EKF_FILTER, s_fin, strict=True))
    dw_m = shift[ix["e_m"]] + fin["e_m"] - e_m
    dw_d = shift[ix["e_d"]] + fin["e_d"] - e_d
    odom = _odometry(st, dw_m + dw_d, dw_m - dw_d, fin["alpha"] - s.alpha, cfg)

    est_next = [*odom, *(fin[n_] for n_ in ("alpha", "omega_alpha", "v", "omega", "e_m", "e_d",
                                           "b_y", "b_z", "d_tau", "b_ax")),
                bx_next, *(P_fin[k] for k in pairs)]
    step = Program(
        "ekf", (EST, U, GYRO, ACCEL, DPHI, VALID, P, CONFIG),
        (Out("est_next", sp.Matrix(est_next), "the EKF state after the step"),
         Out("xhat", sp.Matrix(est_next[:7]),
             "estimate [x, y, theta, alpha, omega_alpha, v, omega]")),
        tuple(st.items),
        doc="extended Kalman filter on the derived model, sensors and odometry",
        source=f"{SOURCE} (ekf)", title="extended Kalman filter (derived model, IMU, encoders)")

    sig0 = {"alpha": cfg["sigma0_alpha"], "omega_alpha": cfg["sigma0_rate"],
            "v": cfg["sigma0_speed"], "omega": cfg["sigma0_rate"], "e_m": sp.sqrt(r_enc),
            "e_d": sp.sqrt(r_enc), "b_y": cfg["sigma0_bias"], "b_z": cfg["sigma0_bias"],
            "d_tau": cfg["sigma0_dist"], "b_ax": cfg["sigma0_accel_bias"]}
    init_est = [*X0.symbols, q_enc / 2, 0, 0, 0, 0, 0, 0,
                *((sig0[EKF_FILTER[i]] ** 2 if i == j else 0) for i, j in pairs)]
    init = Program(
        "ekf_init", (X0, CONFIG),
        (Out("est", sp.Matrix(init_est), "the EKF state at x0 with the initial covariance"),),
        doc="initial EKF state", source=f"{SOURCE} (ekf)", title="EKF initial state")
    cov = tuple(tuple(EKF_FILTER[i] for i in members) for members in EKF_BLOCKS)
    return Estimator(step, init, tuple(map(str, est_syms)), s.EKF_SETTINGS, cov, len(means),
                     "extended Kalman filter: derived model, gyro, accelerometer, encoders; "
                     "odometry for x, y, theta")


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
    cfg = _settings(s.CF_SETTINGS)
    dt = cfg["dt"]
    b_y, b_z, b_x, e_m, e_d, w_enc = sp.symbols("b_y b_z b_x e_m e_d omega_enc", real=True)
    est_syms = (*s.STATE, b_y, b_z, b_x, e_m, e_d, w_enc)
    est_names = (*s.STATE_NAMES, "b_y", "b_z", "b_x", "e_m", "e_d", "omega_enc")
    EST = Arg("est", est_syms, "CF state: " + ", ".join(est_names))
    CONFIG = Arg("config", tuple(cfg.values()), "CF settings (estimators.json 'config')")
    gx, gy, gz = GYRO.symbols
    ax, _, az = ACCEL.symbols
    dphi_r, dphi_l = DPHI.symbols
    valid_imu, valid_enc = VALID.symbols
    R, b = s.R, s.b
    q = cfg["enc_resolution"]
    w = cfg["wheel_bandwidth"]
    st = _Steps()
    # encoder trackers
    rel = sensors.wheel_rates_relative
    mean_rate = sp.expand((rel[0] + rel[1]) / 2)
    diff_rate = sp.expand((rel[0] - rel[1]) / 2)
    em_p = st.add("em_pred", e_m + dt * mean_rate - (dphi_r + dphi_l) / 2)
    ed_p = st.add("ed_pred", e_d + dt * diff_rate.xreplace({s.omega: w_enc})
                  - (dphi_r - dphi_l) / 2)
    r_m = st.add("r_m", q / 2 - em_p)
    r_d = st.add("r_d", -ed_p)
    em_n = _select(valid_enc, em_p + 2 * w * dt * r_m, e_m + dt * mean_rate)
    ed_n = _select(valid_enc, ed_p + 2 * w * dt * r_d,
                   e_d + dt * diff_rate.xreplace({s.omega: w_enc}))
    v_n = st.add("v_next", _select(valid_enc, s.v + R * w**2 * dt * r_m, s.v))
    w_enc_n = st.add("omega_enc_next",
                     _select(valid_enc, w_enc + (R / b) * w**2 * dt * r_d, w_enc))
    # tilt and pitch rate
    om_a = st.add("om_a", gy - b_y)
    alpha_g = st.add("alpha_gyro", s.alpha + dt * om_a)
    vdot = st.add("vdot_enc", (v_n - s.v) / dt)
    alpha_a = st.add("alpha_acc", sp.atan2(-(ax - vdot), az))
    err = st.add("tilt_error", alpha_a - alpha_g)
    alpha_n = _select(valid_imu, alpha_g + dt / cfg["tau_tilt"] * err,
                      s.alpha + dt * s.omega_alpha)
    by_n = _select(valid_imu, b_y - dt * err / (cfg["tau_tilt"] * cfg["tau_bias"]), b_y)
    om_a_n = _select(valid_imu, om_a, s.omega_alpha)
    # yaw rate
    om = st.add("om_gyro", (gz - b_z) / sp.cos(alpha_g))
    om_n = _select(valid_imu, om, s.omega)
    bz_n = _select(valid_imu, b_z + dt * (om - w_enc_n) / cfg["tau_bias"], b_z)
    bx_n = _select(valid_imu, b_x + dt / cfg["tau_bias_x"] * (gx + om * sp.sin(alpha_g) - b_x),
                   b_x)
    em_n, ed_n, alpha_n = (st.add(n_, e) for n_, e in (("em_next", em_n), ("ed_next", ed_n),
                                                         ("alpha_next", alpha_n)))
    shift_m = _select(valid_enc, (dphi_r + dphi_l) / 2, 0)
    shift_d = _select(valid_enc, (dphi_r - dphi_l) / 2, 0)
    dw_m, dw_d = shift_m + em_n - e_m, shift_d + ed_n - e_d
    odom = _odometry(st, dw_m + dw_d, dw_m - dw_d, alpha_n - s.alpha, cfg)
    est_next = [*odom, alpha_n, om_a_n, v_n, om_n, by_n, bz_n, bx_n, em_n, ed_n, w_enc_n]
    step = Program(
        "cf", (EST, U, GYRO, ACCEL, DPHI, VALID, P, CONFIG),
        (Out("est_next", sp.Matrix(est_next), "the CF state after the step"),
         Out("xhat", sp.Matrix(est_next[:7]),
             "estimate [x, y, theta, alpha, omega_alpha, v, omega]")),
        tuple(st.items),
        doc="complementary filter (tilt) with encoder trackers and odometry",
        source=f"{SOURCE} (cf)", title="complementary filter with odometry")
    init_est = [*X0.symbols, 0, 0, 0, q / 2, 0, X0.symbols[6]]
    init = Program("cf_init", (X0, CONFIG),
                   (Out("est", sp.Matrix(init_est), "the CF state at x0"),),
                   doc="initial CF state", source=f"{SOURCE} (cf)", title="CF initial state")
    return Estimator(step, init, est_names, s.CF_SETTINGS, (), len(est_names),
                     "complementary filter (tilt, PI on the gyro bias), encoder trackers, "
                     "odometry")


def estimators(model: Model, sensors: SensorModel) -> list[Estimator]:
    """Every estimator, the default (ekf) first."""
    return [ekf(model, sensors), cf(model, sensors)]

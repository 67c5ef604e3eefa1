"""The gyro's track estimate online: the generated ``track`` filter (derive/estimation/track.py)
as a stage of the measured loop, between the sensors and the estimator, its estimate of the
half-track and the radius ratio the EKF's odometry as the run goes (``[estimator] track =
true``; off for UMBmark's runs, which measure the encoders' odometry).

The filter integrates over a window of w periods (its ``window`` setting, rounded to whole
periods), as ``sbtwr.estimation.track.estimate`` does offline: the encoders' increments (those
that arrived: a late count is in the next valid one), the gyro's yaw and the estimate's tilt
are summed in z's ``track`` part; at the window's end the filter updates (skipped if a sample
of the window, or the encoder sample just before it, did not arrive) and the sums restart.
The EKF's odometry settings are then, from the filter's b and e and the mean radius R0 of the
run's odometry (p's R plus the mean of its ``d_radius_*`` settings: the scale the gyro cannot
see):

    d_half_track = b - p_b,   d_radius_right = R0 (1 + e) - p_R,   d_radius_left = R0 (1 - e) - p_R

(R_r = R0 (1 + e), R_l = R0 (1 - e): the filter's states, derive/estimation/track.py). The
track part of z: [the filter's est (``track.json`` est: b, e, b_z, P's upper triangle), the
sums dphi_r, dphi_l (rad), G (rad), alpha (rad), the alpha at the window's start (rad), the
periods summed, the missed samples, the last encoder sample missed (1/0)].
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..core import artifacts, layout
from ..estimation import track

#: The estimator's odometry settings the stage sets (``generated/estimators.json`` config).
ODOMETRY = ("d_radius_right", "d_radius_left", "d_half_track")

#: The sums after the filter's est in z's track part (module docstring).
SUMS = ("dphi_r", "dphi_l", "G", "alpha_sum", "alpha_start", "periods", "missed", "enc_missed")


def n_est() -> int:
    """The filter's state size (``generated/track.json``)."""
    return len(artifacts.load_json("track.json")["est"])


def n_z() -> int:
    """The size of z's track part."""
    return n_est() + len(SUMS)


def n_consts() -> int:
    """The size of the stage's constants: the filter's config, then w (periods per window)."""
    return len(artifacts.load_json("track.json")["config"]) + 1


def constants(dt: float, counts_per_rev: int) -> np.ndarray:
    """The stage's constants: the filter's config (one count of the encoders, the window in
    whole periods of ``dt`` [s]), then w."""
    names = [str(r["name"]) for r in artifacts.load_json("track.json")["config"]]
    c = track.config(enc_resolution=2 * np.pi / counts_per_rev)
    w = max(1, round(c[names.index("window")] / dt))
    c[names.index("window")] = w * dt
    return np.concatenate([c, [w]])


def initial(p: np.ndarray, odometry: dict[str, float], alpha0: float) -> np.ndarray:
    """z's track part at the start: the filter at the run's odometry (p's R and b plus the
    ``d_*`` settings ``odometry``: estimator setting -> value [m]), no bias; the sums empty."""
    _, b0, e0 = _odometry(p, odometry)
    cfg = constants(1.0, 1)[:-1]  # the initial covariance does not depend on dt or counts
    est = np.asarray(artifacts.function("track_init")([b0, e0, 0.0], cfg), float).ravel()
    sums = np.zeros(len(SUMS))
    sums[SUMS.index("alpha_start")] = alpha0
    return np.concatenate([est, sums])


def _odometry(p: np.ndarray, odometry: dict[str, float]) -> tuple[float, float, float]:
    """(R0, b, e) of an odometry given as the EKF's settings over p."""
    names = layout.parameters()
    R, b = float(p[names.index("R")]), float(p[names.index("b")])
    d_r, d_l, d_b = (odometry.get(k, 0.0) for k in ODOMETRY)
    R0 = R + (d_r + d_l) / 2
    return R0, b + d_b, (d_r - d_l) / (2 * R0)


def stage(part: ca.SX, consts: ca.SX, est_cfg: ca.SX, config_names: tuple[str, ...],
          pc: ca.SX, gyro_z: ca.SX, dphi: ca.SX, valid: ca.SX, alpha: ca.SX, dt: float
          ) -> tuple[ca.SX, ca.SX]:
    """(z's track part after this period, the estimator's config with the filter's odometry)
    from the period's samples: ``gyro_z`` (rad/s), the encoders' increments ``dphi`` (rad),
    ``valid`` [imu, encoders], ``alpha`` the estimate's tilt at the period's start (rad)."""
    ne = n_est()
    est, s = part[:ne], {k: part[ne + i] for i, k in enumerate(SUMS)}
    w = consts[-1]
    enc_ok = valid[1] > 0.5
    d_r = s["dphi_r"] + ca.if_else(enc_ok, dphi[0], 0)
    d_l = s["dphi_l"] + ca.if_else(enc_ok, dphi[1], 0)
    G = s["G"] + gyro_z * dt
    a_sum = s["alpha_sum"] + alpha
    n = s["periods"] + 1
    # a window whose first encoder sample may hold the previous window's late counts is missed
    missed = (s["missed"] + (1 - valid[0]) + (1 - valid[1])
              + s["enc_missed"] * (s["periods"] < 0.5))
    names = layout.parameters()
    i_R, i_b = names.index("R"), names.index("b")
    i_rr, i_ll, i_bb = (config_names.index(k) for k in ODOMETRY)
    d_rr, d_ll = est_cfg[i_rr], est_cfg[i_ll]
    R0 = pc[i_R] + (d_rr + d_ll) / 2
    p_trk = ca.vertcat(pc[:i_R], R0, pc[i_R + 1:])  # the filter's R: the odometry's mean
    # absolute wheel angles: the encoders read phi - alpha (derive/model/sensor_models.py)
    dphi_abs = ca.vertcat(d_r, d_l) + (alpha - s["alpha_start"])
    est_up, _ = artifacts.function("track")(est, dphi_abs, G, a_sum / n, p_trk, consts[:-1])
    done = n >= w - 0.5
    est_n = ca.if_else(ca.logic_and(done, missed < 0.5), est_up, est)
    keep = ca.vertcat(d_r, d_l, G, a_sum, s["alpha_start"], n, missed)
    fresh = ca.vertcat(0, 0, 0, 0, alpha, 0, 0)
    sums = ca.vertcat(ca.if_else(done, fresh, keep), 1 - valid[1])
    states = list(artifacts.load_json("track.json")["states"])
    b, e = est_n[states.index("b")], est_n[states.index("e")]
    out = ca.SX(est_cfg)
    out[i_bb] = b - pc[i_b]
    out[i_rr] = R0 * (1 + e) - pc[i_R]
    out[i_ll] = R0 * (1 - e) - pc[i_R]
    return ca.vertcat(est_n, sums), out


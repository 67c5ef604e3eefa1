"""The track width from the gyro over a measured run (the generated ``track`` filter,
derive/estimation/track.py): the effective half-track b and the radius ratio R_right / R_left
with their standard deviations, window by window, from the run's sensor readings (the gyro,
the encoder counts) and the estimate's tilt. It runs beside the EKF, on the same readings; its
result is what the odometry uses once written to a robot file's [odometry] (``estimate`` gives
it as an ``Odometry`` on a known mean radius).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import artifacts, layout
from ..robot.odometry import Odometry


@dataclass(frozen=True)
class TrackEstimate:
    """The filter's history: t (m,) [s] at each window's end; b [m], ratio, bias [rad/s] (m,);
    sigma_b [m], sigma_e (m,) their standard deviations (e = (ratio - 1) / (ratio + 1))."""

    t: np.ndarray
    b: np.ndarray
    ratio: np.ndarray
    bias: np.ndarray
    sigma_b: np.ndarray
    sigma_e: np.ndarray

    def odometry(self, radius: float) -> Odometry:
        """The last estimate as an [odometry] on the mean radius ``radius`` [m]."""
        e = (self.ratio[-1] - 1) / (self.ratio[-1] + 1)
        return Odometry(radius * (1 + e), radius * (1 - e), float(self.b[-1]))

    def converged(self, truth: float, rel: float) -> float | None:
        """The first time [s] from which b stays within ``rel`` of ``truth``; None if never."""
        bad = np.flatnonzero(np.abs(self.b / truth - 1) > rel)
        if bad.size == 0:
            return float(self.t[0])
        return None if bad[-1] == self.b.size - 1 else float(self.t[bad[-1] + 1])


def config(**overrides: float) -> np.ndarray:
    """The config vector: the defaults of ``generated/track.json``, then ``overrides``."""
    rows = artifacts.load_json("track.json")["config"]
    names = [str(r["name"]) for r in rows]
    out = np.array([float(r["default"]) for r in rows])
    for k, v in overrides.items():
        out[names.index(k)] = v
    return out


def estimate(readings: np.ndarray, xhat: np.ndarray, dt: float, counts_per_rev: int,
             p: np.ndarray, *, cfg: np.ndarray | None = None, b0: float | None = None
             ) -> TrackEstimate:
    """Run the track filter over a measured run: ``readings`` (n, 8) the loop's [gyro(3),
    accel(3), counts(2)] per period, ``xhat`` (n, 7) the estimate, ``dt`` the period [s],
    ``p`` the controller's parameters (its R: the mean radius; its b: the initial guess
    unless ``b0``)."""
    fn, init = artifacts.function("track"), artifacts.function("track_init")
    c = config() if cfg is None else cfg
    names = [str(r["name"]) for r in artifacts.load_json("track.json")["config"]]
    c = c.copy()
    c[names.index("enc_resolution")] = 2 * np.pi / counts_per_rev
    w = max(1, round(c[names.index("window")] / dt))
    c[names.index("window")] = w * dt
    i_b, i_alpha = layout.parameters().index("b"), layout.state().index("alpha")
    est = np.asarray(init([p[i_b] if b0 is None else b0, 0.0, 0.0], c)).ravel()
    gyro_z, counts, alpha = readings[:, 2], readings[:, 6:8], xhat[:, i_alpha]
    count = 2 * np.pi / counts_per_rev
    rows = []
    for k in range(w, readings.shape[0], w):
        dphi = (counts[k] - counts[k - w]) * count + (alpha[k] - alpha[k - w])
        yaw = float(np.sum(gyro_z[k - w:k]) * dt)
        est_n, out = fn(est, dphi, yaw, float(np.mean(alpha[k - w:k])), p, c)
        est = np.asarray(est_n).ravel()
        rows.append([k * dt, *np.asarray(out).ravel(), np.sqrt(est[3]), np.sqrt(est[6])])
    a = np.array(rows)
    return TrackEstimate(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5])

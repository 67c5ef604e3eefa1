"""A first guess of the fit's state at every row, from the readings alone (no model).

The shooting nodes start from it; IPOPT then moves them. A balancing robot's accelerometer
barely sees its tilt (the robot tilts to accelerate, and the specific force turns with it), so
the tilt is the pitch gyro integrated and high-passed (its slow part left to the fit).
"""

from __future__ import annotations

import numpy as np

from .model import CHANNELS, Model


def _smooth_rate(angle: np.ndarray, dt: float, half: int) -> np.ndarray:
    """d(angle)/dt by a central difference over +-``half`` rows (NaN-free input)."""
    n = angle.size
    i = np.arange(n)
    a, b = np.clip(i - half, 0, n - 1), np.clip(i + half, 0, n - 1)
    return (angle[b] - angle[a]) / np.maximum(b - a, 1) / dt


def _fill(y: np.ndarray) -> np.ndarray:
    """Missing samples (NaN) filled by linear interpolation (0 if a channel has none)."""
    out = y.copy()
    idx = np.arange(y.size)
    ok = np.isfinite(y)
    if not ok.any():
        return np.zeros_like(y)
    out[~ok] = np.interp(idx[~ok], idx[ok], y[ok])
    return out


def states(model: Model, Y: np.ndarray, dt: float, R: float, gyro_bias: np.ndarray,
           tau: float = 1.0) -> np.ndarray:
    """(n, n_s) guess of s at every row: omega_alpha and omega from the gyro (less its prior
    bias), the wheel angles from the encoders, v from their smoothed rates and the pitch rate
    (v = R ((w_r' + w_l') / 2 + omega_alpha), the rolling constraint of ``wheel_rates``), the
    tilt as the module says; currents 0."""
    col = {c: _fill(Y[:, CHANNELS.index(c)]) for c in CHANNELS[:8]}
    om_a = col["gyro_y"] - gyro_bias[1]
    om = col["gyro_z"] - gyro_bias[2]
    alpha = np.cumsum(om_a) * dt
    k = max(1, round(tau / dt))
    kernel = np.ones(k) / k
    slow = np.convolve(np.pad(alpha, (k // 2, k - 1 - k // 2), mode="edge"), kernel, "valid")
    alpha = alpha - slow
    half = max(1, round(0.01 / dt))
    wr, wl = col["enc_r"], col["enc_l"]
    v = R * (0.5 * (_smooth_rate(wr, dt, half) + _smooth_rate(wl, dt, half)) + om_a)
    S = np.zeros((Y.shape[0], model.n_s))
    names = model.state_names
    for name, val in (("alpha", alpha), ("omega_alpha", om_a), ("v", v), ("omega", om),
                      ("w_r", wr), ("w_l", wl)):
        S[:, names.index(name)] = val
    return S

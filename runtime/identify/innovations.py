"""Innovation whiteness: the one-step-ahead prediction errors of an extended Kalman filter on
the identified model, over the held-out rows, and the Ljung-Box test of each channel.

The residuals of the output-error fit are not the test (a fit's residuals are whitened by the
fit itself, and the encoders' quantisation makes them correlated whatever the model); an
innovation e_k = y_k - y_hat(k | k-1) of a one-step predictor is white when the model and the
noise assumptions are right, and correlated when the model misses a dynamic.

The filter is the standard discrete EKF on the identification model's row (``Model.row``:
s_{k+1} = f(s_k, u_k), y_k = h(s_k, u_{k-1}, u_k), Jacobians exact from CasADi): measurement
noise the channels' sample deviations (``problem.sigmas``), process noise the drive's
uncertainty, G diag(sigma_u^2) G' with G = df/du and sigma_u ``DRIVE_NOISE`` of the logged
drive's spread (the model knows the drive only as logged), plus ``STATE_FLOOR``. Missing cells
update nothing. The innovation of channel j is normalised by sqrt(S_jj).

Ljung-Box (Ljung and Box 1978): Q = N (N + 2) sum_{k=1}^{h} rho_k^2 / (N - k), chi^2 with h
degrees of freedom for a white sequence of N samples; a channel is "white" when its p-value
exceeds 0.05 (h = ``LAGS``). The fraction of the lags with |rho_k| <= 1.96 / sqrt(N) is
reported beside it.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
from scipy import special  # chi2's survival function; scipy.stats: a second of start-up

from .fit import Problem
from .model import CHANNELS, Model

LAGS = 20
#: The drive's uncertainty in the filter's process noise, as a fraction of its spread.
DRIVE_NOISE = 0.05
#: Process noise added to every state's variance per row (keeps P regular).
STATE_FLOOR = 1e-12
#: Rows of the filter's start not tested (its transient from the rough initial state) [s].
BURN_IN = 0.5
#: Rows filtered at most (the first of the held-out rows).
MAX_ROWS = 20000


@functools.cache
def _parts(model: Model) -> ca.Function:
    """(s, u_before, u, q) -> (s_next, y, A = ds_next/ds, G = ds_next/du, C = dy/ds)."""
    s, q = ca.SX.sym("s", model.n_s), ca.SX.sym("q", model.n_q)
    ub, u = ca.SX.sym("u_before", 2), ca.SX.sym("u", 2)
    s_next, y = model.row(s, ub, u, q)
    return ca.Function("ekf_parts", [s, ub, u, q],
                       [s_next, y, ca.jacobian(s_next, s), ca.jacobian(s_next, u),
                        ca.jacobian(y, s)])


def innovations(pb: Problem, q: np.ndarray) -> np.ndarray:
    """(n_rows, n_channels) normalised innovations of the EKF on ``pb``'s rows under ``q``
    (NaN where a channel is missing or unused; the burn-in rows NaN)."""
    parts = _parts(pb.model)
    n = min(pb.Y.shape[0], MAX_ROWS)
    s = np.asarray(pb.S0[0], dtype=float).copy()
    P = np.diag(np.maximum(np.nanvar(pb.S0[:n], axis=0), 1e-6))
    R = pb.sigma ** 2
    used = np.isfinite(pb.sigma)
    su = DRIVE_NOISE * np.maximum(np.nanstd(pb.U[:n], axis=0), 1e-9)
    Qu = np.diag(su ** 2)
    floor = STATE_FLOOR * np.eye(pb.model.n_s)
    qd = ca.DM(q)
    out = np.full((n, len(CHANNELS)), np.nan)
    for k in range(1, n):
        s_next, y, A, G, C = parts(s, pb.U[k - 1], pb.U[k], qd)
        y, C = np.asarray(y).ravel(), np.asarray(C)
        ok = used & np.isfinite(pb.Y[k])
        if ok.any():
            Ck = C[ok]
            S = Ck @ P @ Ck.T + np.diag(R[ok])
            e = pb.Y[k, ok] - y[ok]
            K = np.linalg.solve(S, Ck @ P).T
            out[k, ok] = e / np.sqrt(np.diag(S))
            s = s + K @ e
            P = P - K @ Ck @ P
            # the state moved: the prediction from the updated state
            s_next, _, A, G, _ = parts(s, pb.U[k - 1], pb.U[k], qd)
        A, G = np.asarray(A), np.asarray(G)
        s = np.asarray(s_next).ravel()
        P = A @ P @ A.T + G @ Qu @ G.T + floor
        P = 0.5 * (P + P.T)
    out[:max(1, round(BURN_IN / pb.model.dt))] = np.nan
    return out


def ljung_box(e: np.ndarray, lags: int = LAGS) -> dict[str, float]:
    """The Ljung-Box statistic of a series (module docstring), its p-value, the largest
    |autocorrelation| at lags 1..``lags`` and the fraction within the 95 % band."""
    r = e[np.isfinite(e)]
    nan = float("nan")
    if r.size <= 4 * lags or r.std() == 0:
        return {"ljung_box_q": nan, "p_value": nan, "max_abs_autocorrelation": nan,
                "lags_within_band": nan, "samples": int(r.size)}
    r = r - r.mean()
    denom = float(r @ r)
    rho = np.array([float(r[k:] @ r[:-k]) / denom for k in range(1, lags + 1)])
    N = r.size
    Q = float(N * (N + 2) * np.sum(rho ** 2 / (N - np.arange(1, lags + 1))))
    return {"ljung_box_q": Q, "p_value": float(special.chdtrc(lags, Q)),  # = stats.chi2.sf(Q, lags)
            "max_abs_autocorrelation": float(np.max(np.abs(rho))),
            "lags_within_band": float(np.mean(np.abs(rho) <= 1.96 / np.sqrt(N))),
            "samples": int(N)}


def whiteness(pb: Problem, q: np.ndarray) -> dict[str, dict[str, float]]:
    """Per used channel: the Ljung-Box test of the EKF's innovations (module docstring)."""
    E = innovations(pb, q)
    return {name: ljung_box(E[:, j]) for j, name in enumerate(CHANNELS)
            if np.isfinite(pb.sigma[j]) and np.isfinite(E[:, j]).any()}

"""The fit judged on rows it has not seen (never by open-loop simulation: the plant is
unstable, so a long simulation diverges for any model).

On each of ``windows`` windows of the held-out rows, the state is fitted on the first
``horizon`` seconds (multiple shooting with the parameters held at the estimate: a smoother of
the past) and the model predicts the next ``horizon`` seconds from it under the logged drive:
the 0.2 s-ahead prediction. Per channel, NRMSE = RMS(prediction error) / RMS(measured minus
its window mean). Whiteness: of the innovations of a one-step predictor (an EKF on the
identified model over the held-out rows, ``innovations``), by the Ljung-Box test per channel,
not of the output-error residuals (which the fit itself shapes).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from . import fit, innovations
from .model import CHANNELS


def _windows(n: int, rows: int, count: int) -> list[int]:
    """Starts of ``count`` windows of 2 * ``rows`` rows spread over [1, n)."""
    last = n - 2 * rows
    if last < 1:
        return []
    return sorted({int(a) for a in np.linspace(1, last, count)})


def held_out(pb: fit.Problem, q: np.ndarray, horizon: float = 0.2, windows: int = 8
             ) -> dict[str, Any]:
    """The held-out fit of ``q`` on the rows of ``pb`` (module docstring): per channel the
    NRMSE of the ``horizon``-ahead prediction and the innovations' whiteness, and the series of
    the first window for the figures."""
    dt = pb.model.dt
    M = pb.interval_rows
    rows = max(M, round(horizon / dt) // M * M)
    fixed = replace(pb, q0=np.asarray(q, dtype=float), free=(), scale=np.zeros(0),
                    lower=np.zeros(0), upper=np.zeros(0))
    ahead = fit.interval_function(pb.model, rows)
    errs, devs, first = [], [], None
    for a in _windows(pb.Y.shape[0], rows, windows):
        past = fit.solve(fixed, [fit.Segment(a, a + rows)], covariance=False, max_iter=100)
        s_now = _state_after(fixed, past, a, rows)
        U = np.vstack([pb.U[a + rows - 1], pb.U[a + rows:a + 2 * rows]]).T
        _, Yp = ahead(s_now, U, ca.DM(q))
        Yp = np.asarray(Yp).T
        Ym = pb.Y[a + rows:a + 2 * rows]
        errs.append(Ym - Yp)
        devs.append(Ym - np.nanmean(Ym, axis=0))
        if first is None:
            first = {"t_rows": [a, a + 2 * rows], "measured": pb.Y[a:a + 2 * rows],
                     "fitted": pb.Y[a:a + rows] - past.residuals, "predicted": Yp}
    if not errs:
        return {"windows": 0, "channels": {}}
    E, D = np.vstack(errs), np.vstack(devs)
    white = innovations.whiteness(pb, q)
    channels = {}
    for j, name in enumerate(CHANNELS):
        if not np.isfinite(pb.sigma[j]) or not np.isfinite(pb.Y[:, j]).any():
            continue
        e, d = E[:, j][np.isfinite(E[:, j])], D[:, j][np.isfinite(D[:, j])]
        spread = max(float(np.sqrt(np.mean(d ** 2))), 1e-300)
        # the NRMSE a perfect model reaches: the channel's sample noise over its spread
        channels[name] = {"nrmse": float(np.sqrt(np.mean(e ** 2))) / spread,
                          "noise_floor": float(pb.sigma[j]) / spread,
                          **white.get(name, {})}
    return {"windows": len(errs), "horizon_s": rows * dt, "channels": channels,
            "whiteness_test": (f"Ljung-Box over lags 1-{innovations.LAGS} of the normalised "
                               "innovations of an EKF on the identified model (white: p > "
                               "0.05)"),
            "example": first}


def _state_after(pb: fit.Problem, past: fit.FitResult, a: int, rows: int) -> np.ndarray:
    """The state at the end of a past window: its last node simulated over the last
    interval."""
    M = pb.interval_rows
    F = fit.interval_function(pb.model, M)
    b = a + rows - M
    U = np.vstack([pb.U[b - 1], pb.U[b:b + M]]).T
    s_end, _ = F(past.nodes[0][-1], U, ca.DM(pb.q0))
    return np.asarray(s_end).ravel()

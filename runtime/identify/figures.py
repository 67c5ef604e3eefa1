"""The figure of ``sbtwr identify``: measured against fitted and predicted readings."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..results import style
from ..results.plots import file_figure, finish_figure, save
from .model import CHANNELS

UNITS = {"gyro": "rad/s", "accel": "m/s^2", "enc": "rad", "current": "A"}


def held_out_figure(path: Path, example: Mapping[str, Any], dt: float) -> Path:
    """One held-out window: the past fitted (state only), then the 0.2 s-ahead prediction,
    against the measured readings, one panel per channel that was logged."""
    meas = np.asarray(example["measured"])
    fitted, pred = np.asarray(example["fitted"]), np.asarray(example["predicted"])
    chans = [j for j in range(len(CHANNELS)) if np.isfinite(meas[:, j]).any()]
    fig = file_figure((10, 1.6 * len(chans) + 1))
    n_f = fitted.shape[0]
    t = (np.arange(meas.shape[0]) + example["t_rows"][0]) * dt
    for k, j in enumerate(chans):
        a = fig.add_subplot(len(chans), 1, k + 1)
        a.plot(t, meas[:, j], ".", ms=1.5, color="0.5", label="measured")
        a.plot(t[:n_f], fitted[:, j], lw=1.2, label="fitted (past)")
        a.plot(t[n_f:], pred[:, j], lw=1.2, label="predicted 0.2 s ahead")
        unit = style.unit_label(UNITS[CHANNELS[j].split("_")[0]])
        a.set_ylabel(f"{style.symbol(CHANNELS[j])}\n[{unit}]", fontsize=8)
        if k:  # one legend, on the top panel, placed over no data (results.style)
            for line in a.get_lines():
                line.set_label("_nolegend_")
    fig.axes[-1].set_xlabel("t [s] (held-out rows)")
    finish_figure(fig, "held-out fit: measured, fitted on the past 0.2 s, predicted")
    return save(fig, path)

"""The lines of a figure are drawn from their min/max envelope per pixel column
(``sbtwr.results.style.thin``): every extreme a pixel column can show and the first and last
points are kept, and the line drawn is short however long the run."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from sbtwr.results import plots, style

values = st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=3000)


@settings(max_examples=300, deadline=None)
@given(values, st.integers(1, 400), st.booleans())
def test_thin_keeps_every_local_extreme_and_both_ends(ys, columns, with_gap):
    y = np.asarray(ys)
    if with_gap and y.size > 2:
        y[y.size // 2] = np.nan  # a gap stays a gap
    k = thin_of(y, columns)
    n = y.size
    assert k[0] == 0 and k[-1] == n - 1 and np.all(np.diff(k) > 0)
    assert k.size <= max(n if n <= 4 * columns else 0, 5 * columns)
    if n <= 4 * columns:
        assert k.size == n  # short lines are drawn whole
        return
    m = int(np.ceil(n / columns))
    kept = np.zeros(n, bool)
    kept[k] = True
    assert kept[np.isnan(y)].all()
    for i in np.flatnonzero(np.isfinite(y)):
        around = y[max(0, i - m):i + m + 1]
        around = around[np.isfinite(around)]
        # the strict extreme of its m neighbours on each side: the extreme of its column
        if (y[i] == around.max() and (around == y[i]).sum() == 1) or (
                y[i] == around.min() and (around == y[i]).sum() == 1):
            assert kept[i], (i, m)
    for j in range(0, n, m):  # each column's lowest and highest value are drawn
        col = y[j:j + m]
        if np.isfinite(col).any():
            drawn = y[k[(k >= j) & (k < j + m)]]
            assert np.nanmax(drawn) == np.nanmax(col) and np.nanmin(drawn) == np.nanmin(col)


def thin_of(y: np.ndarray, columns: int) -> np.ndarray:
    return style.thin(y.size, (np.arange(y.size, dtype=float), y), columns)


def test_a_long_line_is_drawn_at_the_axes_resolution():
    fig = plots.file_figure(plots.SIZES["summary"])
    a = fig.subplots(4, 2)[0, 0]
    t = np.linspace(0.0, 1000.0, 1_000_001)
    y = np.sin(t) + (t == 500.0) * 3.0  # one spike among a million samples
    (line,) = style.plot(a, t, y)
    drawn = line.get_ydata()
    columns = style.columns(a)
    assert columns == int(np.ceil(0.5 * fig.get_figwidth() * style.dpi()))
    assert drawn.size <= 4 * columns and drawn.max() == y.max() and drawn.min() == y.min()
    assert line.get_xdata()[0] == 0.0 and line.get_xdata()[-1] == 1000.0

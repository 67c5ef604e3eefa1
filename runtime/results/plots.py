"""Figures of a run; every function returns a matplotlib ``Figure``.

Given no ``fig``, a function draws into a new pyplot figure, so it shows with the user's
backend (a notebook's inline output, a window and ``plt.show()``); nothing here chooses a
backend. Writers of files (the CLI, ``Result.save``) pass ``file_figure()``, a figure outside
pyplot that needs no backend at all, and ``save`` it.

The summary is a list of panels (``SUMMARY_PANELS``), each drawn when the result has what it
needs (``Panel.when``): a run that also logs an estimate, motor voltages or currents gets the
panels (or overlays) for them without a change to the others. Conventions in every time
panel: the reference dashed black on top of the robot's solid line, plant events as labelled
dotted lines, units on every axis, a spike at t = 0 (the initial offset met by the full gain)
clipped with a note giving its value.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..control import controllers
from ..core import layout
from ..core.errors import InputError, describe, one_of
from . import style
from .metrics import position_error

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .result import Result

KINDS = ("summary", "xy", "learned", "estimation")
#: Size [in] of each kind of figure (``style.SIZES``).
SIZES = {k: style.SIZES[k] for k in KINDS}
REF_STYLE = style.REF
ROBOT_STYLE = style.ROBOT
#: A value is clipped off an axis when it exceeds this many times the rest of the run's range.
SPIKE_RATIO = 1.5
#: Notes of clipped values list this many extremes per line at most.
MAX_NOTED = 3

new_figure, file_figure, save = style.new_figure, style.file_figure, style.save
finish_figure = style.finish_figure


# -- helpers shared by the figures ------------------------------------------------------------

def _state(res: Result, name: str) -> np.ndarray:
    return res.x[:, layout.state().index(name)]


def _ref(res: Result, name: str) -> np.ndarray:
    return res.ref[:, layout.reference().index(name)]


def _diag(res: Result, name: str) -> np.ndarray | None:
    names = list(res.diag_names)
    return res.diag[:, names.index(name)] if name in names else None


def _estimate(res: Result, name: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(times, estimate of state ``name``) when the run logs an estimate ``xhat``."""
    if not res.has("xhat"):
        return None
    xhat = res.sim.xhat  # type: ignore[attr-defined]
    return res.time("t_u")[:xhat.shape[0]], xhat[:, layout.state().index(name)]


def events(a: Axes, res: Result, label: bool = True) -> None:
    """Plant events (a payload step, ...) as dotted vertical lines, labelled beside the line
    where the label crosses no curve (placed by ``finish_figure``: ``style.place_events``)."""
    for t, what in res.info.events:
        a.axvline(t, color="0.3", lw=0.9, ls=":", zorder=1)
        if label:
            style.event_label(a, t, f"plant change: {what}")


def _excursions(t: np.ndarray, y: np.ndarray, lo: float, hi: float) -> list[tuple[float, float]]:
    """(t, value) of the extreme of each run of samples of ``y`` outside [lo, hi]."""
    out = (y > hi) | (y < lo)
    if not out.any():
        return []
    edges = np.flatnonzero(np.diff(np.r_[0, out.astype(np.int8), 0]))
    found = []
    for i, j in zip(edges[::2], edges[1::2], strict=True):
        k = i + int(np.nanargmax(np.abs(y[i:j])))
        found.append((float(t[k]), float(y[k])))
    return found


def clip_spike(a: Axes, t: np.ndarray, ys: Sequence[np.ndarray], labels: Sequence[str],
               unit: str, settle: float | None = None) -> bool:
    """Limit the y axis to the run after its first ``settle`` seconds (default: 2 % of the
    run, at most 0.5 s) when the values before exceed that range ``SPIKE_RATIO`` times, and
    note every clipped extreme (each excursion off the axis, per line: value and time);
    returns whether it clipped. The note is placed by ``finish_figure``."""
    if t.size < 3:
        return False
    span = t[-1] - t[0]
    settle = min(0.5, 0.02 * span) if settle is None else settle
    late = t >= t[0] + settle
    if late.sum() < 2:
        return False
    stacked = np.vstack([np.asarray(y, dtype=float) for y in ys])
    body = stacked[:, late]
    lo, hi = float(np.nanmin(body)), float(np.nanmax(body))
    pad = 0.08 * max(hi - lo, 1e-9 + 1e-3 * max(abs(lo), abs(hi)))
    lo, hi = lo - pad, hi + pad
    peak = float(np.nanmax(np.abs(stacked)))
    scale = max(abs(lo), abs(hi))
    if not (np.isfinite(peak) and peak > SPIKE_RATIO * scale):
        return False
    a.set_ylim(lo, hi)
    a._sbtwr_note = (  # type: ignore[attr-defined]
        lambda: offscale_note(t, stacked, labels, unit, *a.get_ylim()))
    return True


def offscale_note(t: np.ndarray, ys: np.ndarray, labels: Sequence[str], unit: str, lo: float,
                  hi: float) -> str:
    """"off scale: ..." naming each excursion of the lines ``ys`` (k x n) outside [lo, hi]
    (the largest ``MAX_NOTED`` per line: value and time), or "" if none is. ``clip_spike``
    leaves it to be written at the axes' final limits: an event label's headroom (raised upper
    limit) can bring an excursion back onto the axis."""
    notes = []
    for y, name in zip(ys, labels, strict=True):
        found = sorted(_excursions(t, y, lo, hi), key=lambda e: -abs(e[1]))
        shown = sorted(found[:MAX_NOTED])
        notes += [f"{style.symbol(name)} = {v:.3g} {unit} at t = {tk:.3g} s" for tk, v in shown]
        if len(found) > MAX_NOTED:
            notes.append(f"(and {len(found) - MAX_NOTED} smaller)")
    return "off scale: " + "; ".join(notes) if notes else ""


def _finish(a: Axes, xlabel: str | None, ylabel: str, title: str, legend: bool = True) -> None:
    """Labels, title and grid; the legend is placed by ``finish_figure`` (``legend=False``:
    none)."""
    a.set(ylabel=ylabel, title=title)
    if xlabel:
        a.set_xlabel(xlabel)
    a.grid(alpha=0.3)
    if not legend:
        for line in a.get_lines():
            line.set_label("_nolegend_")


# -- the path -----------------------------------------------------------------------------

def _draw_path(ax: Axes, res: Result, legend: bool) -> None:
    xr, yr = _ref(res, "x_r"), _ref(res, "y_r")
    x, y = _state(res, "x"), _state(res, "y")
    offset = float(np.hypot(x[0] - xr[0], y[0] - yr[0]))

    def lab(text: str) -> str | None:
        return text if legend else None

    style.plot(ax, x, y, label=lab("robot"), **ROBOT_STYLE)
    style.plot(ax, xr, yr, label=lab("reference"), **REF_STYLE)
    ax.plot([x[0], xr[0]], [y[0], yr[0]], color="C3", lw=1.0, zorder=6,
            label=lab(f"initial offset {offset * 1e3:.0f} mm"))
    ax.plot(x[0], y[0], "o", color="C0", ms=6, zorder=7, label=lab("start (robot)"))
    ax.plot(xr[0], yr[0], "s", mfc="none", mec="k", ms=7, zorder=7,
            label=lab("start (reference)"))
    ax.plot(x[-1], y[-1], "X", color="C0", ms=8, zorder=7, label=lab("end (robot)"))
    ax.plot(xr[-1], yr[-1], "D", mfc="none", mec="k", ms=7, zorder=7,
            label=lab("end (reference)"))


def _path_limits(a: Axes, xs: np.ndarray, ys: np.ndarray, aspect: float = 0.3) -> None:
    """Equal scales on both axes, the data's span plus 6 %, and the narrower side at least
    ``aspect`` of the wider (a straight line is not drawn in a square of empty space)."""
    xs, ys = xs[np.isfinite(xs)], ys[np.isfinite(ys)]
    sx, sy = np.ptp(xs), np.ptp(ys)
    big = max(sx, sy, 1e-3)
    sx, sy = max(sx, aspect * big) * 1.06, max(sy, aspect * big) * 1.06
    cx, cy = (xs.max() + xs.min()) / 2, (ys.max() + ys.min()) / 2
    a.set_xlim(cx - sx / 2, cx + sx / 2)
    a.set_ylim(cy - sy / 2, cy + sy / 2)
    a.set_aspect("equal", adjustable="box")
    # the box shrinks to the aspect inside its layout cell: kept at the cell's left, so a
    # legend beside it stays in the margin the layout made for it
    a.set_anchor("W")


def path(a: Axes, res: Result, inset: bool = True) -> None:
    """The robot's path against the reference: reference dashed on top, both starts and ends
    marked (each in the legend), the initial offset drawn, equal scales; the start enlarged
    (``start_inset``, once the figure is laid out) when the offset is small against the
    path."""
    _draw_path(a, res, True)
    a.set(xlabel="x [m]", ylabel="y [m]", title="path")
    xs, ys = np.r_[_state(res, "x"), _ref(res, "x_r")], np.r_[_state(res, "y"), _ref(res, "y_r")]
    _path_limits(a, xs, ys)
    a.grid(alpha=0.3)
    a._sbtwr_inset = inset  # type: ignore[attr-defined]


def start_inset(a: Axes, res: Result, size: float = 0.34) -> Axes | None:
    """An inset enlarging the start, where it covers no point of the path nor the legend;
    None when the offset is large against the path or no such place exists."""
    xr, yr = _ref(res, "x_r"), _ref(res, "y_r")
    x, y = _state(res, "x"), _state(res, "y")
    offset = float(np.hypot(x[0] - xr[0], y[0] - yr[0]))
    extent = max(np.ptp(np.r_[x, xr]), np.ptp(np.r_[y, yr]), 1e-9)
    if not 0 < offset < 0.08 * extent:
        return None
    renderer = a.figure._get_renderer()
    leg = a.get_legend()
    avoid = [leg.get_window_extent(renderer)] if leg is not None else []
    w = size
    h = size * a.bbox.width / max(a.bbox.height, 1.0)  # square on the page
    corner = style.free_box(a, w, h, avoid)
    if corner is None:
        return None
    ins = a.inset_axes((*corner, w, h))
    _draw_path(ins, res, False)
    half = max(2.0 * offset, 0.1)
    mx, my = (x[0] + xr[0]) / 2, (y[0] + yr[0]) / 2
    ins.set_xlim(mx - half, mx + half)
    ins.set_ylim(my - half, my + half)
    ins.set_aspect("equal", adjustable="box")
    ins.tick_params(labelsize=6.5)
    ins.set_title("start, enlarged", fontsize=7.5, pad=2)
    ins.grid(alpha=0.3)
    return ins


# -- the summary panels ---------------------------------------------------------------------

@dataclass(frozen=True)
class Panel:
    """One axes of the summary figure: drawn by ``draw(axes, result)`` when ``when(result)``."""

    name: str
    draw: Callable[[Axes, Result], None]
    when: Callable[[Result], bool] = lambda res: True


def _position_errors(a: Axes, res: Result) -> None:
    td = res.time("t_u")
    es = {k: _diag(res, k) for k in ("e1", "e2")}
    f, unit = style.scaled([e for e in es.values() if e is not None], "m")
    for (k, e), what in zip(es.items(), ("along-track", "cross-track"), strict=True):
        if e is not None:
            style.plot(a, td, f * e, label=f"{style.symbol(k)} ({what})")
    a.axhline(0.0, color="k", lw=0.6)
    events(a, res)
    _finish(a, None, f"error [{unit}]", "tracking errors in the robot's frame")


def _heading_error(a: Axes, res: Result) -> None:
    e3 = _diag(res, "e3")
    f, unit = style.scaled(e3, "rad")
    style.plot(a, res.time("t_u"), f * e3, "C2", label=style.symbol("e3"))
    a.axhline(0.0, color="k", lw=0.6)
    events(a, res)
    _finish(a, None, f"{style.symbol('e3')} [{unit}]", "heading error", legend=False)


def _distance(a: Axes, res: Result) -> None:

    e = position_error(res.sim)
    positive = e[e > 0]
    if positive.size and positive.max() / positive.min() > 10:
        style.plot(a, res.t, np.maximum(e, 1e-7), "C0")
        a.set_yscale("log")
        title, f, unit = "distance to the reference (log scale)", 1.0, "m"
    else:  # within a decade a log axis has no readable ticks
        f, unit = style.scaled(e, "m")
        style.plot(a, res.t, f * e, "C0")
        title = "distance to the reference"
    events(a, res)
    a.grid(alpha=0.3, which="both")
    # the final value in the title: a label beside the line's end would sit on the line
    a.set(ylabel=f"$|p - p_r|$ [{unit}]", title=f"{title}; final {e[-1] * 1e3:.3g} mm")


def _tilt(a: Axes, res: Result) -> None:
    alpha = _state(res, "alpha")
    f, unit = style.scaled(alpha, "rad")
    style.plot(a, res.t, f * alpha, "C3", label=style.symbol("alpha"))
    est = _estimate(res, "alpha")
    if est is not None:
        style.plot(a, est[0], f * est[1], "C1", lw=0.8, ls=":", label="estimate")
    a.axhline(0.0, color="k", lw=0.6)
    events(a, res)
    _finish(a, None, f"{style.symbol('alpha')} [{unit}]", "tilt (positive: forward)",
            legend=est is not None)


def _speed_panel(state: str, ref: str, phi: str, unit: str, title: str
                 ) -> Callable[[Axes, Result], None]:
    def draw(a: Axes, res: Result) -> None:
        style.plot(a, res.t, _state(res, state), label=style.symbol(state), **style.ROBOT)
        est = _estimate(res, state)
        if est is not None:
            style.plot(a, *est, "C1", lw=0.8, ls=":", label="estimate")
        style.plot(a, res.t, _ref(res, ref), label=style.symbol(ref), **REF_STYLE)
        cmd = _diag(res, phi)
        if cmd is not None:  # on top: it coincides with the others once tracking
            style.plot(a, res.time("t_u"), cmd, label=f"commanded ({style.symbol(phi)})",
                       **style.COMMAND)
        events(a, res)
        _finish(a, None, f"{style.symbol(state)} [{unit}]", title)
    return draw


def _torques(a: Axes, res: Result) -> None:
    td = res.time("t_u")
    names = layout.inputs().names
    sides = {"tau_r": "right", "tau_l": "left"}
    for k, name in enumerate(names):
        side = f" ({sides[name]})" if name in sides else ""
        style.plot(a, td, res.u[:, k], lw=1.0, label=style.symbol(name) + side)
    a.axhline(0.0, color="k", lw=0.6)
    clip_spike(a, td, [res.u[:, k] for k in range(len(names))], names, "N m")
    events(a, res, label=False)
    _finish(a, "t [s]", "torque [N m]", "wheel torques (applied, after saturation)")


#: The summary figure's panels in order (filled row by row, two per row).
SUMMARY_PANELS: tuple[Panel, ...] = (
    Panel("path", path),
    Panel("errors", _position_errors, lambda r: _diag(r, "e1") is not None),
    Panel("distance", _distance),
    Panel("heading", _heading_error, lambda r: _diag(r, "e3") is not None),
    Panel("tilt", _tilt),
    Panel("speed", _speed_panel("v", "v_r", "phi2", "m/s", "forward speed")),
    Panel("yaw rate", _speed_panel("omega", "omega_r", "phi3", "rad/s", "yaw rate")),
    Panel("torques", _torques),
)


def summary(res: Result, title: str | None = None, fig: Figure | None = None,
            panels: Sequence[Panel] = SUMMARY_PANELS) -> Figure:
    """The run at a glance: path, tracking errors, distance, heading error, tilt, speed, yaw
    rate and wheel torques (the panels of ``panels`` the result has data for, two per row).

    Parameters
    ----------
    res : Result
        A run (``sbtwr.run_scenario``) or one read back (``sbtwr.load_result``).
    title : str, optional
        Default: ``res.title`` over the scenario's description.
    fig : Figure, optional
        Draw into this figure (default: a new pyplot figure of ``SIZES["summary"]``).
    panels : sequence of Panel
        Default ``SUMMARY_PANELS``.
    """
    fig = fig or new_figure(SIZES["summary"])
    with style.rc():
        shown = [p for p in panels if p.when(res)]
        rows = (len(shown) + 1) // 2
        ax = np.atleast_1d(fig.subplots(rows, 2, squeeze=False)).ravel()
        time_axes = []
        for a, p in zip(ax, shown, strict=False):
            p.draw(a, res)
            if p.name != "path":
                time_axes.append(a)
        for a in ax[len(shown):]:
            a.set_visible(False)
        for a in time_axes:
            a.set_xlabel("t [s]")
            a.set_xlim(res.t[0], res.t[-1])
        finish_figure(fig, _title_text(res, title))
        _insets(fig, res)
    return fig


def _title_text(res: Result, title: str | None) -> str:
    text = res.title if title is None else title
    if title is None and res.info.description:
        text += f"\n{res.info.description}"
    return text


def _insets(fig: Figure, res: Result) -> None:
    for a in list(fig.axes):
        if getattr(a, "_sbtwr_inset", False):
            start_inset(a, res)


def xy(res: Result, title: str | None = None, fig: Figure | None = None) -> Figure:
    """The path alone against the reference (default: a new pyplot figure)."""
    fig = fig or new_figure(SIZES["xy"])
    with style.rc():
        a = fig.subplots()
        path(a, res)
        (x0, x1), (y0, y1) = a.get_xlim(), a.get_ylim()
        width = fig.get_figwidth()  # the height follows the path's aspect: no empty bands
        fig.set_size_inches(width, float(np.clip(0.62 * width * (y1 - y0) / (x1 - x0) + 1.9,
                                                 3.2, 1.3 * width)))
        finish_figure(fig, _title_text(res, title))
        _insets(fig, res)
    return fig


# -- an adaptive controller's parameters ----------------------------------------------------

def _groups(res: Result) -> dict[str, np.ndarray]:
    """Positions in theta of each parameter group (``W_p``, ``c_p``, ...)."""
    out: dict[str, list[int]] = {}
    for i, n in enumerate(res.theta_names):
        out.setdefault(n.split("[", 1)[0], []).append(i)
    return {k: np.array(v) for k, v in out.items()}


def _rule_lines(a: Axes, t: np.ndarray, data: np.ndarray, cmap: str = "viridis") -> None:
    """One thin line per rule, coloured by rule index, with a colour bar."""
    import matplotlib as mpl

    n = data.shape[1]
    colours = mpl.colormaps[cmap](np.linspace(0, 1, max(n, 2)))
    for k in range(n):
        style.plot(a, t, data[:, k], color=colours[k], lw=0.8)
    sm = mpl.cm.ScalarMappable(cmap=cmap, norm=mpl.colors.Normalize(0, n - 1))
    a.figure.colorbar(sm, ax=a, label="rule", pad=0.01, aspect=30)


def learned(res: Result, title: str | None = None, fig: Figure | None = None) -> Figure:
    """An adaptive run, per network (posture/speed, yaw): the weights' change from their
    initial values (one line per rule), the largest drift of the centres (per input) and of
    the widths, and the learned term against the nominal model's (3 x 2 axes; default: a new
    pyplot figure)."""
    if res.theta is None:
        raise ValueError(f"{res.controller} is not adaptive: no learned parameters to plot")
    fig = fig or new_figure(SIZES["learned"])
    with style.rc():
        ax = fig.subplots(3, 2)
        for col, net in enumerate(("p", "y")):
            _learned_column(ax[:, col], res, net)
        for a in ax[:2].ravel():
            events(a, res, label=False)
            a.set_xlabel("t [s]")
        finish_figure(fig, _title_text(res, title))
    return fig


_NETWORKS = {"p": ("posture/speed network", "fhat_p", "f_p_nominal"),
             "y": ("yaw network", "fhat_y", "f_y_nominal")}


def _learned_column(ax: Sequence[Axes], res: Result, net: str) -> None:
    """The three axes of one network of ``learned``."""
    what, fhat, fnom = _NETWORKS[net]
    groups = _groups(res)
    tt, th, td = res.theta_t, res.theta, res.time("t_u")
    W, c, w = (groups.get(f"{g}_{net}") for g in ("W", "c", "omega"))
    sym_w = style.symbol(f"W_{net}")
    a = ax[0]
    head = f"{what}: weights {sym_w}"
    unit = "N m"
    if W is not None:
        f, unit = style.scaled(th[:, W] - th[0, W], "N m")
        _rule_lines(a, tt, f * (th[:, W] - th[0, W]))
        head += f" (initial mean {th[0, W].mean():.3g} N m)"
    a.set(ylabel=f"{sym_w} $-$ {sym_w}(0) [{unit}]", title=head)
    a.grid(alpha=0.3)
    a = ax[1]
    names = _network_inputs(res.controller).get(net, ())
    nin = max(len(names), 1)
    dc = np.abs(th[:, c] - th[0, c]).reshape(th.shape[0], -1, nin) if c is not None else None
    rel = np.abs(th[:, w] / th[0, w] - 1.0) if w is not None else None
    f, times = style.power([v for v in (dc, rel) if v is not None])
    if dc is not None:
        for k in range(nin):
            style.plot(a, tt, f * dc[:, :, k].max(axis=1), lw=1.0,
                       label=f"centres, input {style.symbol(names[k]) if names else k}")
    if rel is not None:
        style.plot(a, tt, f * rel.max(axis=1), "k--", lw=1.0, label="widths (relative)")
    a.set(ylabel=f"largest change over the rules{times}",
          title=f"centres {style.symbol(f'c_{net}')} (scaled inputs), widths "
                f"{style.symbol(f'omega_{net}')}")
    a.grid(alpha=0.3)
    a = ax[2]
    learned_term, nominal = _diag(res, fhat), _diag(res, fnom)
    if learned_term is not None:
        style.plot(a, td, learned_term, "C0", label=f"{style.symbol(fhat)} (learned)")
    if nominal is not None:
        style.plot(a, td, nominal, "C1", lw=1.0, ls="--",
                   label=f"{style.symbol(fnom)} (nominal model)")
    events(a, res)
    if learned_term is not None:
        clip_spike(a, td, [learned_term] + ([nominal] if nominal is not None else []),
                   [fhat] + ([fnom] if nominal is not None else []), "N m")
    _finish(a, "t [s]", "[N m]", f"learned term {style.symbol(fhat)} and the nominal model's")


def estimation(res: Result, title: str | None = None, fig: Figure | None = None) -> Figure:
    """A measured run: tilt and its estimate, the estimation errors of alpha and of the
    position (odometry), and the estimator's gyro biases against the true ones (2 x 2 axes;
    default: a new pyplot figure)."""
    if not res.has("xhat"):
        raise ValueError(f"{res.name} has no [sensors]: no estimate to plot")
    fig = fig or new_figure(SIZES["estimation"])
    s = layout.state()
    xh = res.sim.xhat  # type: ignore[attr-defined]
    n = xh.shape[0]
    t, x = res.time("t_u")[:n], res.x[:n]
    ia, ix, iy = s.index("alpha"), s.index("x"), s.index("y")
    sa = style.symbol("alpha")
    with style.rc():
        ax = fig.subplots(2, 2)
        a = ax[0, 0]
        f, unit = style.scaled([x[:, ia], xh[:, ia]], "rad")
        style.plot(a, t, f * x[:, ia], "C3", label=sa)
        style.plot(a, t, f * xh[:, ia], "C0", lw=0.8, label=f"{sa} estimate")
        a.set(xlabel="t [s]", ylabel=f"{sa} [{unit}]", title="tilt")
        a = ax[0, 1]
        err = xh[:, ia] - x[:, ia]
        f, unit = style.scaled(err, "rad")
        style.plot(a, t, f * err, "C0", lw=0.6)
        a.set(xlabel="t [s]", ylabel=f"[{unit}]", title=f"{sa} estimate $-$ {sa}")
        a = ax[1, 0]
        dist = ((xh[:, ix] - x[:, ix]) ** 2 + (xh[:, iy] - x[:, iy]) ** 2) ** 0.5
        f, unit = style.scaled(dist, "m")
        style.plot(a, t, f * dist, "C0")
        a.set(xlabel="t [s]", ylabel=f"[{unit}]",
              title=r"$|\hat p - p|$: position estimate (odometry) $-$ position")
        run = res.summary()
        _biases(ax[1, 1], res, run.get("sensors", {}).get("imu", {}).get("gyro_bias"))
        for a in ax.flat:
            a.grid(alpha=0.3)
        finish_figure(fig, (res.title + f", estimator {run.get('estimator', '?')}")
                      if title is None else title)
    return fig


def _biases(a: Axes, res: Result, bias: Sequence[float] | None) -> None:
    """The estimator's gyro biases against the true ones (dashed)."""
    if res.has("est"):
        est, names = res.sim.est, res.sim.est_names  # type: ignore[attr-defined]
        te = res.time("theta_t")[:est.shape[0]]
        cols = [names.index(b) for b in ("b_x", "b_y", "b_z") if b in names]
        f, unit = style.scaled([est[:, cols], np.asarray(bias or [0.0])], "rad/s")
        for k, axis in enumerate(("b_x", "b_y", "b_z")):
            if axis in names:
                style.plot(a, te, f * est[:, names.index(axis)], f"C{k}",
                           label=f"{style.symbol(axis)} estimate")
                if bias is not None:
                    a.axhline(f * bias[k], color=f"C{k}", ls="--", lw=0.8)
    else:
        unit = "rad/s"
    a.set(xlabel="t [s]", ylabel=f"[{unit}]", title="gyro biases (dashed: true)")


def _network_inputs(controller: str) -> dict[str, tuple[str, ...]]:
    """The inputs of each network of an adaptive controller (controllers.json)."""

    try:
        nets = controllers.spec(controller).get("networks", {})
    except Exception:  # a result read back whose controller is not generated here
        return {}
    return {k: tuple(v["inputs"]) for k, v in nets.items()}


# -- what to draw ---------------------------------------------------------------------------

def kinds_for(res: Result) -> tuple[str, ...]:
    """The figures a run has data for: summary and xy, learned for an adaptive one and
    estimation for a measured one (closed on an estimate from sensors)."""
    return ("summary", "xy") + (("learned",) if res.theta is not None else ()) + (
        ("estimation",) if res.has("xhat") else ())


def save_kind(res: Result, kind: str, path: Path) -> list[Path]:
    """Write the ``kind`` figure of a run as ``path`` in each of ``style.formats()`` (without
    pyplot); returns the files."""
    return save(plot(res, kind, fig=file_figure(SIZES[kind])), path)


def plot(res: Result, kind: str = "summary", **kw: Any) -> Figure:
    """A figure of a run: ``kind`` ``"summary"`` (the run at a glance), ``"xy"`` (the path),
    ``"learned"`` (an adaptive controller's parameters) or ``"estimation"`` (a measured run's
    estimate); keywords go to that function (``title``, ``fig``). Returns the
    ``matplotlib.figure.Figure``."""
    fns = {"summary": summary, "xy": xy, "learned": learned, "estimation": estimation}
    if kind not in fns:

        raise InputError(describe(None, "kind", kind, f"must be {one_of(KINDS)}"))
    return fns[kind](res, **kw)

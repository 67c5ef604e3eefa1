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

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import layout
from .metrics import position_error
from ..control import controllers
from ..core.errors import InputError, describe, one_of

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .result import Result

KINDS = ("summary", "xy", "learned", "estimation")
#: Size [in] and resolution [dpi] of each kind of figure.
SIZES = {"summary": (11, 12), "xy": (6.5, 6), "learned": (11, 9), "estimation": (11, 7)}
DPI = {"summary": 100, "xy": 100, "learned": 100, "estimation": 100}
REF_STYLE = {"color": "k", "ls": "--", "lw": 1.2, "zorder": 5}
ROBOT_STYLE = {"color": "C0", "lw": 2.0, "alpha": 0.85, "zorder": 3}
#: A value is clipped off an axis when it exceeds this many times the rest of the run's range.
SPIKE_RATIO = 1.5


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A pyplot figure (constrained layout): shown by the user's backend."""
    import matplotlib.pyplot as plt

    return plt.figure(figsize=figsize, layout="constrained")


def file_figure(figsize: tuple[float, float]) -> Figure:
    """A figure outside pyplot (constrained layout), for writing to a file: it needs no
    backend, is never shown and is freed with its last reference."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def save(fig: Figure, path: Path, dpi: int = 100) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix) and close it if pyplot holds it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    if getattr(fig.canvas, "manager", None) is not None and "matplotlib.pyplot" in sys.modules:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path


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
    """Plant events (a payload step, ...) as dotted vertical lines, labelled."""
    for t, what in res.info.events:
        a.axvline(t, color="0.3", lw=0.9, ls=":", zorder=1)
        if label:
            a.annotate(f"plant change: {what}", (t, 1.0), xycoords=("data", "axes fraction"),
                       xytext=(3, -3), textcoords="offset points", va="top", ha="left",
                       fontsize=7, color="0.3", rotation=90)


def clip_spike(a: Axes, t: np.ndarray, ys: Sequence[np.ndarray], labels: Sequence[str],
               unit: str, settle: float | None = None) -> bool:
    """Limit the y axis to the run after its first ``settle`` seconds (default: 2 % of the
    run, at most 0.5 s) when the values before exceed that range ``SPIKE_RATIO`` times, and
    note the clipped peak; returns whether it clipped."""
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
    notes = []
    for y, name in zip(stacked, labels, strict=True):
        k = int(np.nanargmax(np.abs(y)))
        if abs(y[k]) > hi or y[k] < lo:
            notes.append(f"{name} = {y[k]:.3g} {unit} at t = {t[k]:.3g} s")
    a.annotate("off scale: " + "; ".join(notes), (0.01, 0.98), xycoords="axes fraction",
               va="top", ha="left", fontsize=7.5, color="0.25",
               bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.7", "alpha": 0.9},
               zorder=10)
    return True


def _finish(a: Axes, xlabel: str | None, ylabel: str, title: str, legend: bool = True) -> None:
    a.set(ylabel=ylabel, title=title)
    if xlabel:
        a.set_xlabel(xlabel)
    a.grid(alpha=0.3)
    if legend and a.get_legend_handles_labels()[0]:
        a.legend(loc="best", fontsize=8)


def _empty_corner(a: Axes, xs: np.ndarray, ys: np.ndarray) -> tuple[float, float]:
    """The lower-left corner (axes fraction) of the quadrant with the fewest path points."""
    x0, x1 = a.get_xlim()
    y0, y1 = a.get_ylim()
    fx, fy = (xs - x0) / (x1 - x0), (ys - y0) / (y1 - y0)
    corners = [(0.02, 0.56), (0.56, 0.56), (0.02, 0.04), (0.56, 0.04)]
    counts = [np.sum((fx > cx - 0.02) & (fx < cx + 0.44) & (fy > cy - 0.02) & (fy < cy + 0.42))
              for cx, cy in corners]
    return corners[int(np.argmin(counts))]


# -- the path -----------------------------------------------------------------------------

def path(a: Axes, res: Result, inset: bool = True) -> None:
    """The robot's path against the reference: reference dashed on top, both starts and ends
    marked, the initial offset drawn; an inset enlarges the start when the offset is small
    against the path."""
    xr, yr = _ref(res, "x_r"), _ref(res, "y_r")
    x, y = _state(res, "x"), _state(res, "y")
    offset = float(np.hypot(x[0] - xr[0], y[0] - yr[0]))

    def draw(ax: Axes, legend: bool) -> None:
        ax.plot(x, y, label="robot", **ROBOT_STYLE)
        ax.plot(xr, yr, label="reference", **REF_STYLE)
        ax.plot([x[0], xr[0]], [y[0], yr[0]], color="C3", lw=1.0, zorder=6,
                label=f"initial offset {offset * 1e3:.0f} mm" if legend else None)
        ax.plot(x[0], y[0], "o", color="C0", ms=6, zorder=7, label="start" if legend else None)
        ax.plot(xr[0], yr[0], "s", mfc="none", mec="k", ms=7, zorder=7)
        ax.plot(x[-1], y[-1], "X", color="C0", ms=8, zorder=7,
                label="end (robot, reference)" if legend else None)
        ax.plot(xr[-1], yr[-1], "D", mfc="none", mec="k", ms=7, zorder=7)

    draw(a, True)
    a.set(xlabel="x [m]", ylabel="y [m]", title="path")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(alpha=0.3)
    a.legend(loc="best", fontsize=7.5)
    extent = max(np.ptp(np.r_[x, xr]), np.ptp(np.r_[y, yr]), 1e-9)
    if inset and 0 < offset < 0.08 * extent:
        cx, cy = _empty_corner(a, np.r_[x, xr], np.r_[y, yr])
        ins = a.inset_axes((cx, cy, 0.42, 0.4))
        draw(ins, False)
        half = max(2.0 * offset, 0.1)
        mx, my = (x[0] + xr[0]) / 2, (y[0] + yr[0]) / 2
        ins.set_xlim(mx - half, mx + half)
        ins.set_ylim(my - half, my + half)
        ins.set_aspect("equal", adjustable="box")
        ins.tick_params(labelsize=6.5)
        ins.set_title("start, enlarged", fontsize=7.5, pad=2)
        ins.grid(alpha=0.3)


# -- the summary panels ---------------------------------------------------------------------

@dataclass(frozen=True)
class Panel:
    """One axes of the summary figure: drawn by ``draw(axes, result)`` when ``when(result)``."""

    name: str
    draw: Callable[[Axes, Result], None]
    when: Callable[[Result], bool] = lambda res: True


def _position_errors(a: Axes, res: Result) -> None:
    td = res.time("t_u")
    for k, what in (("e1", "along-track"), ("e2", "cross-track")):
        e = _diag(res, k)
        if e is not None:
            a.plot(td, e, label=f"{k} ({what})")
    a.axhline(0.0, color="k", lw=0.6)
    events(a, res)
    _finish(a, None, "error [m]", "tracking errors in the robot's frame")


def _heading_error(a: Axes, res: Result) -> None:
    e3 = _diag(res, "e3")
    a.plot(res.time("t_u"), e3, "C2", label="e3")
    a.axhline(0.0, color="k", lw=0.6)
    events(a, res)
    _finish(a, None, "e3 [rad]", "heading error", legend=False)


def _distance(a: Axes, res: Result) -> None:

    e = position_error(res.sim)
    positive = e[e > 0]
    if positive.size and positive.max() / positive.min() > 10:
        a.semilogy(res.t, np.maximum(e, 1e-7), "C0")
        title = "distance to the reference (log scale)"
    else:  # within a decade a log axis has no readable ticks
        a.plot(res.t, e, "C0")
        title = "distance to the reference"
    a.annotate(f"final {e[-1] * 1e3:.3g} mm", (1.0, e[-1]), xycoords=("axes fraction", "data"),
               xytext=(-4, 6), textcoords="offset points", ha="right", fontsize=8)
    events(a, res)
    a.grid(alpha=0.3, which="both")
    a.set(ylabel="|p - p_r| [m]", title=title)


def _tilt(a: Axes, res: Result) -> None:
    a.plot(res.t, _state(res, "alpha"), "C3", label="alpha")
    est = _estimate(res, "alpha")
    if est is not None:
        a.plot(*est, "C1", lw=0.8, ls=":", label="estimate")
    a.axhline(0.0, color="k", lw=0.6)
    events(a, res)
    _finish(a, None, "alpha [rad]", "tilt (positive: forward)", legend=est is not None)


def _speed_panel(state: str, ref: str, phi: str, unit: str, title: str
                 ) -> Callable[[Axes, Result], None]:
    def draw(a: Axes, res: Result) -> None:
        a.plot(res.t, _state(res, state), "C0", lw=1.6, label=state)
        cmd = _diag(res, phi)
        if cmd is not None:
            a.plot(res.time("t_u"), cmd, "C2", lw=1.0, ls=":", label=f"commanded ({phi})")
        est = _estimate(res, state)
        if est is not None:
            a.plot(*est, "C1", lw=0.8, ls=":", label="estimate")
        a.plot(res.t, _ref(res, ref), label=ref, **REF_STYLE)
        events(a, res)
        _finish(a, None, f"{state} [{unit}]", title)
    return draw


def _torques(a: Axes, res: Result) -> None:
    td = res.time("t_u")
    names = layout.inputs().names
    labels = {"tau_r": "tau_r (right)", "tau_l": "tau_l (left)"}
    for k, name in enumerate(names):
        a.plot(td, res.u[:, k], lw=1.0, label=labels.get(name, name))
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
    _suptitle(fig, res, title)
    return fig


def _suptitle(fig: Figure, res: Result, title: str | None) -> None:
    text = res.title if title is None else title
    if title is None and res.info.description:
        text += f"\n{res.info.description}"
    fig.suptitle(text, fontsize=11)


def xy(res: Result, title: str | None = None, fig: Figure | None = None) -> Figure:
    """The path alone against the reference (default: a new pyplot figure)."""
    fig = fig or new_figure(SIZES["xy"])
    a = fig.subplots()
    path(a, res)
    _suptitle(fig, res, title)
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
        a.plot(t, data[:, k], color=colours[k], lw=0.8)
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
    groups = _groups(res)
    inputs = _network_inputs(res.controller)
    tt, th = res.theta_t, res.theta
    ax = fig.subplots(3, 2)
    td = res.time("t_u")
    for col, (net, what, fhat, fnom) in enumerate((
            ("p", "posture/speed network", "fhat_p", "f_p_nominal"),
            ("y", "yaw network", "fhat_y", "f_y_nominal"))):
        W, c, w = (groups.get(f"{g}_{net}") for g in ("W", "c", "omega"))
        a = ax[0, col]
        if W is not None:
            _rule_lines(a, tt, th[:, W] - th[0, W])
        a.set(ylabel=f"W_{net} - W_{net}(0) [N m]", title=f"{what}: weights W_{net}")
        if W is not None:
            a.annotate(f"initial W_{net} = {th[0, W].mean():.3g} N m", (0.01, 0.02),
                       xycoords="axes fraction", fontsize=7.5, color="0.3")
        a.grid(alpha=0.3)
        a.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3), useMathText=True)
        a = ax[1, col]
        if c is not None:
            names = inputs.get(net, ())
            nin = max(len(names), 1)
            dc = np.abs(th[:, c] - th[0, c]).reshape(th.shape[0], -1, nin)
            for k in range(nin):
                a.plot(tt, dc[:, :, k].max(axis=1), lw=1.0,
                       label=f"centres, input {names[k] if names else k}")
        if w is not None:
            rel = np.abs(th[:, w] / th[0, w] - 1.0)
            a.plot(tt, rel.max(axis=1), "k--", lw=1.0, label="widths (relative)")
        a.set(ylabel="largest change over the rules [1]",
              title=f"centres c_{net} (scaled inputs), widths omega_{net}")
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=7)
        a = ax[2, col]
        learned_term, nominal = _diag(res, fhat), _diag(res, fnom)
        if learned_term is not None:
            a.plot(td, learned_term, "C0", label=f"{fhat} (learned)")
        if nominal is not None:
            a.plot(td, nominal, "C1", lw=1.0, ls="--", label=f"{fnom} (nominal model)")
        events(a, res)
        if learned_term is not None:
            clip_spike(a, td, [learned_term] + ([nominal] if nominal is not None else []),
                       [fhat] + ([fnom] if nominal is not None else []), "N m")
        _finish(a, "t [s]", "[N m]", f"learned term {fhat} and the nominal model's")
    for a in ax[:2].ravel():
        events(a, res, label=False)
        a.set_xlabel("t [s]")
    _suptitle(fig, res, title)
    return fig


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
    ax = fig.subplots(2, 2)
    a = ax[0, 0]
    a.plot(t, x[:, ia], "C3", label="alpha")
    a.plot(t, xh[:, ia], "C0", lw=0.8, label="alpha estimate")
    a.set(xlabel="t [s]", ylabel="[rad]", title="tilt")
    a.legend(loc="best")
    a = ax[0, 1]
    a.plot(t, xh[:, ia] - x[:, ia], "C0", lw=0.6)
    a.set(xlabel="t [s]", ylabel="[rad]", title="alpha estimate - alpha")
    a = ax[1, 0]
    a.plot(t, ((xh[:, ix] - x[:, ix]) ** 2 + (xh[:, iy] - x[:, iy]) ** 2) ** 0.5, "C0")
    a.set(xlabel="t [s]", ylabel="[m]", title="|position estimate - position| (odometry)")
    a = ax[1, 1]
    run = res.summary()
    bias = run.get("sensors", {}).get("imu", {}).get("gyro_bias")
    if res.has("est"):
        est, names = res.sim.est, res.sim.est_names  # type: ignore[attr-defined]
        te = res.time("theta_t")[:est.shape[0]]
        for k, axis in enumerate(("b_x", "b_y", "b_z")):
            if axis in names:
                a.plot(te, est[:, names.index(axis)], f"C{k}", label=f"{axis} estimate")
                if bias is not None:
                    a.axhline(bias[k], color=f"C{k}", ls="--", lw=0.8)
        a.legend(loc="best")
    a.set(xlabel="t [s]", ylabel="[rad/s]", title="gyro biases (dashed: true)")
    for a in ax.flat:
        a.grid(alpha=0.3)
    fig.suptitle((res.title + f", estimator {run.get('estimator', '?')}") if title is None
                 else title)
    return fig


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


def save_kind(res: Result, kind: str, path: Path) -> Path:
    """Write the ``kind`` figure of a run to ``path`` (without pyplot)."""
    return save(plot(res, kind, fig=file_figure(SIZES[kind])), path, dpi=DPI[kind])


def plot(res: Result, kind: str = "summary", **kw: Any) -> Figure:
    """A figure of a run: ``kind`` ``"summary"`` (the run at a glance), ``"xy"`` (the path),
    ``"learned"`` (an adaptive controller's parameters) or ``"estimation"`` (a measured run's
    estimate); keywords go to that function (``title``, ``fig``). Returns the
    ``matplotlib.figure.Figure``."""
    fns = {"summary": summary, "xy": xy, "learned": learned, "estimation": estimation}
    if kind not in fns:

        raise InputError(describe(None, "kind", kind, f"must be {one_of(KINDS)}"))
    return fns[kind](res, **kw)

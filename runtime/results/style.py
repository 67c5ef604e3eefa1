"""The one style of every figure sbtwr draws: sizes, fonts, symbols, output formats, and the
placement of legends, insets and notes where they cover no data.

Every figure is drawn in ``figure(...)`` (constrained layout, so titles and labels stay inside
the canvas) and written by ``save``: in each of ``formats()`` (``--figure-format png,pdf,svg``)
at ``dpi()`` (``--dpi``, default ``DPI`` for PNG; PDF and SVG are vector). Names of the model
are written as mathtext symbols (``symbol``); values are put in units with an SI prefix that
gives readable ticks (``scaled``) instead of an offset text over the title.
"""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.errors import InputError, describe, did_you_mean, one_of

if TYPE_CHECKING:
    from collections.abc import Iterator

    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Formats a figure can be written in, and the default resolution of PNG [dpi].
FORMATS = ("png", "pdf", "svg")
DPI = 200
#: Sizes [in] of each kind of figure.
SIZES = {"summary": (11, 12), "xy": (7.5, 6), "learned": (11, 9), "estimation": (11, 7),
         "compare": (11, 9), "montecarlo": (11, 4.2), "study": (11, 7)}
#: The figures' matplotlib settings (applied while each is drawn and written).
RC = {"font.size": 9, "axes.titlesize": 9.5, "axes.labelsize": 9, "legend.fontsize": 8,
      "xtick.labelsize": 8, "ytick.labelsize": 8, "figure.titlesize": 11,
      "axes.formatter.useoffset": False, "axes.formatter.limits": (-4, 5),
      "axes.formatter.use_mathtext": False, "mathtext.fontset": "dejavusans",
      "svg.fonttype": "none", "pdf.fonttype": 42, "legend.framealpha": 0.9}
#: Robot, reference and commanded lines: the same in every figure.
ROBOT = {"color": "C0", "lw": 1.8, "alpha": 0.9, "zorder": 3}
REF = {"color": "k", "ls": "--", "lw": 1.1, "zorder": 5}
COMMAND = {"color": "C3", "ls": "-.", "lw": 1.2, "zorder": 6}

_output: dict[str, Any] = {"formats": ("png",), "dpi": DPI}

#: Names of the model as mathtext (``symbol``); any other name is shown as written.
SYMBOLS = {
    "alpha": r"\alpha", "theta": r"\theta", "omega": r"\omega", "v": "v", "x": "x", "y": "y",
    "alpha_dot": r"\dot\alpha", "v_r": "v_r", "omega_r": r"\omega_r", "x_r": "x_r",
    "y_r": "y_r", "e1": "e_1", "e2": "e_2", "e3": "e_3", "phi2": r"\varphi_2",
    "phi3": r"\varphi_3", "tau_r": r"\tau_r", "tau_l": r"\tau_l", "fhat_p": r"\hat f_p",
    "fhat_y": r"\hat f_y", "f_p_nominal": r"f_{p,\mathrm{nom}}",
    "f_y_nominal": r"f_{y,\mathrm{nom}}", "W_p": "W_p", "W_y": "W_y", "c_p": "c_p",
    "c_y": "c_y", "omega_p": r"\omega_p", "omega_y": r"\omega_y", "b_x": "b_x", "b_y": "b_y",
    "b_z": "b_z", "omega_alpha": r"\omega_\alpha", "theta_dot": r"\dot\theta",
    "phi2_dot": r"\dot\varphi_2", "phi3_dot": r"\dot\varphi_3",
    # the sensors' channels (the measurement registry's names): gyro rates, specific force,
    # the wheels' angles from the encoders, the motors' currents
    "gyro_x": r"\omega_x", "gyro_y": r"\omega_y", "gyro_z": r"\omega_z", "accel_x": "a_x",
    "accel_y": "a_y", "accel_z": "a_z", "enc_r": r"\phi_r", "enc_l": r"\phi_l",
    "current_r": "i_r", "current_l": "i_l",
}


def symbol(name: str) -> str:
    """``name`` as mathtext (``"alpha"`` -> ``"$\\alpha$"``), or as written if not a symbol."""
    return f"${SYMBOLS[name]}$" if name in SYMBOLS else name


def set_output(formats: Sequence[str] | None = None, dpi: int | None = None) -> None:
    """The formats and PNG resolution every ``save`` writes (the CLI's ``--figure-format``
    and ``--dpi``); None keeps the current one."""
    if formats is not None:
        _output["formats"] = tuple(formats)
    if dpi is not None:
        _output["dpi"] = int(dpi)


def formats() -> tuple[str, ...]:
    return tuple(_output["formats"])


def dpi() -> int:
    return int(_output["dpi"])


def parse_formats(text: str, where: str = "--figure-format") -> tuple[str, ...]:
    """``"png,pdf"`` -> ``("png", "pdf")``; InputError naming ``where`` otherwise."""
    items = tuple(dict.fromkeys(p.strip().lower() for p in str(text).split(",") if p.strip()))
    for f in items:
        if f not in FORMATS:
            raise InputError(describe(None, where, text, f"{did_you_mean(f, FORMATS)}formats: "
                                      f"{one_of(FORMATS)}, one or several, comma-separated"))
    if not items:
        raise InputError(describe(None, where, text, f"name one or more of {one_of(FORMATS)}"))
    return items


@contextmanager
def rc() -> Iterator[None]:
    """The figures' settings (``RC``) inside the block."""
    import matplotlib as mpl

    with mpl.rc_context(RC):
        yield


def file_figure(figsize: tuple[float, float]) -> Figure:
    """A figure outside pyplot (constrained layout), for writing to a file: it needs no
    backend, is never shown and is freed with its last reference. It is made at ``dpi()`` on
    an Agg canvas, so the layout pass that places legends and notes and the PNG's own drawing
    share one renderer and its measured texts (drawn at another resolution, every text is
    measured again)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    with rc():
        fig = Figure(figsize=figsize, layout="constrained", dpi=dpi())
    FigureCanvasAgg(fig)
    return fig


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A pyplot figure (constrained layout): shown by the user's backend."""
    import matplotlib.pyplot as plt

    with rc():
        return plt.figure(figsize=figsize, layout="constrained")


def save(fig: Figure, path: str | Path) -> list[Path]:
    """Write ``fig`` as ``path`` with each suffix of ``formats()`` (PNG at ``dpi()``), and close
    it if pyplot holds it; returns the files written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    written = []
    with rc(), _layout_kept(fig):
        for fmt in formats():
            out = path.with_suffix(f".{fmt}")
            if fmt == "png" and _own_png(fig):
                # drawn once: savefig would lay the figure out again first (one more draw)
                # though the layout is final; the canvas draws it at dpi() as savefig would
                fig.canvas.print_png(out, metadata={"Software": "sbtwr"})
            else:
                fig.savefig(out, dpi=dpi() if fmt == "png" else 72,
                            metadata={"Software": "sbtwr"} if fmt == "png" else None)
            written.append(out)
    if getattr(fig.canvas, "manager", None) is not None and "matplotlib.pyplot" in sys.modules:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return written


@contextmanager
def _layout_kept(fig: Figure) -> Iterator[None]:
    """A figure that ``finish_figure`` laid out is written in that layout: the one its legends,
    notes and labels were placed in (a constrained layout run again as the file is drawn could
    move the axes under them), and the file costs one draw, not two layout passes and a draw.
    The figure keeps its layout engine after (a user may change it and draw again)."""
    engine = fig.get_layout_engine()
    if not getattr(fig, "_sbtwr_laid_out", False) or engine is None:
        yield
        return
    fig.set_layout_engine("none")
    try:
        yield
    finally:
        fig.set_layout_engine(engine)


def _own_png(fig: Figure) -> bool:
    """Whether ``fig`` is a ``file_figure`` (an Agg canvas at ``dpi()``, outside pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return (type(fig.canvas) is FigureCanvasAgg and fig.dpi == dpi()
            and getattr(fig.canvas, "manager", None) is None)


def finish_figure(fig: Figure, title: str | None = None) -> Figure:
    """The figure's title wrapped to its width, then every legend and note (the text an axes
    keeps as ``_sbtwr_note``, or a function giving it at the axes' final limits, e.g.
    ``plots.clip_spike``'s) placed where it covers no data
    (``place_legends``, ``note``), all from one layout pass; the figure is laid out again only
    when a legend or note went outside its axes (then every placement is checked again in the
    new layout). Drawn so, a summary figure costs 3 draws where it cost 6."""
    if title is not None:
        fig.suptitle(wrap_title(fig, title))
    wrap_titles(fig)
    fig.draw_without_rendering()  # the one layout pass
    limits = [(a.get_xlim(), a.get_ylim()) for a in fig.axes]
    place_events(fig)  # first: it may give an axes headroom, which moves its data
    # headroom changes the tick labels, so the layout: then the file's own draw lays it out
    current = limits == [(a.get_xlim(), a.get_ylim()) for a in fig.axes]
    relaid = place_legends(fig, drawn=True, passes=1)
    notes = {}
    for a in fig.axes:
        text = getattr(a, "_sbtwr_note", None)
        text = text() if callable(text) else text  # written at the final limits
        if text:
            notes[a] = note(a, wrap_note(a, text), drawn=True)
            relaid |= notes[a] is a.title
    if relaid:
        current = not place_legends(fig)  # laid out again (events included) unless stale
        renderer = fig._get_renderer()
        for a, t in notes.items():  # a note inside that the new layout put over data
            if t is not a.title and covered(t.get_window_extent(renderer), vertices(a)):
                t.remove()
                if note(a, t.get_text(), drawn=True) is a.title:
                    fig.draw_without_rendering()
                    current = True
    fig._sbtwr_laid_out = current  # type: ignore[attr-defined]  # see _layout_kept
    return fig


#: Places of an event's label beside its vertical line: (y [axes fraction], offset [pt],
#: alignment), tried in order: right of the line at the top, left of it, then at the bottom.
EVENT_PLACES = ((1.0, (3, -3), "left", "top"), (1.0, (-3, -3), "right", "top"),
                (0.0, (3, 3), "left", "bottom"), (0.0, (-3, 3), "right", "bottom"))


def event_label(a: Axes, t: float, text: str) -> Any:
    """The label of an event at time ``t`` [s] beside its line, kept in ``a._sbtwr_events``
    for ``place_events``."""
    y, offset, ha, va = EVENT_PLACES[0]
    ann = a.annotate(text, (t, y), xycoords=("data", "axes fraction"), xytext=offset,
                     textcoords="offset points", va=va, ha=ha, fontsize=7, color="0.3")
    a._sbtwr_events = [*getattr(a, "_sbtwr_events", []), ann]  # type: ignore[attr-defined]
    return ann


def place_events(fig: Figure) -> None:
    """Each event label (``event_label``) at the first of ``EVENT_PLACES`` where it crosses no
    plotted point, box (a legend or note already placed) or other label and stays inside its
    axes; where there is none,
    the axes get headroom above the data (their upper limit raised) and the label goes to the
    top. Call when the figure is laid out."""
    renderer = fig._get_renderer()
    for a in fig.axes:
        labels = getattr(a, "_sbtwr_events", ())
        if not labels:
            continue
        boxes = [t.get_window_extent(renderer) for t in a.texts
                 if t.get_bbox_patch() is not None]
        if a.get_legend() is not None:
            boxes.append(a.get_legend().get_window_extent(renderer))
        for ann in labels:
            if not _free_place(a, ann, boxes, renderer):
                _headroom(a, ann.get_window_extent(renderer).height + 6 * fig.dpi / 72)
                _event_at(ann, *EVENT_PLACES[0 if _fits(a, ann, 0, renderer) else 1])
            boxes.append(ann.get_window_extent(renderer))


def _event_at(ann: Any, y: float, offset: tuple[float, float], ha: str, va: str) -> None:
    ann.xy = (ann.xy[0], y)
    ann.set(position=offset, ha=ha, va=va)


def _fits(a: Axes, ann: Any, k: int, renderer: Any) -> bool:
    """Whether the label at ``EVENT_PLACES[k]`` stays inside the axes' width."""
    _event_at(ann, *EVENT_PLACES[k])
    box = ann.get_window_extent(renderer)
    return a.bbox.x0 <= box.x0 and box.x1 <= a.bbox.x1


def _free_place(a: Axes, ann: Any, boxes: Sequence[Any], renderer: Any) -> bool:
    """Put ``ann`` at the first free place of ``EVENT_PLACES``; whether there was one."""
    pts = vertices(a)
    for k in range(len(EVENT_PLACES)):
        if not _fits(a, ann, k, renderer):
            continue
        box = ann.get_window_extent(renderer)
        if covered(box, pts, margin=0.0) == 0 and not any(box.overlaps(b) for b in boxes):
            return True
    return False


def _headroom(a: Axes, pixels: float) -> None:
    """Raise the upper y limit of ``a`` so that a band ``pixels`` high above the data is free
    (in the axis' scale: linear or log)."""
    scale = a.yaxis.get_transform()
    lo, hi = scale.transform(np.array(a.get_ylim()))
    frac = min(0.4, pixels / max(a.bbox.height, 1.0))
    top = scale.inverted().transform(np.array([lo + (hi - lo) / (1.0 - frac)]))[0]
    a.set_ylim(a.get_ylim()[0], top)


def wrap_title(fig: Figure, text: str, fontsize: float = 11.0) -> str:
    """``text`` wrapped (each of its lines) to the width of ``fig``: a title never leaves the
    canvas."""
    chars = max(20, int(fig.get_figwidth() * 72 / (0.56 * fontsize)))
    return "\n".join(fill(line, chars) for line in text.split("\n"))


def fill(text: str, chars: int) -> str:
    """``textwrap.fill`` that never breaks inside ``$...$`` (mathtext must stay whole)."""
    parts = text.split("$")
    kept = "$".join(p.replace(" ", "\0") if i % 2 else p for i, p in enumerate(parts))
    return textwrap.fill(kept, chars).replace("\0", " ")


def thin(size: int, coords: Sequence[np.ndarray], columns: int) -> np.ndarray:
    """Indices (sorted) of the samples of a line of ``size`` points to draw at ``columns``
    pixel columns: the line cut into ``columns`` runs of ``m = ceil(size / columns)`` samples,
    and of each run its first and last sample and the samples of the lowest and highest
    value of each of ``coords`` (arrays of ``size``), and its first NaN (a gap stays a gap).

    This is the min/max envelope per pixel column ("M4" aggregation, Jugel et al., VLDB 2014):
    drawn at that resolution, the line covers the same pixels as the full one, so every peak
    and dip stays visible; a sample that is the extreme of its ``m`` neighbours on each side is
    always kept. With at most ``4 * columns`` samples the line is drawn whole."""
    if size <= 4 * columns:
        return np.arange(size)
    m = int(np.ceil(size / columns))
    pad = (-size) % m
    base = np.arange(0, size, m)
    keep = [base, np.minimum(base + m - 1, size - 1)]
    for c in coords:
        runs = np.r_[np.asarray(c, dtype=float), np.full(pad, np.nan)].reshape(-1, m)
        nan = np.isnan(runs)
        keep += [base + np.argmin(np.where(nan, np.inf, runs), axis=1),
                 base + np.argmax(np.where(nan, -np.inf, runs), axis=1)]
        gaps = nan.any(axis=1)
        keep.append((base + np.argmax(nan, axis=1))[gaps])
    k = np.unique(np.concatenate(keep))
    return k[k < size]


def columns(a: Axes) -> int:
    """Pixel columns ``a`` spans at most in a file written at ``dpi()`` (a vector format counts
    as that resolution too): the width of its columns of the grid (the whole cell: the layout
    only takes margins from it), or of its own box (an inset), at the larger of ``dpi()`` and
    the figure's own resolution."""
    fig = a.figure
    spec = a.get_subplotspec() if hasattr(a, "get_subplotspec") else None
    if spec is not None:
        width = len(spec.colspan) / spec.get_gridspec().ncols * fig.get_figwidth()
    else:
        width = a.get_position().width * fig.get_figwidth()
    return max(16, int(np.ceil(width * max(dpi(), fig.dpi))))


def plot(a: Axes, t: np.ndarray, y: np.ndarray, *args: Any, **kw: Any) -> Any:
    """``a.plot`` of the line (t, y) thinned to the pixel columns of ``a`` (``thin``: the
    extremes of both coordinates, so a path in the plane keeps its envelope too); the data
    kept in files are every sample."""
    t, y = np.asarray(t), np.asarray(y)
    k = thin(t.size, (t, y), columns(a))
    return a.plot(t[k], y[k], *args, **kw)


_PREFIXES = ((1.0, ""), (1e3, "m"), (1e6, "µ"), (1e9, "n"))


#: Units that ``scaled`` may give an SI prefix.
SCALABLE = ("m", "rad", "N m", "rad/s", "m/s", "m/s^2", "rad/s^2", "V", "A", "s")


def scaled(values: Sequence[np.ndarray] | np.ndarray, unit: str) -> tuple[float, str]:
    """(factor, unit) that put ``values`` in a unit with an SI prefix where their largest
    magnitude is at least 1 (``m`` -> ``mm``, ``rad`` -> ``mrad``): ticks without an offset."""
    parts = values if isinstance(values, list | tuple) else [values]
    finite = np.concatenate([np.asarray(v, dtype=float).ravel() for v in parts] or [[]])
    finite = finite[np.isfinite(finite)]
    peak = float(np.max(np.abs(finite))) if finite.size else 0.0
    if unit not in SCALABLE or peak == 0.0 or peak >= 1.0:
        return 1.0, unit
    for factor, prefix in _PREFIXES:
        if peak * factor >= 1.0:
            return factor, prefix + unit
    return _PREFIXES[-1][0], _PREFIXES[-1][1] + unit


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def power(values: Sequence[np.ndarray] | np.ndarray) -> tuple[float, str]:
    """(factor, text) for values without a unit: ``(1e8, " [×10⁻⁸]")`` when their largest
    magnitude is below 1e-3 (the label says it, instead of an offset text over the title),
    else ``(1.0, "")``."""
    parts = values if isinstance(values, list | tuple) else [values]
    finite = np.concatenate([np.asarray(v, dtype=float).ravel() for v in parts] or [[]])
    finite = finite[np.isfinite(finite)]
    peak = float(np.max(np.abs(finite))) if finite.size else 0.0
    if peak == 0.0 or peak >= 1e-3:
        return 1.0, ""
    k = int(np.floor(np.log10(peak)))
    return 10.0 ** -k, f" [×10{str(k).translate(_SUPERSCRIPT)}]"


def unit_label(unit: str) -> str:
    """A unit as printed in a label, its powers as mathtext: ``"m/s^2"`` -> ``"m s$^{-2}$"``,
    ``"kg m^2"`` -> ``"kg m$^{2}$"``; a unit without a power as written (``"rad/s"``)."""
    if "^" not in unit:
        return unit
    num, _, den = unit.partition("/")
    parts = [(u, 1) for u in num.split()] + [(u, -1) for u in den.split()]
    out = []
    for u, sign in parts:
        base, _, power = u.partition("^")
        k = sign * int(power or 1)
        out.append(base if k == 1 else f"{base}$^{{{k}}}$")
    return " ".join(out)


# -- legends, insets and notes where they cover no data ------------------------------------

#: Places tried for a legend or note inside the axes, in order of preference.
PLACES = ("upper right", "upper left", "lower right", "lower left", "center right",
          "center left", "upper center", "lower center")


def vertices(a: Axes) -> np.ndarray:
    """Display coordinates (k, 2) of every plotted point of the lines of ``a`` inside it."""
    pts = []
    box = a.bbox
    for line in a.get_lines():
        if not line.get_visible():
            continue
        xy = np.asarray(line.get_xydata(), dtype=float)
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        if xy.size:
            d = line.get_transform().transform(xy)
            pts.append(d[(d[:, 0] >= box.x0) & (d[:, 0] <= box.x1) & (d[:, 1] >= box.y0)
                         & (d[:, 1] <= box.y1)])
    return np.vstack(pts) if pts else np.zeros((0, 2))


def covered(bbox: Any, pts: np.ndarray, margin: float = 1.0) -> int:
    """How many of ``pts`` (display coordinates) lie inside ``bbox`` (grown by ``margin``
    pixels)."""
    if pts.size == 0:
        return 0
    return int(np.sum((pts[:, 0] > bbox.x0 - margin) & (pts[:, 0] < bbox.x1 + margin)
                      & (pts[:, 1] > bbox.y0 - margin) & (pts[:, 1] < bbox.y1 + margin)))


def place_legends(fig: Figure, axes: Sequence[Axes] | None = None, drawn: bool = False,
                  passes: int = 3, **kw: Any) -> bool:
    """Give each axes with labelled lines a legend inside it where it covers no plotted point
    (``PLACES`` in order), else outside to its right. A legend inside changes no layout; one
    moved outside does, so the figure is laid out again and the placement checked again (up
    to ``passes`` passes). ``drawn``: the figure is laid out already (no first layout pass).
    Returns whether the last pass moved a legend outside (the layout is then stale)."""
    todo = [a for a in (axes if axes is not None else fig.axes)
            if a.get_legend_handles_labels()[0]]
    outside: set[int] = set()
    relaid = False
    for k in range(passes):
        if k or not drawn:
            fig.draw_without_rendering()  # the layout, so the points are where they will be
        renderer = fig._get_renderer()  # any canvas's (matplotlib >= 3.6)
        relaid = False
        for a in todo:
            if id(a) in outside:
                continue
            pts = vertices(a)
            leg = a.get_legend()
            if leg is not None and covered(leg.get_window_extent(renderer), pts) == 0:
                continue
            for loc in PLACES:
                leg = a.legend(loc=loc, **kw)
                if covered(leg.get_window_extent(renderer), pts) == 0:
                    break
            else:
                a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **kw)
                outside.add(id(a))
                relaid = True
        if not relaid:
            return False
    return relaid


def wrap_titles(fig: Figure) -> None:
    """Every axes title wrapped to its axes' width (a title wider than its axes would run
    into its neighbour or off the canvas). The width is its grid cell's less the margins of
    the layout's first guess, 10 % narrower, so no layout pass is needed."""
    for a in fig.axes:
        title = a.get_title()
        if not title:
            continue
        size = a.title.get_fontsize()
        chars = max(16, int(0.9 * a.bbox.width / (0.56 * size * fig.dpi / 72)))
        a.set_title("\n".join(fill(line, chars) for line in title.split("\n")))


def free_box(a: Axes, width: float, height: float, avoid: Sequence[Any] = ()
             ) -> tuple[float, float] | None:
    """The lower-left corner (axes fraction) of a ``width`` x ``height`` box (axes fraction)
    inside ``a`` that covers none of its plotted points nor the boxes ``avoid`` (display
    bboxes), or None."""
    from matplotlib.transforms import Bbox

    pts = vertices(a)
    lo_x, lo_y, top = 0.09, 0.06, 0.07  # clear of the axes' edges, the box's labels inside
    for cx, cy in ((1 - width - 0.02, 1 - height - top), (lo_x, 1 - height - top),
                   (1 - width - 0.02, lo_y), (lo_x, lo_y), ((1 - width) / 2, 1 - height - top),
                   ((1 - width) / 2, lo_y), (lo_x, (1 - height) / 2),
                   (1 - width - 0.02, (1 - height) / 2), ((1 - width) / 2, (1 - height) / 2)):
        box = Bbox.from_bounds(cx, cy, width, height).transformed(a.transAxes)
        # with room for the box's own tick labels (left, below) and title (above)
        px = a.figure.dpi / 100  # the margins in pixels at 100 dpi
        room = Bbox([[box.x0 - 30 * px, box.y0 - 16 * px], [box.x1 + 3 * px, box.y1 + 16 * px]])
        if covered(room, pts) == 0 and not any(room.overlaps(b) for b in avoid):
            return cx, cy
    return None


def wrap_note(a: Axes, text: str) -> str:
    """A note broken at its semicolons into lines no wider than about half its axes."""
    width = max(30, int(a.get_position().width * a.figure.get_figwidth() * 72 / 4.3 * 0.5))
    lines, line = [], ""
    for part in text.split("; "):
        if line and len(line) + len(part) + 2 > width:
            lines.append(line + ";")
            line = part
        else:
            line = f"{line}; {part}" if line else part
    return "\n".join([*lines, line])


def note(a: Axes, text: str, drawn: bool = False, **kw: Any) -> Any:
    """A boxed note inside ``a`` where it covers no plotted point (``PLACES``), else above the
    axes under its title (the figure's layout then changes). Call when the lines are drawn and
    the limits final; ``drawn``: the figure is laid out already (no layout pass)."""
    if not drawn:
        a.figure.draw_without_rendering()
    renderer = a.figure._get_renderer()
    pts = vertices(a)
    style = {"fontsize": 7.5, "color": "0.2", "zorder": 10,
             "bbox": {"boxstyle": "round,pad=0.25", "fc": "white", "ec": "0.7"}, **kw}
    spots = {"upper right": (0.99, 0.98, "right", "top"), "upper left": (0.01, 0.98, "left",
                                                                          "top"),
             "lower right": (0.99, 0.02, "right", "bottom"),
             "lower left": (0.01, 0.02, "left", "bottom")}
    for x, y, ha, va in spots.values():
        t = a.text(x, y, text, transform=a.transAxes, ha=ha, va=va, **style)
        leg = a.get_legend()
        clash = leg is not None and t.get_window_extent(renderer).overlaps(
            leg.get_window_extent(renderer))
        if covered(t.get_window_extent(renderer), pts) == 0 and not clash:
            return t
        t.remove()
    a.set_title(f"{a.get_title()}\n{text}")  # no free place: under the title, over no data
    return a.title

"""An animation of a run: the whole path from above, a close view that follows the robot (its
footprint, heading and lean against the reference pose), the side view with the tilt, and a
time stamp. Written as a GIF (pillow) or, when ffmpeg is installed, optionally as MP4.

Frames are drawn with matplotlib's Agg renderer outside pyplot and played in real time at
``fps`` frames per second; the GIF shares one 64-colour palette over all frames and pillow
stores only what changes between frames, so 40 s at the default 10 fps stays well under
10 MB.
"""

from __future__ import annotations

import itertools
import shutil
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import layout, progress
from ..core.errors import InputError, describe, one_of
from ..robot.params import table_i
from .style import wrap_title

if TYPE_CHECKING:
    from .result import Result

FORMATS = ("gif", "mp4")
FIGSIZE = (11.0, 4.6)  # [in]
DPI = 100  # 1100 x 460 px
FPS = 10.0
COLOURS = 64  # of the GIF's palette


def ffmpeg() -> str | None:
    """The ffmpeg executable, if installed."""
    return shutil.which("ffmpeg")


def _param(res: Result, name: str) -> float:
    """The run's plant parameter ``name``; Table I's for a result saved with another layout."""
    names = layout.parameters().names
    plant = res.info.plant
    if len(plant) == len(names):
        return float(plant[names.index(name)])
    return float(table_i().vector()[names.index(name)])


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


class _Scene:
    """The artists of one figure and how to move them to sample k. Every axis is fixed (the
    close view is centred on the robot: the world moves under it), so a frame redraws only
    the moving artists over a saved background (blitting)."""

    def __init__(self, res: Result, fig: Any) -> None:
        self.res = res
        s, r = layout.state(), layout.reference()
        self.x, self.y = res.x[:, s.index("x")], res.x[:, s.index("y")]
        self.th, self.al = res.x[:, s.index("theta")], res.x[:, s.index("alpha")]
        self.v = res.x[:, s.index("v")]
        self.xr, self.yr = res.ref[:, r.index("x_r")], res.ref[:, r.index("y_r")]
        self.thr = res.ref[:, r.index("theta_r")]
        t = res.t
        self.s = np.r_[0.0, np.cumsum(0.5 * (self.v[1:] + self.v[:-1]) * np.diff(t))]
        self.R, self.b = _param(res, "R"), _param(res, "b")
        self.cz = _param(res, "cz")
        self.view = max(6.0 * self.b, 8.0 * self.R, 1.0)  # width of the close view [m]
        a_all, a_near, a_side = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.4, 1, 1]})
        self.axes = (a_all, a_near, a_side)
        moving: list[Any] = []

        def add(artist: Any) -> Any:
            artist.set_animated(True)
            if hasattr(artist, "set_antialiased"):
                artist.set_antialiased(False)  # fewer colours: a GIF's LZW compresses better
            moving.append(artist)
            return artist

        a_all.plot(self.xr, self.yr, "k--", lw=1.0, zorder=4, label="reference")
        a_all.plot(self.x[0], self.y[0], "o", color="C0", ms=5, zorder=5, label="start")
        self.trail_all = add(a_all.plot([], [], color="C0", lw=1.6, zorder=3,
                                        label="robot")[0])
        self.dot = add(a_all.plot([], [], "o", color="C3", ms=6, zorder=6)[0])
        self.ref_dot = add(a_all.plot([], [], "s", mfc="none", mec="k", ms=6, zorder=6)[0])
        pad = 0.1 * max(np.ptp(np.r_[self.x, self.xr]), np.ptp(np.r_[self.y, self.yr]), 1.0)
        a_all.set_xlim(min(self.x.min(), self.xr.min()) - pad,
                       max(self.x.max(), self.xr.max()) + pad)
        a_all.set_ylim(min(self.y.min(), self.yr.min()) - pad,
                       max(self.y.max(), self.yr.max()) + pad)
        a_all.set_aspect("equal", adjustable="box")
        a_all.grid(alpha=0.3)
        a_all.set(xlabel="x [m]", ylabel="y [m]")
        a_all.set_title("from above (dashed: reference; o start)", fontsize=10)
        half = self.view / 2
        a_near.set_xlim(-half, half)
        a_near.set_ylim(-half, half)
        a_near.set_aspect("equal", adjustable="box")
        a_near.grid(alpha=0.3)
        a_near.set(xlabel=r"$x - x_\mathrm{robot}$ [m]", ylabel=r"$y - y_\mathrm{robot}$ [m]")
        a_near.set_title("following the robot (dotted: reference pose)", fontsize=10)
        self.ref_near = add(a_near.plot([], [], "k--", lw=1.0, zorder=4)[0])
        self.trail_near = add(a_near.plot([], [], color="C0", lw=1.6, zorder=3)[0])
        self.ghost = add(a_near.plot([], [], color="k", lw=1.0, ls=":", zorder=4)[0])
        self.wheels = [add(a_near.plot([], [], color="0.15", lw=5, solid_capstyle="butt",
                                       zorder=6)[0]) for _ in range(2)]
        self.axle = add(a_near.plot([], [], color="0.3", lw=1.5, zorder=5)[0])
        self.body = add(a_near.fill([], [], color="C0", alpha=0.5, zorder=5)[0])
        self.heading = add(a_near.plot([], [], color="C3", lw=2.0, zorder=7)[0])
        self.tip = add(a_near.plot([], [], marker=(3, 0, 0), color="C3", ms=7, zorder=7)[0])
        a_side.axhline(0.0, color="0.2", lw=1.5)
        self.ticks = add(a_side.plot([], [], "|", color="0.4", ms=8)[0])
        theta = np.linspace(0, 2 * np.pi, 60)
        a_side.plot(self.R * np.cos(theta), self.R + self.R * np.sin(theta), color="0.15",
                    lw=2.0)
        self.spoke = add(a_side.plot([], [], color="0.15", lw=1.0)[0])
        a_side.plot([0.0, 0.0], [self.R, self.R + 2.3 * self.cz], color="0.6", lw=0.8,
                    ls="--")
        self.pendulum = add(a_side.plot([], [], color="C0", lw=6, solid_capstyle="round",
                                        alpha=0.8)[0])
        self.com = add(a_side.plot([], [], "o", color="C3", ms=5)[0])
        h = 2.2 * self.cz + self.R
        self.side_half = 1.3 * h
        a_side.set_xlim(-self.side_half, self.side_half)
        a_side.set_ylim(-0.15 * h, 1.25 * h)
        a_side.set_aspect("equal")
        a_side.set(xlabel="along the path [m]", ylabel="height [m]")
        a_side.set_title("side view (positive tilt: forward)", fontsize=10)
        # 8 pt: the readout ends left of the axle's vertical (the axes' middle)
        self.readout = add(a_side.text(0.02, 0.97, "", transform=a_side.transAxes, va="top",
                                       fontsize=8, family="monospace"))
        fig.suptitle(wrap_title(fig, res.title, 11), fontsize=11)  # the time is in the readout
        self.moving = moving
        self.fig = fig
        self.background: Any = None

    def update(self, k: int) -> None:
        x, y, th, al = self.x[k], self.y[k], self.th[k], self.al[k]
        self.trail_all.set_data(self.x[:k + 1], self.y[:k + 1])
        self.dot.set_data([x], [y])
        self.ref_dot.set_data([self.xr[k]], [self.yr[k]])
        half = self.view / 2
        near = (np.abs(self.xr - x) < 1.5 * half) & (np.abs(self.yr - y) < 1.5 * half)
        self.ref_near.set_data(np.where(near, self.xr - x, np.nan),
                               np.where(near, self.yr - y, np.nan))
        j0 = max(0, k - 20000)
        self.trail_near.set_data(self.x[j0:k + 1] - x, self.y[j0:k + 1] - y)
        rot = _rot(th)
        b, R = self.b, self.R
        for wheel, side in zip(self.wheels, (-1.0, 1.0), strict=True):  # right, left
            ends = (rot @ np.array([[-R, R], [side * b, side * b]])).T
            wheel.set_data(ends[:, 0], ends[:, 1])
        axle = (rot @ np.array([[0.0, 0.0], [-b, b]])).T
        self.axle.set_data(axle[:, 0], axle[:, 1])
        lean = 2 * self.cz * np.sin(al)  # the top of the body, seen from above
        depth = 0.3 * b
        body = np.array([[-depth, -0.8 * b], [lean + depth, -0.8 * b], [lean + depth, 0.8 * b],
                         [-depth, 0.8 * b]])
        self.body.set_xy((rot @ body.T).T)
        tip = rot @ np.array([1.6 * b, 0.0])
        self.heading.set_data([0.0, tip[0]], [0.0, tip[1]])
        self.tip.set_data([tip[0]], [tip[1]])
        self.tip.set_marker((3, 0, np.degrees(th) - 90))
        ghost = np.array([[-R, -b], [R, -b], [R, b], [-R, b], [-R, -b], [R, 0.0], [-R, b]])
        ghost = (_rot(self.thr[k]) @ ghost.T).T + np.array([self.xr[k] - x, self.yr[k] - y])
        self.ghost.set_data(ghost[:, 0], ghost[:, 1])
        # side view: the axle fixed at 0, the ground moving under it
        s, h = self.s[k], self.side_half
        spacing = max(0.25, round(h / 3, 1))
        marks = np.arange(np.ceil((s - h) / spacing) * spacing, s + h, spacing) - s
        self.ticks.set_data(marks, np.zeros_like(marks))
        phi = -s / R  # wheel angle: rolling forward turns it clockwise in this view
        dx, dy = R * np.sin(phi), R * np.cos(phi)
        self.spoke.set_data([-dx, dx], [R - dy, R + dy])
        top = np.array([2 * self.cz * np.sin(al), R + 2 * self.cz * np.cos(al)])
        self.pendulum.set_data([0.0, top[0]], [R, top[1]])
        self.com.set_data([self.cz * np.sin(al)], [R + self.cz * np.cos(al)])
        self.readout.set_text(f"t    {self.res.t[k]:7.2f} s\ntilt {al:+7.3f} rad\n"
                              f"v    {self.v[k]:+7.2f} m/s")

    def draw(self) -> np.ndarray:
        """The current frame as RGB (height, width, 3): the saved background, then the moving
        artists."""
        canvas = self.fig.canvas
        if self.background is None:
            canvas.draw()
            self.background = canvas.copy_from_bbox(self.fig.bbox)
        else:
            canvas.restore_region(self.background)
        for artist in self.moving:
            self.fig.draw_artist(artist)
        return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def frame_indices(res: Result, fps: float) -> np.ndarray:
    """The samples shown, one per frame at ``fps`` in real time (the last sample included)."""
    t = res.t
    times = np.arange(t[0], t[-1], 1.0 / fps)
    k = np.searchsorted(t, times)
    return np.unique(np.r_[np.clip(k, 0, t.size - 1), t.size - 1])


def _figure(dpi: int) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def render(res: Result, fps: float = FPS, dpi: int = DPI) -> Any:
    """Yield the frames as RGB arrays (height, width, 3), with a progress bar."""
    fig = _figure(dpi)
    scene = _Scene(res, fig)
    fig.canvas.draw()
    fig.set_layout_engine("none")  # laid out once: the frames only move artists
    for k in progress.track(frame_indices(res, fps), f"animation {res.name}", unit="frame"):
        scene.update(int(k))
        yield scene.draw()


def write(res: Result, path: str | Path, fps: float = FPS, fmt: str | None = None,
          dpi: int = DPI) -> Path:
    """Write the animation of ``res`` to ``path``.

    Parameters
    ----------
    res : Result
        A run, or one read back from a folder (``sbtwr.load_result``).
    path : str or Path
        Output file; ``fmt`` defaults to its suffix (``.gif`` or ``.mp4``).
    fps : float
        Frames per second of simulated time (played in real time).
    fmt : {"gif", "mp4"}, optional
        ``"mp4"`` needs ffmpeg (InputError without it).
    dpi : int
        Resolution: the frame is ``FIGSIZE`` [in] times ``dpi``.
    """
    path = Path(path)
    fmt = fmt or path.suffix.lstrip(".").lower() or "gif"
    if fmt not in FORMATS:
        raise InputError(describe(None, "format", fmt, f"must be {one_of(FORMATS)}"))
    if not (isinstance(fps, int | float) and 0.5 <= fps <= 60):
        raise InputError(describe(None, "fps", fps, "must be a number from 0.5 to 60"))
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "mp4":
        exe = ffmpeg()
        if exe is None:
            raise InputError(describe(None, "format", "mp4", "needs ffmpeg, which is not "
                                      "installed; write a GIF instead (--format gif)"))
        return _mp4(exe, render(res, fps, dpi), path, fps)
    return _gif(render(res, fps, dpi), path, fps)


def _gif(frames: Any, path: Path, fps: float) -> Path:
    """One shared palette (``COLOURS`` - 1 colours and a transparent index); each frame after
    the first keeps only the pixels that changed, the rest transparent over the previous frame
    (long runs of one index: LZW stores them in almost nothing)."""
    from PIL import Image

    clear = COLOURS - 1
    palette = None
    previous = None
    images = []
    for rgb in frames:
        im = Image.fromarray(rgb)
        if palette is None:
            palette = im.quantize(colors=clear, method=Image.Quantize.MEDIANCUT)
        idx = np.asarray(im.quantize(palette=palette, dither=Image.Dither.NONE))
        out = idx.copy()
        if previous is not None:
            out[idx == previous] = clear
        previous = idx
        frame = Image.fromarray(out, mode="P")
        frame.putpalette([*palette.getpalette()[:3 * clear], 255, 255, 255])
        frame.info["transparency"] = clear
        images.append(frame)
    duration = max(20, round(1000 / fps / 10) * 10)  # GIF delays are in 10 ms units
    images[0].save(path, save_all=True, append_images=images[1:], duration=duration, loop=0,
                   optimize=False, disposal=1, transparency=clear)
    return path


def _mp4(exe: str, frames: Any, path: Path, fps: float) -> Path:
    it = iter(frames)
    first = next(it)
    h, w = first.shape[:2]
    h2, w2 = h - h % 2, w - w % 2  # yuv420p needs even sizes
    cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s",
           f"{w2}x{h2}", "-r", f"{fps:g}", "-i", "-", "-pix_fmt", "yuv420p", "-vcodec",
           "libx264", str(path)]
    with subprocess.Popen(cmd, stdin=subprocess.PIPE) as proc:
        assert proc.stdin is not None
        for rgb in itertools.chain([first], it):
            proc.stdin.write(np.ascontiguousarray(rgb[:h2, :w2]).tobytes())
        proc.stdin.close()
        if proc.wait() != 0:
            raise RuntimeError(f"ffmpeg failed writing {path}")
    return path

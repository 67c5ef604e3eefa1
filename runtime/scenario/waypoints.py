"""Waypoint paths: a spline through points in arc length, and rest-to-rest speed profiles.

Geometry. The points are interpolated by a quintic B-spline (``scipy.interpolate.
make_interp_spline``, k = 5) in the chord-length parameter u, with the first and last chords'
directions as unit tangents and zero curvature at the ends (the robot starts facing the first
point-to-point direction, on a straight) or periodic conditions for a closed path. Quintic, not
cubic: the controllers differentiate omega_r = kappa v, so omega_r_dot = kappa' v^2 + kappa a
needs the curvature's arc-length derivative kappa' to be continuous, which takes a C^3 curve (a
cubic spline's kappa' jumps at every point). Arc length s(u) is integrated by Gauss-Legendre
quadrature on a fine table and inverted by Newton's method, so x(s), y(s), the heading, kappa(s)
and kappa'(s) are evaluated exactly (to rounding) at any s.

Cusps. Where the path turns back at a point (the segments before and after it make an angle of
more than 90 degrees) the robot stops and drives on in the opposite direction: the points are
split there into segments, each ending (and the next starting) with the cusp's tangent
t_c = unit(d_in) - unit(d_out) normalised, so the heading is continuous through the cusp; the
speed's sign alternates from segment to segment (a negative ``speed`` drives the first backwards).

Speed profile (``Motion``), per segment, from rest to rest: a speed cap along s (the cruise
speed, v_max, and sqrt(a_lat / |kappa|) for the lateral acceleration v^2 kappa) is eroded by
the distance covered in one smoothing window, the largest profile under it with |dv/dt| <= A
is found by a forward and a backward pass on v^2 (exact, piecewise constant acceleration), and
that profile is averaged over a moving window of tau seconds in time. The average keeps
|a| <= A, makes the acceleration continuous (it rises and falls linearly), starts and ends at
rest with zero acceleration, covers exactly the segment's length and, thanks to the erosion,
stays under the cap. With A = min(a_max, 2 c / ramp) and tau = ramp / 2 the robot reaches the
cruise speed c from rest in ``ramp`` seconds (a triangular acceleration pulse of peak 2 c /
ramp, close to the quintic smoothstep of the built-in shapes) unless a_max is lower.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import pairwise
from typing import TYPE_CHECKING

import numpy as np

from ..core import layout
from .trajectory import Reference, ReferenceSpecError

if TYPE_CHECKING:
    from scipy.interpolate import BSpline, PPoly

_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_TABLE_PER_KNOT = 32  # arc-length table nodes per knot interval


@dataclass(frozen=True)
class Motion:
    """A rest-to-rest time law over ``length``: s(t), s_dot(t), s_ddot(t) (see the module
    docstring); s = 0 for t <= 0 and s = length for t >= duration."""

    length: float
    tau: float  # averaging window [s]
    v_fb: PPoly  # the unsmoothed profile (piecewise linear in t), zero outside [0, t_fb]
    V: PPoly  # its antiderivative
    W: PPoly  # and the second
    duration: float

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(t, 0.0, self.duration)
        tau = self.tau
        s = (self.W(t) - self.W(t - tau)) / tau
        v = (self.V(t) - self.V(t - tau)) / tau
        a = (self.v_fb(t) - self.v_fb(t - tau)) / tau
        return np.clip(s, 0.0, self.length), np.maximum(v, 0.0), a


def rest_to_rest(length: float, cruise: float, accel: float, tau: float,
                 cap: Callable[[np.ndarray], np.ndarray] | None = None) -> Motion:
    """The profile over ``length`` at most ``cruise`` (and ``cap(s)``), |acceleration| <=
    ``accel``, averaged over ``tau`` seconds. Units: length and speeds in m (or rad) and /s."""
    # here, not at the top: scipy.interpolate is half a second of every command's start-up
    from scipy.interpolate import PPoly
    from scipy.ndimage import minimum_filter1d

    n = int(np.clip(np.ceil(length / min(0.005, cruise * tau / 40)), 200, 200_000))
    s = np.linspace(0.0, length, n + 1)
    ds = length / n
    vcap = np.full(s.shape, cruise)
    if cap is not None:
        vcap = np.minimum(vcap, cap(s))
    half = min(int(np.ceil(cruise * tau / ds)), n)  # a wider window takes the same minimum
    vcap = minimum_filter1d(vcap, 2 * half + 1, mode="nearest")
    w = vcap**2
    w[0] = w[-1] = 0.0
    step = 2.0 * accel * ds
    for i in range(n):
        w[i + 1] = min(w[i + 1], w[i] + step)
    for i in range(n, 0, -1):
        w[i - 1] = min(w[i - 1], w[i] + step)
    v = np.sqrt(w)
    dt = 2.0 * ds / (v[:-1] + v[1:])  # exact for constant acceleration within a cell
    t = np.concatenate([[0.0], np.cumsum(dt)])
    t_fb = float(t[-1])
    # piecewise linear v(t), zero on [-tau - 1, 0] and [t_fb, t_fb + tau + 1]
    knots = np.concatenate([[-tau - 1.0], t, [t_fb + tau + 1.0]])
    vals = np.concatenate([[0.0], v, [0.0]])
    slope = np.diff(vals) / np.diff(knots)
    v_fb = PPoly(np.vstack([slope, vals[:-1]]), knots)
    V = v_fb.antiderivative()
    return Motion(float(length), float(tau), v_fb, V, V.antiderivative(), t_fb + tau)


def profile_limits(cruise: float, a_max: float, ramp: float) -> tuple[float, float]:
    """(A, tau): acceleration limit min(a_max, 2 c / ramp) and averaging window ramp / 2."""
    return min(a_max, 2.0 * cruise / ramp), ramp / 2.0


@dataclass(frozen=True)
class Geometry:
    """One spline segment through points, evaluated in arc length."""

    spline: BSpline  # r(u), u the chord-length parameter
    derivs: tuple[BSpline, BSpline, BSpline]  # r', r'', r'''
    u_tab: np.ndarray  # arc-length table: parameter ...
    s_tab: np.ndarray  # ... and arc length there
    theta_tab: np.ndarray  # unwrapped tangent angle there
    length: float

    def _speed(self, u: np.ndarray) -> np.ndarray:
        return np.hypot(*self.derivs[0](u).T)

    def _arc(self, u: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(self.u_tab, u, side="right") - 1, 0, self.u_tab.size - 2)
        u0 = self.u_tab[k]
        h = (u - u0) / 2
        nodes = u0[:, None] + h[:, None] * (_GL_X + 1)
        return self.s_tab[k] + h * (self._speed(nodes.ravel()).reshape(nodes.shape) @ _GL_W)

    def parameter(self, s: np.ndarray) -> np.ndarray:
        """u(s) by Newton's method from the table's linear interpolation."""
        s = np.clip(s, 0.0, self.length)
        u = np.interp(s, self.s_tab, self.u_tab)
        for _ in range(4):
            u = np.clip(u - (self._arc(u) - s) / self._speed(u), self.u_tab[0], self.u_tab[-1])
        return u

    def at(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """x, y, tangent angle (continuous along the segment), kappa, dkappa/ds at arc length s."""
        u = self.parameter(np.atleast_1d(np.asarray(s, dtype=float)))
        r = self.spline(u)
        r1, r2, r3 = (d(u) for d in self.derivs)
        n2 = np.sum(r1**2, axis=1)
        n1 = np.sqrt(n2)
        c12 = r1[:, 0] * r2[:, 1] - r1[:, 1] * r2[:, 0]
        c13 = r1[:, 0] * r3[:, 1] - r1[:, 1] * r3[:, 0]
        d12 = np.sum(r1 * r2, axis=1)
        kappa = c12 / (n1 * n2)
        dkappa = (c13 / (n1 * n2) - 3 * c12 * d12 / (n2 * n2 * n1)) / n1
        ang = np.arctan2(r1[:, 1], r1[:, 0])
        ref = np.interp(u, self.u_tab, self.theta_tab)
        theta = ang + 2 * np.pi * np.round((ref - ang) / (2 * np.pi))
        return r[:, 0], r[:, 1], theta, kappa, dkappa


def spline_segment(points: np.ndarray, start_tangent: np.ndarray | None = None,
                   end_tangent: np.ndarray | None = None, closed: bool = False) -> Geometry:
    """The quintic spline through ``points`` (m x 2, consecutive points distinct), periodic if
    ``closed``, else with a unit tangent and zero curvature at each end: the tangent given
    (cusps) or the direction of the end's chord."""
    from scipy.interpolate import make_interp_spline  # as in rest_to_rest

    u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    zero = np.zeros(2)

    def end(tangent: np.ndarray | None, chord: np.ndarray) -> list[tuple[int, np.ndarray]]:
        t = chord / np.linalg.norm(chord) if tangent is None else tangent
        return [(1, t), (2, zero)]

    bc = "periodic" if closed else (end(start_tangent, points[1] - points[0]),
                                    end(end_tangent, points[-1] - points[-2]))
    spline = make_interp_spline(u, points, k=5, bc_type=bc)
    derivs = (spline.derivative(1), spline.derivative(2), spline.derivative(3))
    knots = np.unique(spline.t[(spline.t >= u[0]) & (spline.t <= u[-1])])
    u_tab = np.unique(np.concatenate(
        [np.linspace(a, b, _TABLE_PER_KNOT, endpoint=False) for a, b in pairwise(knots)]
        + [[u[-1]]]))
    h = np.diff(u_tab) / 2
    nodes = u_tab[:-1, None] + h[:, None] * (_GL_X + 1)
    speed = np.hypot(*derivs[0](nodes.ravel()).T).reshape(nodes.shape)
    s_tab = np.concatenate([[0.0], np.cumsum(h * (speed @ _GL_W))])
    r1 = derivs[0](u_tab)
    theta_tab = np.unwrap(np.arctan2(r1[:, 1], r1[:, 0]))
    return Geometry(spline, derivs, u_tab, s_tab, theta_tab, float(s_tab[-1]))


def cusps(points: np.ndarray) -> list[int]:
    """Indices of the interior points where the path turns back (> 90 degrees)."""
    d = np.diff(points, axis=0)
    return [i + 1 for i in range(len(d) - 1) if float(d[i] @ d[i + 1]) < 0.0]


def cusp_tangent(points: np.ndarray, i: int) -> np.ndarray:
    """Unit tangent at cusp i: the incoming direction and the reversed outgoing one, averaged."""
    d_in, d_out = points[i] - points[i - 1], points[i + 1] - points[i]
    t = d_in / np.linalg.norm(d_in) - d_out / np.linalg.norm(d_out)
    return t / np.linalg.norm(t)


# --- references built on them ---------------------------------------------------------------

@dataclass(frozen=True)
class Segment:
    """One stretch between rests: geometry, time law, direction (+1 forwards, -1 backwards),
    start time [s] and the heading offset that keeps theta_r continuous (0 or pi, + 2 pi k)."""

    geometry: Geometry
    motion: Motion
    sign: float
    t0: float
    heading_offset: float


@dataclass(frozen=True)
class PathReference(Reference):
    """A waypoint path driven from rest to rest, segment by segment (module docstring)."""

    points: np.ndarray
    segments: tuple[Segment, ...]
    source: str

    @property
    def end_time(self) -> float:
        last = self.segments[-1]
        return last.t0 + last.motion.duration

    def _rows(self, tt: np.ndarray) -> np.ndarray:
        cols = [layout.reference().index(k) for k in ("x_r", "y_r", "theta_r", "v_r", "omega_r",
                                                      "vdot_r", "omegadot_r")]
        out = np.zeros((tt.size, len(layout.reference())))
        starts = np.array([sg.t0 for sg in self.segments])
        which = np.clip(np.searchsorted(starts, tt, side="right") - 1, 0, len(starts) - 1)
        for k, sg in enumerate(self.segments):
            m = which == k
            if not np.any(m):
                continue
            s, v, a = sg.motion(tt[m] - sg.t0)
            x, y, th, kap, dkap = sg.geometry.at(s)
            out[np.ix_(m, cols)] = np.column_stack([x, y, th + sg.heading_offset, sg.sign * v,
                                                    kap * v, sg.sign * a, dkap * v**2 + kap * a])
        return out

    def locate(self, row: np.ndarray) -> str:
        i = int(np.argmin(np.hypot(self.points[:, 0] - row[0], self.points[:, 1] - row[1])))
        return (f"(x_r, y_r) = ({row[0]:.3f}, {row[1]:.3f}) m near point {i} "
                f"{self.points[i].round(3).tolist()} of {self.source}")


def path_reference(points: np.ndarray, speed: float, *, v_max: float, a_max: float,
                   a_lat: float, closed: bool, ramp: float, spec: tuple, source: str,
                   allow_infeasible: bool = False) -> PathReference:
    """The validated waypoint path (``references.make_reference`` checks the inputs)."""

    pts = np.asarray(points, dtype=float)
    if closed and np.hypot(*(pts[-1] - pts[0])) > 1e-6:
        pts = np.vstack([pts, pts[:1]])
    turns = [] if closed else cusps(pts)
    if closed and cusps(np.vstack([pts[-2:-1], pts])):
        raise ReferenceSpecError(f"reference: {source}: a closed path cannot turn back at a "
                                 "point (a cusp); give an open path")
    cruise = min(abs(speed), v_max)
    accel, tau = profile_limits(cruise, a_max, ramp)
    bounds = [0, *turns, len(pts) - 1]
    segments: list[Segment] = []
    sign = 1.0 if speed > 0 else -1.0
    t0, heading_end = 0.0, None
    for k, (i, j) in enumerate(pairwise(bounds)):
        start_t = cusp_tangent(pts, i) * -1 if k > 0 else None
        end_t = cusp_tangent(pts, j) if j != bounds[-1] else None
        geom = spline_segment(pts[i:j + 1], start_t, end_t, closed=closed)

        def cap(s: np.ndarray, geom: Geometry = geom) -> np.ndarray:
            kap = np.abs(geom.at(s)[3])
            return np.where(kap > 1e-12, np.sqrt(a_lat / np.maximum(kap, 1e-12)), np.inf)

        motion = rest_to_rest(geom.length, cruise, accel, tau, cap)
        offset = 0.0 if sign > 0 else np.pi
        start_heading = float(geom.at(np.zeros(1))[2][0]) + offset
        if heading_end is not None:  # continuous through the cusp (equal modulo 2 pi)
            offset += 2 * np.pi * np.round((heading_end - start_heading) / (2 * np.pi))
        segments.append(Segment(geom, motion, sign, t0, offset))
        heading_end = float(geom.at(np.array([geom.length]))[2][0]) + offset
        t0 += motion.duration
        sign = -sign
    return PathReference("waypoints", spec, pts, tuple(segments), source,
                         allow_infeasible=allow_infeasible)


@dataclass(frozen=True)
class TurnReference(Reference):
    """Turning in place: v_r = 0, theta_r from ``heading`` to ``heading + angle`` from rest to
    rest at most ``rate`` [rad/s], the yaw acceleration rising over ramp/2 (peak 2 rate/ramp)."""

    x0: float
    y0: float
    heading: float
    angle: float
    rate: float
    ramp: float
    motion: Motion = field(init=False)

    def __post_init__(self) -> None:
        accel, tau = profile_limits(self.rate, np.inf, self.ramp)
        object.__setattr__(self, "motion", rest_to_rest(abs(self.angle), self.rate, accel, tau))

    @property
    def end_time(self) -> float:
        return self.motion.duration

    def _rows(self, tt: np.ndarray) -> np.ndarray:
        s, w, a = self.motion(tt)
        d = np.sign(self.angle)
        z = np.zeros_like(tt)
        return np.column_stack([z + self.x0, z + self.y0, self.heading + d * s, z, d * w, z,
                                d * a])

"""Reference trajectories (8): pose, v_r, omega_r and their time derivatives.

Rows are the controllers' ``ref`` layout: [x_r, y_r, theta_r, v_r, omega_r, vdot_r, omegadot_r]
(generated/controllers.json). Every reference is a ``Reference``: ``sample(t)`` gives rows at
times t, and the pose always follows (8): x_r_dot = v_r cos theta_r, y_r_dot = v_r sin theta_r,
theta_r_dot = omega_r (tests check it by finite differences). Shapes of a scenario's
[reference] table (``make_reference``; ``SHAPES`` lists them):

* line, circle, figure8: a planar curve r(psi) traversed with a time law psi(t) that starts from
  rest and reaches a cruise rate psi_dot_max smoothly (quintic smoothstep of psi_dot over
  ``ramp`` seconds), without end. With L = |r'| and K = (x' y'' - y' x'') / L^2 (curvature
  times L, primes d/dpsi): theta_r = atan2(y', x'), v_r = L psi_dot, omega_r = K psi_dot,
  v_r_dot = L' psi_dot^2 + L psi_ddot, omega_r_dot = K' psi_dot^2 + K psi_ddot, defined at rest.
* waypoints: a spline through points (in the file or a CSV file), driven from rest to rest
  with a speed profile under v_max, a_max and a lateral-acceleration limit, forwards or
  backwards, with cusps where the points turn back (``runtime.paths``); it then holds still.
* turn: turning in place (v_r = 0) by an angle, from rest to rest; it then holds still.
* multisine: speed and yaw rate as sums of sines under a rising envelope, for identification
  experiments (``runtime.scenario.multisine``).
* square: UMBmark's square (``runtime.scenario.square``): four legs of ``side`` m, each
  followed by a turn in place of 90 degrees, clockwise or counter-clockwise, every leg and turn
  from rest to rest; it then holds still at the start.

From Python, ``from_points`` builds a waypoint path from an array and ``from_function`` wraps a
callable of time; both go through the same validation as a scenario's table.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core import layout
from ..core.errors import did_you_mean
from ..robot.params import table_i
from . import multisine
from . import waypoints as paths
from .feasibility import default_accel
from .square import DIRECTIONS, SquareReference
from .trajectory import Reference, ReferenceSpecError

# psi -> (x, y, x', y', x'', y'', x''', y'''), primes d/dpsi
Curve = Callable[[np.ndarray], tuple[np.ndarray, ...]]

SHAPES: dict[str, str] = {
    "line": "straight line: speed [m/s], heading [rad], start [x, y] (m)",
    "circle": "circle: radius [m], speed [m/s], start [x, y], heading at start [rad], "
              "direction +1 (counter-clockwise) or -1",
    "figure8": "lemniscate of Gerono x = a sin(psi), y = (a/2) sin(2 psi): size a [m], "
               "period [s] of one figure-eight at cruise, start [x, y]",
    "waypoints": "spline through points [[x, y], ...] (m) or file = a CSV with columns x,y "
                 "(relative to the scenario file): speed [m/s] (negative: backwards), "
                 "v_max [m/s], a_max [m/s^2], a_lat [m/s^2], closed, ramp [s]; stops at the end",
    "turn": "turn in place by angle [rad] (+ counter-clockwise) at rate [rad/s], start [x, y], "
            "heading [rad]; stops at the end",
    "multisine": "speed and yaw rate as sums of sines (runtime/scenario/multisine.py): speed "
                 "[m/s] (mean), frequencies [Hz], speed_amplitudes [m/s], yaw_amplitudes "
                 "[rad/s], phases [rad] (Schroeder's by default), ramp [s], dither = { "
                 "amplitude [N m], band [Hz] } (a torque dither)",
    "square": "UMBmark square: side [m], direction 'cw' or 'ccw', speed [m/s] on the legs, "
              "rate [rad/s] of the turns in place at the corners, start [x, y], heading [rad]; "
              "stops at the start",
}
_COMMON = {"shape", "ramp", "allow_infeasible"}
_KEYS: dict[str, set[str]] = {
    "line": _COMMON | {"speed", "heading", "start"},
    "circle": _COMMON | {"speed", "heading", "start", "radius", "direction"},
    "figure8": _COMMON | {"size", "period", "start"},
    "waypoints": _COMMON | {"points", "file", "speed", "v_max", "a_max", "a_lat", "closed"},
    "turn": _COMMON | {"angle", "rate", "heading", "start"},
    "multisine": _COMMON | {"speed", "frequencies", "speed_amplitudes", "yaw_amplitudes",
                            "phases", "dither"},
    "square": _COMMON | {"side", "direction", "speed", "rate", "heading", "start"},
}


@dataclass(frozen=True)
class CurveReference(Reference):
    """line, circle, figure8: a curve r(psi) and the smoothstep time law (module docstring)."""

    curve: Curve
    rate: float
    ramp: float

    def _rows(self, tt: np.ndarray) -> np.ndarray:
        psi, pd, pdd = _time_law(tt, self.rate, self.ramp)
        x, y, xp, yp, xpp, ypp, xppp, yppp = self.curve(psi)
        L2 = xp**2 + yp**2
        L = np.sqrt(L2)
        Lp = (xp * xpp + yp * ypp) / L
        cross = xp * ypp - yp * xpp
        K = cross / L2
        Kp = (xp * yppp - yp * xppp) / L2 - 2 * cross * (xp * xpp + yp * ypp) / L2**2
        theta = np.unwrap(np.arctan2(yp, xp)) if tt.size > 1 else np.arctan2(yp, xp)
        return np.stack([x, y, theta, L * pd, K * pd, Lp * pd**2 + L * pdd,
                         Kp * pd**2 + K * pdd], axis=1)


def _line(heading: float, x0: float, y0: float) -> Curve:
    c, s = np.cos(heading), np.sin(heading)

    def curve(psi: np.ndarray) -> tuple[np.ndarray, ...]:
        z = np.zeros_like(psi)
        return (x0 + c * psi, y0 + s * psi, z + c, z + s, z, z, z, z)

    return curve


def _circle(radius: float, heading: float, x0: float, y0: float, direction: float) -> Curve:
    # Centre to the left (ccw) or right (cw) of the start heading; psi is the swept angle.
    d = 1.0 if direction >= 0 else -1.0
    cx, cy = x0 - d * radius * np.sin(heading), y0 + d * radius * np.cos(heading)

    def curve(psi: np.ndarray) -> tuple[np.ndarray, ...]:
        a = heading - d * np.pi / 2 + d * psi  # angle of the radius vector
        ca, sa = np.cos(a), np.sin(a)
        r = radius
        return (cx + r * ca, cy + r * sa,
                -d * r * sa, d * r * ca,
                -r * ca, -r * sa,
                d * r * sa, -d * r * ca)

    return curve


def _figure8(size: float, x0: float, y0: float) -> Curve:
    a = size

    def curve(psi: np.ndarray) -> tuple[np.ndarray, ...]:
        s1, c1, s2, c2 = np.sin(psi), np.cos(psi), np.sin(2 * psi), np.cos(2 * psi)
        return (x0 + a * s1, y0 + a / 2 * s2,
                a * c1, a * c2,
                -a * s1, -2 * a * s2,
                -a * c1, -4 * a * c2)

    return curve


def _time_law(t: np.ndarray, rate: float, ramp: float) -> tuple[np.ndarray, ...]:
    """psi, psi_dot, psi_ddot: psi_dot rises from 0 to ``rate`` by a quintic smoothstep."""
    if ramp <= 0:
        return rate * t, np.full_like(t, rate), np.zeros_like(t)
    u = np.clip(t / ramp, 0.0, 1.0)
    step = u**3 * (10 - 15 * u + 6 * u**2)
    dstep = 30 * u**2 * (1 - u) ** 2 / ramp
    integral = ramp * (u**4 * (2.5 - 3 * u + u**2))  # int_0^t step
    psi = rate * np.where(t <= ramp, integral, 0.5 * ramp + (t - ramp))
    return psi, rate * step, rate * np.where(t <= ramp, dstep, 0.0)


# --- validation of a [reference] table -----------------------------------------------------

#: Largest magnitude of any number in a reference (SI units: 1000 km, 1000 km/s, 11 days). Far
#: beyond any robot, small enough that the spline and the speed profile stay finite.
MAGNITUDE = 1e6


def _real(val: object) -> float | None:
    """``val`` as a float if it is a real number (not a bool) of magnitude <= MAGNITUDE."""
    if isinstance(val, bool) or not isinstance(val, int | float):
        return None
    try:
        f = float(val)
    except OverflowError:  # an integer beyond the float range
        return None
    return f if abs(f) <= MAGNITUDE else None  # NaN fails the comparison too


def _num(spec: Mapping[str, object], key: str, default: float | None = None,
         positive: bool = False) -> float:
    if key not in spec:
        if default is None:
            raise ReferenceSpecError(f"reference: missing {key!r}")
        return default
    val = spec[key]
    if _real(val) is None:
        raise ReferenceSpecError(f"reference: {key} = {_short(val)} must be a finite number "
                                 f"of magnitude at most {MAGNITUDE:g}")
    if positive and val <= 0:
        raise ReferenceSpecError(f"reference: {key} = {val!r} must be positive")
    return float(val)


def _flag(spec: Mapping[str, object], key: str) -> bool:
    val = spec.get(key, False)
    if not isinstance(val, bool):
        raise ReferenceSpecError(f"reference: {key} = {val!r} must be true or false")
    return val


def _start(spec: Mapping[str, object]) -> tuple[float, float]:
    start = spec.get("start", [0.0, 0.0])
    if (not isinstance(start, list | tuple) or len(start) != 2
            or any(_real(v) is None for v in start)):
        raise ReferenceSpecError(f"reference: start = {_short(start)} must be [x, y] in metres, "
                                 f"each of magnitude at most {MAGNITUDE:g}")
    return float(start[0]), float(start[1])


def read_points_csv(path: Path) -> np.ndarray:
    """Points (n, 2) from a CSV file with a header line naming the columns x and y (metres)."""
    try:
        text = path.read_text()
    except OSError as err:
        raise ReferenceSpecError(f"reference: file = {str(path)!r} cannot be read: "
                                 f"{err.strerror}") from None
    rows = [r for r in csv.reader(text.splitlines()) if any(c.strip() for c in r)]
    if not rows:
        raise ReferenceSpecError(f"{path}: empty; expected a header line x,y and points")
    header = [c.strip().lower() for c in rows[0]]
    if "x" not in header or "y" not in header:
        raise ReferenceSpecError(f"{path}: line 1: header {rows[0]!r} must name columns x and y")
    ix, iy = header.index("x"), header.index("y")
    pts = []
    for line, row in enumerate(rows[1:], start=2):
        try:
            pts.append((float(row[ix]), float(row[iy])))
        except (ValueError, IndexError):
            raise ReferenceSpecError(f"{path}: line {line}: {','.join(row)!r} has no numbers "
                                     "in columns x, y") from None
    return np.array(pts, dtype=float).reshape(-1, 2)


def _points(spec: Mapping[str, object], base_dir: Path | None) -> tuple[np.ndarray, str]:
    """(points (n, 2), where they came from)."""
    if ("points" in spec) == ("file" in spec):
        raise ReferenceSpecError("reference: waypoints need points = [[x, y], ...] or "
                                 "file = \"path.csv\" (one of the two)")
    if "file" in spec:
        name = spec["file"]
        if not isinstance(name, str):
            raise ReferenceSpecError(f"reference: file = {name!r} must be a CSV file name")
        path = Path(name)
        path = path if path.is_absolute() or base_dir is None else base_dir / path
        pts, src = read_points_csv(path), str(path)
    else:
        raw = spec["points"]
        try:
            pts = np.array(raw, dtype=float)
        except (TypeError, ValueError, OverflowError):
            pts = np.zeros((0, 3))
        src = "points"
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ReferenceSpecError(f"reference: points = {_short(raw)} must be a list of "
                                     "[x, y] pairs in metres")
    with np.errstate(invalid="ignore"):
        bad = np.argwhere(~(np.abs(pts) <= MAGNITUDE))
    if bad.size:
        raise ReferenceSpecError(f"reference: {src}: point {int(bad[0, 0])} = "
                                 f"{pts[bad[0, 0]].tolist()} must be finite, each coordinate "
                                 f"of magnitude at most {MAGNITUDE:g} m")
    if len(pts) < 2:
        raise ReferenceSpecError(f"reference: {src}: {len(pts)} point(s); a path needs at "
                                 "least 2")
    gaps = np.hypot(*np.diff(pts, axis=0).T)
    if np.any(gaps < 1e-6):
        i = int(np.argmax(gaps < 1e-6))
        raise ReferenceSpecError(f"reference: {src}: points {i} and {i + 1} coincide "
                                 f"({pts[i].tolist()}); consecutive points must differ")
    return pts, src


def _short(val: Any) -> str:
    text = " ".join(repr(val).split())
    return text if len(text) <= 60 else text[:57] + "..."


def make_reference(spec: Mapping[str, object], base_dir: Path | None = None,
                   params: np.ndarray | None = None) -> Reference:
    """A Reference from a scenario's [reference] table (see ``SHAPES``).

    base_dir: where a waypoint ``file`` is looked up (the scenario file's directory);
    params (n_params,): the robot's parameters for the default acceleration limit of waypoint paths
    (Table I if None)."""
    shape = spec.get("shape")
    if shape not in SHAPES:
        raise ReferenceSpecError(f"reference: shape = {shape!r}; "
                                 f"{did_you_mean(str(shape), SHAPES)}known shapes: "
                                 f"{', '.join(SHAPES)}")
    unknown = sorted(set(spec) - _KEYS[str(shape)])
    if unknown:
        hints = "".join(did_you_mean(str(k), sorted(_KEYS[str(shape)])) for k in unknown)
        raise ReferenceSpecError(f"reference: unknown key(s) {', '.join(unknown)} for shape "
                                 f"{shape!r}; {hints}allowed: "
                                 f"{', '.join(sorted(_KEYS[str(shape)]))}")
    ramp = _num(spec, "ramp", 3.0)
    if ramp < 0:
        raise ReferenceSpecError(f"reference: ramp = {ramp!r} must be >= 0")
    frozen = tuple(sorted((k, _freeze(v)) for k, v in spec.items()))
    allow = _flag(spec, "allow_infeasible")
    if shape == "multisine":
        return multisine.make(spec, frozen, ramp, allow)
    if shape == "square":
        return _square(spec, frozen, ramp, allow)
    if shape in ("waypoints", "turn"):

        if ramp <= 0:
            raise ReferenceSpecError(f"reference: ramp = {ramp!r} must be > 0 for {shape} "
                                     "(the acceleration rises over ramp/2 from rest)")
        if shape == "turn":
            x0, y0 = _start(spec)
            return paths.TurnReference(
                "turn", frozen, x0=x0, y0=y0, heading=_num(spec, "heading", 0.0),
                angle=_nonzero(spec, "angle"), rate=_num(spec, "rate", positive=True),
                ramp=ramp, allow_infeasible=allow)
        pts, src = _points(spec, base_dir)
        speed = _nonzero(spec, "speed")
        p = _robot(params)

        a_max = _num(spec, "a_max", default_accel(p), positive=True)
        closed = _flag(spec, "closed")
        if closed and len(pts) < 3:
            raise ReferenceSpecError(f"reference: {src}: a closed path needs at least 3 points")
        return paths.path_reference(
            pts, speed, v_max=_num(spec, "v_max", abs(speed), positive=True), a_max=a_max,
            a_lat=_num(spec, "a_lat", a_max, positive=True), closed=closed, ramp=ramp,
            spec=frozen, source=src, allow_infeasible=allow)
    x0, y0 = _start(spec)
    if shape == "line":
        speed = _num(spec, "speed")
        curve, rate = _line(_num(spec, "heading", 0.0), x0, y0), speed
    elif shape == "circle":
        radius = _num(spec, "radius", positive=True)
        curve = _circle(radius, _num(spec, "heading", 0.0), x0, y0, _num(spec, "direction", 1.0))
        rate = _num(spec, "speed") / radius
    else:
        size = _num(spec, "size", positive=True)
        curve, rate = _figure8(size, x0, y0), 2 * np.pi / _num(spec, "period", positive=True)
    return CurveReference(str(shape), frozen, curve, rate, ramp, allow_infeasible=allow)


def _square(spec: Mapping[str, object], frozen: tuple[tuple[str, object], ...], ramp: float,
            allow: bool) -> Reference:
    direction = spec.get("direction")
    if direction not in DIRECTIONS:
        raise ReferenceSpecError(f"reference: direction = {_short(direction)}: must be one of "
                                 f"{', '.join(map(repr, DIRECTIONS))}")
    if ramp <= 0:
        raise ReferenceSpecError(f"reference: ramp = {ramp!r} must be > 0 for square (every "
                                 "leg and turn is from rest to rest)")
    x0, y0 = _start(spec)
    return SquareReference("square", frozen, x0=x0, y0=y0, heading=_num(spec, "heading", 0.0),
                           side=_num(spec, "side", positive=True),
                           direction=DIRECTIONS[str(direction)],
                           speed=_num(spec, "speed", positive=True),
                           rate=_num(spec, "rate", positive=True), ramp=ramp,
                           allow_infeasible=allow)


def _nonzero(spec: Mapping[str, object], key: str) -> float:
    val = _num(spec, key)
    if val == 0:
        raise ReferenceSpecError(f"reference: {key} = {spec[key]!r} must not be 0")
    return val


def _robot(params: np.ndarray | None) -> np.ndarray:
    if params is None:

        return table_i().vector()
    return np.asarray(params, dtype=float)


def _freeze(v: object) -> object:
    if isinstance(v, np.ndarray):
        return tuple(map(tuple, v.tolist())) if v.ndim == 2 else tuple(v.tolist())
    if isinstance(v, list):
        return tuple(_freeze(x) for x in v)
    return v


# --- from Python ---------------------------------------------------------------------------

def from_points(points: Any, speed: float, *, v_max: float | None = None,
                a_max: float | None = None, a_lat: float | None = None, closed: bool = False,
                ramp: float = 3.0, params: np.ndarray | None = None,
                allow_infeasible: bool = False) -> Reference:
    """A waypoint path through ``points`` (n, 2) [m], as ``shape = "waypoints"`` in a
    scenario (same keys and validation): speed [m/s] (negative: backwards), v_max [m/s],
    a_max [m/s^2] (default from the steady tilt relation with ``params``, Table I if None),
    a_lat [m/s^2] (default a_max), closed, ramp [s]."""
    spec: dict[str, object] = {"shape": "waypoints", "points": np.asarray(points).tolist()
                               if not isinstance(points, list) else points,
                               "speed": speed, "closed": closed, "ramp": ramp,
                               "allow_infeasible": allow_infeasible}
    spec.update({k: v for k, v in (("v_max", v_max), ("a_max", a_max), ("a_lat", a_lat))
                 if v is not None})
    return make_reference(spec, params=params)


@dataclass(frozen=True)
class FunctionReference(Reference):
    """Rows from a callable of time, checked on construction (``from_function``)."""

    fn: Callable[[np.ndarray], Any]
    duration: float | None

    def _rows(self, tt: np.ndarray) -> np.ndarray:
        return _call(self.fn, tt, self.shape)

    @property
    def end_time(self) -> float | None:
        return self.duration


def _call(fn: Callable[[np.ndarray], Any], t: np.ndarray, name: str) -> np.ndarray:
    try:
        out = np.asarray(fn(t), dtype=float)
    except (TypeError, ValueError) as err:
        raise ReferenceSpecError(f"reference {name}: calling it with t of shape {t.shape} "
                                 f"failed: {err}") from None
    cols = layout.reference().names
    if out.shape != (t.size, len(cols)):
        raise ReferenceSpecError(f"reference {name}: returned shape {out.shape} for t of shape "
                                 f"{t.shape}; expected ({t.size}, {len(cols)}) rows "
                                 f"[{', '.join(cols)}]")
    bad = np.argwhere(~np.isfinite(out))
    if bad.size:
        k, j = (int(i) for i in bad[0])
        raise ReferenceSpecError(f"reference {name}: at t = {t[k]:.6g} s entry {j} is "
                                 f"{out[k, j]!r}; all entries must be finite")
    return out


def check_consistency(rows_at: Callable[[np.ndarray], np.ndarray], t: np.ndarray, name: str,
                      h: float = 1e-4) -> None:
    """Raise ReferenceSpecError where the rows at times t do not follow (8) and their own
    rates: x_r_dot = v_r cos theta_r, y_r_dot = v_r sin theta_r, theta_r_dot = omega_r,
    d v_r/dt = vdot_r, d omega_r/dt = omegadot_r (central differences of step h [s])."""
    r, rp, rm = rows_at(t), rows_at(t + h), rows_at(t - h)
    d = (rp - rm) / (2 * h)
    d[:, 2] = np.angle(np.exp(1j * (rp[:, 2] - rm[:, 2]))) / (2 * h)
    want = np.column_stack([r[:, 3] * np.cos(r[:, 2]), r[:, 3] * np.sin(r[:, 2]), r[:, 4],
                            r[:, 5], r[:, 6]])
    got = d[:, :5]
    names = ("d x_r/dt", "d y_r/dt", "d theta_r/dt", "d v_r/dt", "d omega_r/dt")
    wants = ("v_r cos(theta_r)", "v_r sin(theta_r)", "omega_r", "vdot_r", "omegadot_r")
    scale = 1.0 + np.max(np.abs(want), axis=0)
    err = np.abs(got - want) / scale
    if np.max(err) > 1e-3:
        k, j = np.unravel_index(int(np.argmax(err)), err.shape)
        raise ReferenceSpecError(
            f"reference {name}: at t = {t[k]:.6g} s {names[j]} = {got[k, j]:.6g} but "
            f"{wants[j]} = {want[k, j]:.6g}: the rows must follow (8) and their own rates")


def from_function(fn: Callable[[np.ndarray], Any], *, duration: float | None = None,
                  name: str = "function", allow_infeasible: bool = False) -> Reference:
    """A reference from ``fn(t) -> (n, 7)`` rows [x_r, y_r, theta_r, v_r, omega_r, vdot_r,
    omegadot_r] for times t (n,) [s]. Checked on 1001 times over [0, duration] (10 s if None):
    shape, finiteness, and that the pose and rates follow (8) (``check_consistency``)."""
    if not callable(fn):
        raise ReferenceSpecError(f"reference {name}: {fn!r} is not callable")
    if duration is not None and (isinstance(duration, bool) or not np.isfinite(duration)
                                 or duration <= 0):
        raise ReferenceSpecError(f"reference {name}: duration = {duration!r} must be positive")
    horizon = 10.0 if duration is None else float(duration)
    probe = np.linspace(0.0, horizon, 1001)
    check_consistency(lambda t: _call(fn, t, name), probe, name)
    return FunctionReference(name, (("shape", name),), fn, duration,
                             allow_infeasible=allow_infeasible)

"""``sbtwr calibrate distance``: the absolute scale (the mean wheel radius), which neither
UMBmark nor the gyro can see, from a straight run measured with a tape.

``forms`` writes ``straight.toml`` (a straight path of ``length`` m from rest to rest, driven on
the robot's odometry as the UMBmark runs) and ``measured.toml`` (``distance = `` m, the
distance the axle midpoint travelled, refused until filled; optionally ``odometry_distance``,
what the robot's odometry says it travelled if the firmware reports it: the controller stops
near, not at, the end of its path; default ``length``). ``calibrate`` scales the odometry's
radii by distance / odometry_distance (R_true = R_odometry distance / odometry_distance, the
rolling constraint ds = R dphi) and writes ``robot.toml``; UMBmark then runs on that file.

A tape from the start mark to the end measures the chord, not the path: with unequal wheels the
robot, straight on its odometry, drives an arc of constant curvature. Given ``lateral`` too
(m, how far left of the start line the axle midpoint stopped), the arc is taken as
distance (theta / 2) / sin(theta / 2) with theta = 2 atan(lateral / along) the arc's heading
change (the chord lies at half of it), along = sqrt(distance^2 - lateral^2).

Several runs, averaged: 2 mm of tape on 5 m is 0.04 % of the scale (one sigma), and b, which
UMBmark measures as b / R on this scale, carries it one to one. The form asks for ``runs``
straight runs (``--runs``, default 3: 0.023 %); ``distance``, ``lateral`` and
``odometry_distance`` then take a list, one entry per run (a single number stays valid: one
run), and the radii are scaled by the mean of the runs' distance / odometry_distance.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..robot.odometry import Odometry
from ..scenario import scenarios
from . import files
from .umbmark import RAMP, SETTLE, SPEED, odometry_of, scenario_doc

RUNS = 3  # straight runs the form asks for (module docstring)

FORM_HEADER = """\
Straight-run measurement (sbtwr calibrate distance). Drive straight.toml {runs} time(s), each from
the same marked start; measure the distance the axle midpoint travelled (m) with a tape and
fill it in, one entry per run (distance = [d1, d2, ...]; one number for one run): an empty
distance is refused. Then: sbtwr calibrate distance --robot ROBOT --measured THIS --out DIR"""


def forms(robot: str, out: Path, length: float = 5.0, runs: int = RUNS) -> list[Path]:
    """Write DIR/straight.toml and DIR/measured.toml (``runs`` runs to tape); the paths."""
    if not length > 0:
        raise files.CalibrationError(f"--length {length!r}: must be > 0 m")
    if runs < 1:
        raise files.CalibrationError(f"--runs {runs!r}: must be >= 1")
    path, pset, doc = files.robot(robot)
    name = files.robot_name(robot, path)
    ref = {"shape": "waypoints", "points": [[0.0, 0.0], [length, 0.0]], "speed": SPEED,
           "ramp": RAMP}
    end = scenarios.load({"duration": 1.0, "reference": ref,
                          "controller": {"parameters": name}}).reference.end_time
    files.write_text(out / "straight.toml", files.toml_text(
        scenario_doc(name, pset, doc, "straight", ref, float(math.ceil(end + SETTLE))),
        f"Written by `sbtwr calibrate distance`: a straight run of {length} m, driven on the "
        "robot's odometry."))
    form = files.toml_text({"length": length}, FORM_HEADER.format(runs=runs)) + (
        f"distance = []  # m, the tape-measured distance of each of the {runs} run(s): "
        "fill in\n")
    files.write_text(out / "measured.toml", form)
    return [out / "straight.toml", out / "measured.toml"]


def arc_length(chord: float, lateral: float) -> float:
    """The length of the constant-curvature arc from the start pose whose chord is ``chord``
    and whose end is ``lateral`` to the side of the start line [m] (module docstring)."""
    along = math.sqrt(max(chord**2 - lateral**2, 0.0))
    half = math.atan2(abs(lateral), along)  # the chord's angle: half the heading change
    return chord if half == 0 else chord * half / math.sin(half)


def _entries(path: Path, data: dict[str, Any], key: str, what: str, n: int | None = None,
             positive: bool = True) -> list[float]:
    """The form's ``key``: a number, or a list of them (one per run; ``n`` entries, or one for
    all); CalibrationError naming the file, the key and the value otherwise."""
    v = data.get(key)
    items = v if isinstance(v, list) else [v]
    ok = bool(items) and all(isinstance(x, int | float) and not isinstance(x, bool)
                             and math.isfinite(x) and (x > 0 or not positive) for x in items)
    if not ok or (n is not None and len(items) not in (1, n)):
        runs = "" if n is None else f"; one entry, or {n} (one per run)"
        raise files.CalibrationError(f"{path}: {key} = {v!r}: fill in {what}{runs}")
    return [float(x) for x in items] * (n if n is not None and len(items) == 1 else 1)


def read_distance(path: Path) -> list[tuple[float, float]]:
    """(distance the odometry drove, distance travelled) [m] of each run of a filled form (the
    chord made an arc with ``lateral``)."""
    data = files.read_form(path)
    if "odometry_distance" not in data and "length" in data:
        data["odometry_distance"] = data["length"]
    dist = _entries(path, data, "distance", "the tape-measured distance the axle midpoint "
                    "travelled (m, > 0)")
    n = len(dist)
    odo = _entries(path, data, "odometry_distance", "what the odometry travelled (m, > 0; "
                   "default: length, as written by the form)", n)
    lateral = _entries(path, {"lateral": 0.0, **data}, "lateral", "the end's offset to the "
                       "left of the start line (m), or leave it out", n, positive=False)
    for i, (d, lat) in enumerate(zip(dist, lateral, strict=True)):
        if not abs(lat) < d:
            raise files.CalibrationError(f"{path}: lateral = {data.get('lateral')!r}: run "
                                         f"{i + 1}'s |lateral| must be < its distance {d!r} m")
    return [(o, arc_length(d, lat)) for o, d, lat in zip(odo, dist, lateral, strict=True)]


def calibrate(robot: str, measured: Path, out: Path) -> list[Path]:
    """Write DIR/robot.toml with [odometry] scaled by the runs' mean distance / length; the
    paths."""
    path, pset, _ = files.robot(robot)
    runs = read_distance(measured)
    k = sum(d / o for o, d in runs) / len(runs)
    odo = odometry_of(pset)
    cal = Odometry(odo.radius_right * k, odo.radius_left * k, odo.half_track)
    what = (f"the odometry read {runs[0][0]} m, the tape {runs[0][1]} m" if len(runs) == 1
            else f"{len(runs)} runs, the tape over the odometry {k:.6f} on average")
    text = files.with_odometry(
        path.read_text(), cal,
        f"Written by `sbtwr calibrate distance` from {measured}: {what}\n(radii scaled by "
        f"{k:.6f}; half_track as before).")
    files.write_text(out / "robot.toml", text)
    return [out / "robot.toml"]

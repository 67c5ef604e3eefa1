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
"""

from __future__ import annotations

import math
from pathlib import Path

from ..robot.odometry import Odometry
from ..scenario import scenarios
from . import files
from .umbmark import RAMP, SETTLE, SPEED, odometry_of, scenario_doc

FORM_HEADER = """\
Straight-run measurement (sbtwr calibrate distance). Drive straight.toml from a marked start;
measure the distance the axle midpoint travelled (m) with a tape and fill it in: an empty
distance is refused. Then: sbtwr calibrate distance --robot ROBOT --measured THIS --out DIR"""


def forms(robot: str, out: Path, length: float = 5.0) -> list[Path]:
    """Write DIR/straight.toml and DIR/measured.toml; the paths written."""
    if not length > 0:
        raise files.CalibrationError(f"--length {length!r}: must be > 0 m")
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
    form = files.toml_text({"length": length}, FORM_HEADER) + (
        "distance = []  # m, the tape-measured distance: fill in\n")
    files.write_text(out / "measured.toml", form)
    return [out / "straight.toml", out / "measured.toml"]


def arc_length(chord: float, lateral: float) -> float:
    """The length of the constant-curvature arc from the start pose whose chord is ``chord``
    and whose end is ``lateral`` to the side of the start line [m] (module docstring)."""
    along = math.sqrt(max(chord**2 - lateral**2, 0.0))
    half = math.atan2(abs(lateral), along)  # the chord's angle: half the heading change
    return chord if half == 0 else chord * half / math.sin(half)


def read_distance(path: Path) -> tuple[float, float]:
    """(distance the odometry drove, distance travelled) [m] of a filled form (the chord
    made an arc with ``lateral``)."""
    data = files.read_form(path)
    if "odometry_distance" not in data and "length" in data:
        data["odometry_distance"] = data["length"]
    vals = []
    for k, what in (("odometry_distance", "what the odometry travelled (default: length, "
                                          "as written by the form)"),
                    ("distance", "the tape-measured distance the axle midpoint travelled")):
        v = data.get(k)
        if not isinstance(v, int | float) or isinstance(v, bool) or not v > 0:
            raise files.CalibrationError(f"{path}: {k} = {v!r}: fill in {what} (m, > 0)")
        vals.append(float(v))
    lateral = data.get("lateral", 0.0)
    if not isinstance(lateral, int | float) or isinstance(lateral, bool) or not (
            abs(lateral) < vals[1]):
        raise files.CalibrationError(f"{path}: lateral = {lateral!r}: must be the end's "
                                     "offset to the left of the start line (m), |lateral| < "
                                     "distance (or left out)")
    return vals[0], arc_length(vals[1], float(lateral))


def calibrate(robot: str, measured: Path, out: Path) -> list[Path]:
    """Write DIR/robot.toml with [odometry] scaled by distance / length; the paths."""
    path, pset, _ = files.robot(robot)
    length, distance = read_distance(measured)
    k = distance / length
    odo = odometry_of(pset)
    cal = Odometry(odo.radius_right * k, odo.radius_left * k, odo.half_track)
    text = files.with_odometry(
        path.read_text(), cal,
        f"Written by `sbtwr calibrate distance` from {measured}: the odometry read "
        f"{length} m, the tape {distance} m\n(radii scaled by {k:.6f}; half_track as before).")
    files.write_text(out / "robot.toml", text)
    return [out / "robot.toml"]

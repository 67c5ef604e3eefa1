"""The builder's calibration, simulated: the written runs driven on a plant with other wheels
(``[plant] wheels``, ``half_track``), the ends "measured with a tape" (the true end plus
normal noise of ``tape`` m per coordinate), the forms filled and the commands' fits run. For
the benchmark of the calibration's accuracy and the whole-robot Monte Carlo without a lab.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..robot import params
from ..robot.odometry import Odometry
from ..run import run_scenario
from ..scenario import scenarios
from . import distance, umbmark
from .files import write_text

TAPE = 0.002  # m, one standard deviation per tape reading


def _drive(path: Path, plant: Mapping[str, Any], seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(true end [x, y], the odometry's end [x, y]) of a written run on the plant ``plant``
    ([plant] changes), with the sensors' errors of ``seed``."""
    sc = scenarios.load(path, {**{f"plant.{k}": v for k, v in plant.items()},
                               "sensors.seed": seed})
    res = run_scenario(sc)
    if res.sim.status != "completed":
        raise RuntimeError(f"{path}: the calibration run did not complete: {res.sim.message}")
    return res.sim.x[-1, :2].copy(), res.sim.xhat[-1, :2].copy()


def calibrate_distance(robot: str, plant: Mapping[str, Any], rng: np.random.Generator,
                       work: Path, length: float = 2.0) -> Path:
    """The straight run and its tape measure; the robot file with [odometry] scaled."""
    distance.forms(robot, work, length)
    x_end, odo_end = _drive(work / "straight.toml", plant, int(rng.integers(1 << 30)))
    measured = float(np.hypot(*x_end)) + rng.normal(0.0, TAPE)
    write_text(work / "measured.toml", f"length = {length!r}\ndistance = {measured!r}\n"
               f"odometry_distance = {float(np.hypot(*odo_end))!r}\n")
    return distance.calibrate(robot, work / "measured.toml", work / "cal")[0]


def calibrate_umbmark(robot: str, plant: Mapping[str, Any], rng: np.random.Generator,
                      work: Path, side: float = 2.0, runs: int = umbmark.RUNS) -> Path:
    """UMBmark's runs and their tape measures; the robot file with [odometry] fitted."""
    umbmark.forms(robot, work, side)
    lines = [f"side = {side!r}"]
    for d in ("cw", "ccw"):
        for _ in range(runs):
            end, odo_end = _drive(work / f"{d}.toml", plant, int(rng.integers(1 << 30)))
            end = end + rng.normal(0.0, TAPE, 2)
            lines += ["", "[[run]]", f'direction = "{d}"',
                      f"end = [{float(end[0])!r}, {float(end[1])!r}]",
                      f"odometry_end = [{float(odo_end[0])!r}, {float(odo_end[1])!r}]"]
    write_text(work / "measured.toml", "\n".join(lines) + "\n")
    return umbmark.calibrate(robot, work / "measured.toml", work / "cal")[0]


def calibrated(robot: str, plant: Mapping[str, Any], seed: int, *, length: float = 2.0,
               side: float = 2.0, runs: int = umbmark.RUNS) -> Odometry:
    """A builder's calibration of ``robot`` whose real wheels are ``plant`` ([plant] wheels,
    half_track): the straight run, then UMBmark on its result; the [odometry] found."""
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        scaled = calibrate_distance(robot, plant, rng, Path(tmp, "distance"), length)
        final = calibrate_umbmark(str(scaled), plant, rng, Path(tmp, "umbmark"), side, runs)
        odo = params.load(final).odometry
    assert odo is not None
    return odo

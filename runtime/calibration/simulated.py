"""The builder's calibration, simulated: the written runs driven on a plant with other wheels
(scenario changes: ``plant.wheels``, ``plant.half_track``, ``plant.scale``, the sensors'), the
ends "measured with a tape" (the true end plus normal noise of ``tape`` m per coordinate), the
forms filled and the commands' fits run; optionally the gyro's estimate of the half-track and
the ratio over the same squares (``runtime.estimation.track``) fused with UMBmark's by their
variances. For the benchmark of the calibration's accuracy and the whole-robot Monte Carlo
without a lab.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..estimation import track
from ..estimation.track import TrackEstimate
from ..robot import params
from ..robot.odometry import Odometry
from ..run import run_scenario
from ..scenario import scenarios
from . import borenstein, distance, umbmark
from .files import write_text

TAPE = 0.002  # m, one standard deviation per tape reading


class CalibrationRunError(RuntimeError):
    """A calibration run that did not complete (the robot fell)."""


def _drive(path: Path, changes: Mapping[str, Any], seed: int) -> tuple[Any, Any]:
    """(the scenario, its result) of a written run on the plant of ``changes`` (scenario
    changes, dotted), with the sensors' errors of ``seed``; CalibrationRunError if it did not
    complete."""
    sc = scenarios.load(path, {**changes, "sensors.seed": seed}, origin="calibration")
    res = run_scenario(sc)
    if res.sim.status != "completed":
        raise CalibrationRunError(f"{path}: the calibration run did not complete: "
                                  f"{res.sim.message}")
    return sc, res


def _ends(res: Any) -> tuple[np.ndarray, np.ndarray]:
    """(true end [x, y], the odometry's end [x, y]) of a run."""
    return res.sim.x[-1, :2].copy(), res.sim.xhat[-1, :2].copy()


def calibrate_distance(robot: str, changes: Mapping[str, Any], rng: np.random.Generator,
                       work: Path, length: float = 2.0, tape: float = TAPE, runs: int = 1
                       ) -> Path:
    """The straight run ``runs`` times and their tape measures; the robot file with
    [odometry] scaled (by the runs' mean)."""
    distance.forms(robot, work, length, runs)
    cols: dict[str, list[float]] = {"distance": [], "lateral": [], "odometry_distance": []}
    for _ in range(runs):
        x_end, odo_end = _ends(_drive(work / "straight.toml", changes,
                                      int(rng.integers(1 << 30)))[1])
        cols["distance"].append(float(np.hypot(*x_end)) + rng.normal(0.0, tape))
        cols["lateral"].append(float(x_end[1]) + rng.normal(0.0, tape))
        cols["odometry_distance"].append(
            distance.arc_length(float(np.hypot(*odo_end)), float(odo_end[1])))
    write_text(work / "measured.toml", f"length = {length!r}\n" + "".join(
        f"{k} = [{', '.join(repr(float(v)) for v in vs)}]\n" for k, vs in cols.items()))
    return distance.calibrate(robot, work / "measured.toml", work / "cal")[0]


def calibrate_umbmark(robot: str, changes: Mapping[str, Any], rng: np.random.Generator,
                      work: Path, side: float = 2.0, runs: int = umbmark.RUNS,
                      tape: float = TAPE) -> tuple[Path, list[TrackEstimate]]:
    """UMBmark's runs and their tape measures: the robot file with [odometry] fitted, and the
    gyro's track estimate over each run."""
    umbmark.forms(robot, work, side)
    lines = [f"side = {side!r}"]
    gyro = []
    for d in ("cw", "ccw"):
        for _ in range(runs):
            sc, res = _drive(work / f"{d}.toml", changes, int(rng.integers(1 << 30)))
            end, odo_end = _ends(res)
            end = end + rng.normal(0.0, tape, 2)
            assert sc.sensors is not None
            gyro.append(track.estimate(res.sim.readings, res.sim.xhat, sc.sim.dt,
                                       sc.sensors.encoders.counts_per_rev,
                                       _odometry_mean(sc.controller_params)))
            lines += ["", "[[run]]", f'direction = "{d}"',
                      f"end = [{float(end[0])!r}, {float(end[1])!r}]",
                      f"odometry_end = [{float(odo_end[0])!r}, {float(odo_end[1])!r}]"]
    write_text(work / "measured.toml", "\n".join(lines) + "\n")
    return umbmark.calibrate(robot, work / "measured.toml", work / "cal")[0], gyro


def _odometry_mean(pset: params.ParameterSet) -> np.ndarray:
    """p with R and b those of the set's [odometry] (the mean radius): the track filter's."""
    odo = umbmark.odometry_of(pset)
    return pset.replace(R=(odo.radius_right + odo.radius_left) / 2,
                        b=odo.half_track).vector()


def fuse(umb: Odometry, fit: Mapping[str, float], gyro: list[TrackEstimate]) -> Odometry:
    """UMBmark's [odometry] and the gyro's estimates over its runs, weighted by their inverse
    variances (b, and e = (R_r - R_l) / (R_r + R_l)); the mean radius UMBmark's."""
    r0 = (umb.radius_right + umb.radius_left) / 2
    e_u = (umb.radius_right - umb.radius_left) / (2 * r0)
    b = [(umb.half_track, fit["sigma_b"])] + [(g.b[-1], g.sigma_b[-1]) for g in gyro]
    e = [(e_u, fit["sigma_e"])] + [((g.ratio[-1] - 1) / (g.ratio[-1] + 1), g.sigma_e[-1])
                                   for g in gyro]

    def mean(pairs: list[tuple[float, float]]) -> float:
        w = np.array([1 / s**2 for _, s in pairs])
        return float(np.sum(w * np.array([v for v, _ in pairs])) / np.sum(w))

    ef = mean(e)
    return Odometry(r0 * (1 + ef), r0 * (1 - ef), mean(b))


def calibrated(robot: str, changes: Mapping[str, Any], seed: int, *, length: float = 2.0,
               side: float = 2.0, runs: int = umbmark.RUNS, tape: float = TAPE,
               gyro: bool = True, rounds: int = 1, straight_runs: int = 1,
               details: dict[str, Any] | None = None) -> dict[str, Odometry]:
    """A builder's calibration of ``robot`` whose real robot is the scenario ``changes``
    (``plant.wheels``, ...): the straight run, then UMBmark on its result, ``rounds`` times
    (each round's straight run, ``straight_runs`` times, and squares driven on the previous
    round's robot file); the [odometry] found:
    "umbmark" (distance and UMBmark's least-squares fit, the last round), "bf" (Borenstein and
    Feng's formulas on the first round's runs), "fused" (the last round's with the gyro's over
    its squares, if ``gyro``). ``details``, if given, receives per round the runs, the
    odometry they were driven on, both fits and the gyro's estimates (``rounds``: a list)."""
    rng = np.random.default_rng(seed)
    done: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        current = robot
        for r in range(rounds):
            # each round's straight run on the last round's ratio: with wheels up to 2 % apart
            # the first one curves by 0.45 rad over 5 m, and the chord's arc correction
            # (distance.arc_length) leaves the scale up to 0.14 % off; on a ratio within 0.05 %
            # the run is straight to 0.01 rad
            current = str(calibrate_distance(current, changes, rng, Path(tmp, f"distance{r}"),
                                             length, tape, straight_runs))
            work = Path(tmp, f"umbmark{r}")
            final, estimates = calibrate_umbmark(current, changes, rng, work, side, runs, tape)
            side_, runs_ = umbmark.read_runs(work / "measured.toml")
            before = umbmark.odometry_of(params.load(current))
            done.append({"runs": runs_, "before": before, "gyro": estimates,
                         "fit": umbmark.fit_runs(side_, runs_, before),
                         "bf": borenstein.fit_runs(side_, runs_, before)})
            current = str(final)
    odo = done[-1]["fit"]["odometry"]
    out = {"umbmark": odo, "bf": done[0]["bf"]["odometry"]}
    if gyro:
        out["fused"] = fuse(odo, done[-1]["fit"], done[-1]["gyro"])
    if details is not None:
        details.update(side=side, rounds=done)
    return out

"""``sbtwr identify``: a log and a prior in, a robot file, intervals and a verdict out.

``identify(log, robot, out, valid)`` reads and checks the log (``logs``) and the prior
(``prior``), holds out the last quarter of the log (or takes ``valid``), fits the most excited
segments of the rest (``fit``), and judges the estimate on the held-out rows (``validate``);
``report`` writes ``robot.toml``, ``identify.md``, ``identify.json`` and the figures.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import InputError
from ..robot import params
from . import fit, logs, problem, report, validate
from . import prior as prior_mod
from .figures import held_out_figure
from .model import CHANNELS

#: Held out when no validation log is given: the last quarter.
HELD_OUT = 0.25
#: A log whose drive and rates spread less than this (in their units) is too quiet.
QUIET = {"drive": 1e-3, "gyro_y": 1e-3}


@dataclass(frozen=True)
class Identification:
    """The result: the identified q, the robot file's text, and the summary (identify.json)."""

    q: np.ndarray
    robot_toml: str
    summary: Mapping[str, Any]

    def estimate(self, name: str) -> float:
        """An identified entry by its name in [identify] free (``imu.mount[2]``, ...)."""
        for row in self.summary["statistics"]["parameters"]:
            if row["name"] == name:
                return float(row["estimate"])
        raise KeyError(name)


def _quiet(log: logs.SensorLog) -> None:
    spread = {"drive": float(np.nanstd(log.drive)), "gyro_y": float(np.nanstd(log.imu[:, 1]))}
    if all(spread[k] < QUIET[k] for k in QUIET):
        raise logs.LogError(f"{log.source}: too quiet to identify anything: the drive spreads "
                            f"{spread['drive']:.3g} and the pitch rate {spread['gyro_y']:.3g} "
                            "rad/s; log the robot balancing and moving (`sbtwr excite`)")


def _segments(log: logs.SensorLog, rows: range, prior: prior_mod.Prior) -> list[fit.Segment]:
    seconds = float(prior.settings["segment_seconds"])
    count = int(prior.settings["segments"])
    M = max(1, round(float(prior.settings["interval"]) / log.dt))
    seconds = max(M * log.dt, math.floor(seconds / (M * log.dt)) * M * log.dt)
    segs = fit.select_segments(problem.excitation(log), rows, seconds, count, log.dt)
    if not segs:
        raise logs.LogError(f"{log.source}: too short to identify: {len(rows)} estimation rows "
                            f"({len(rows) * log.dt:.3g} s) hold no {seconds:g} s segment "
                            "(identify.segment_seconds)")
    return segs


def identify(log: str | Path | logs.SensorLog, robot: str | Path | prior_mod.Prior,
             out: str | Path | None = None, valid: str | Path | logs.SensorLog | None = None,
             *, verbose: bool = False, plots: bool = True) -> Identification:
    """Identify the free entries of a prior robot file from a sensor log.

    Parameters
    ----------
    log : path or SensorLog
        The log (the CSV contract of ``sbtwr.identify.logs``).
    robot : path or Prior
        The prior robot file with [sensors] and [identify] (``sbtwr.identify.prior``).
    out : path, optional
        Directory to write robot.toml, identify.md, identify.json and figures into.
    valid : path or SensorLog, optional
        A held-out log; default: the last quarter of ``log`` is held out.

    Returns
    -------
    Identification
        ``q`` the identified vector (``model.q_names``), the robot file, the summary.
    """
    pr = robot if isinstance(robot, prior_mod.Prior) else prior_mod.load(robot)
    lg = log if isinstance(log, logs.SensorLog) else logs.read(log)
    cpr, motors = pr.sensors.encoders.counts_per_rev, pr.robot.motors
    vmax = motors["voltage_max"] if motors is not None else None

    def checked(x: logs.SensorLog) -> logs.SensorLog:
        return logs.check_robot(x, problem.max_wheel_rate(pr), cpr, vmax)

    lg = checked(lg)
    _quiet(lg)
    if valid is None:
        n_est = round(lg.n * (1 - HELD_OUT))
        vlog, held = lg.rows(n_est, lg.n), f"the last quarter of the log, rows {n_est + 2}-"
        held += f"{lg.n + 1}"
    else:
        n_est = lg.n
        vlog = checked(valid if isinstance(valid, logs.SensorLog) else logs.read(valid))
        held = f"{vlog.source}"
    pb = problem.build(lg, pr)
    segs = _segments(lg, range(0, n_est), pr)
    res = fit.solve(pb, segs, verbose=verbose)
    warnings = list(lg.warnings) + (list(vlog.warnings) if valid is not None else [])
    if res.status != "Solve_Succeeded":
        warnings.append(f"IPOPT ended with {res.status} after {res.iterations} iterations: "
                        "the estimate may not be the optimum")
    stats = report.statistics(pr, res)
    ho = validate.held_out(problem.build(vlog, pr), res.q)
    summary = {
        "log": lg.source, "prior": pr.source, "held_out_rows": held,
        "fit": {"status": res.status, "iterations": res.iterations, "seconds": res.seconds,
                "cost": res.cost, "method": "multiple shooting, output error, IPOPT",
                "interval_rows": pb.interval_rows},
        "segments": [{"start": s.start + 2, "stop": s.stop + 1, "t0": float(lg.t[s.start]),
                      "t1": float(lg.t[s.stop - 1])} for s in segs],
        "statistics": stats, "held_out": {k: v for k, v in ho.items() if k != "example"},
        "warnings": warnings, "channels": list(CHANNELS),
    }
    text = report.robot_toml(pr, res.q, lg.source)
    problem_text = _robot_problem(text)
    if problem_text:
        warnings.append(f"the identified robot.toml does not load as a robot file: "
                        f"{problem_text}")
    ident = Identification(res.q, text, summary)
    if out is not None:
        write(Path(out), ident, ho.get("example"), vlog.dt, plots)
    return ident


def _robot_problem(text: str) -> str | None:
    """Why the identified robot file would not load (a weakly identified inertia can break
    the triangle inequality), or None."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "robot.toml")
        path.write_text(text)
        try:
            params.load(path)
        except InputError as err:
            return str(err).replace(str(path) + ": ", "")
    return None


def write(out: Path, ident: Identification, example: Mapping[str, Any] | None, dt: float,
          plots: bool) -> list[Path]:
    """The result's files in ``out`` (created)."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "robot.toml", out / "identify.md", out / "identify.json"]
    paths[0].write_text(ident.robot_toml)
    paths[1].write_text(report.markdown(ident.summary))
    report.write_json(paths[2], ident.summary)
    if plots and example is not None:
        paths.append(held_out_figure(out / "held_out.png", example, dt))
    return paths

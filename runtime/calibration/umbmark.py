"""``sbtwr calibrate umbmark``: UMBmark (Borenstein and Feng, 1996) as two scenarios and a form.

``forms`` writes ``cw.toml`` and ``ccw.toml`` (the square of ``side`` m, clockwise and
counter-clockwise, turns in place at the corners, driven on the robot's odometry: its
``[sensors]`` or the default sensors, the EKF, the designed LQR) and ``measured.toml``, one
``[[run]]`` per run (``direction``, ``end = [x, y]`` m, where the axle midpoint stopped in the
start pose's frame: x forward, y left), refused until every ``end`` is filled. Optionally
``odometry_end = [x, y]``: where the robot's own odometry says it stopped (if the firmware
reports it; default [0, 0], the start): the controller stops near, not at, its reference, and
the fit then models the offset (below).

``fit`` reads the filled form and fits the radius ratio and the half-track by least squares on
the closed-form path (``calibration.square``): the mean radius stays the odometry's (neither the
square nor the gyro sees the scale: ``sbtwr calibrate distance``). Unknowns: e = (R_r - R_l) /
(R_r + R_l) and b; every run gives two equations (its end's x and y). The report gives the
estimates with their standard errors (from the residuals' scatter and the Jacobian) and the end
error the calibrated odometry is expected to leave (the covariance through the model).

The odometry's offset o = odometry_end from the square's end (0, 0) is a move in the odometry's
frame; where the odometry is at the square's end the robot really is at the closed form's
pose (P, theta), so the robot stops at P + Rot(theta - d 2 pi) o (first order in o, d = +-1 the
direction). Not the sum P + o: with wheels 0.5 % apart on a 4 m square the true heading is
0.46 rad off the odometry's at the end, and the controller's 2.6 cm offset then misplaces the
end by about 1 cm (measured: bench/calibration.py), the b fit by 0.1 %.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from ..robot.odometry import Odometry
from ..scenario import scenarios
from ..scenario.square import DIRECTIONS
from . import borenstein, files
from .square import Run, end_pose, stop

RUNS = 5  # UMBmark: five runs each way
SPEED, RATE, RAMP = 0.3, 1.5, 1.0  # m/s on the legs, rad/s in the turns, s
SETTLE = 2.0  # s at rest after the square

FORM_HEADER = """\
UMBmark measurements (sbtwr calibrate umbmark). Drive cw.toml and ccw.toml {runs} times each,
starting each run from the same marked pose; after each run measure where the axle midpoint
stopped, in the frame of the start pose: x forward, y to the left (m). Fill every end = [x, y];
an empty end is refused. Then: sbtwr calibrate umbmark --robot ROBOT --measured THIS --out DIR"""


def odometry_of(pset: Any) -> Odometry:
    """The odometry a robot runs on: its [odometry], else p's R (both wheels) and b."""
    if pset.odometry is not None:
        return pset.odometry
    return Odometry(pset["R"], pset["R"], pset["b"])


def scenario_doc(robot: str, pset: Any, doc: dict[str, Any], name: str,
                 reference: dict[str, Any], duration: float) -> dict[str, Any]:
    """A calibration run on ``robot``: its [sensors] (else the defaults), the EKF, the default
    controller (the sliding-mode one: at rest it stops within 2 cm of its reference on the
    hobby robot, the LQR 8 cm off, against the motors' Coulomb friction); through its motors if
    it has [motors]."""
    motors = pset.motors is not None
    out: dict[str, Any] = {
        "name": name, "description": f"calibration run on {robot}", "duration": duration,
        "reference": reference, "plant": {"parameters": robot},
        "controller": {"parameters": robot, "output": "voltage" if motors else "torque"},
    }
    if motors:  # the reflected rotor inertia's electrical damping (as the hobby scenarios)
        out["simulation"] = {"substeps": 4}
    out["sensors"] = dict(doc.get("sensors", {"seed": 1}))
    # the gyro's track estimate off: the runs measure the encoders' odometry
    out["estimator"] = {"kind": "ekf", "track": False}
    return out


def square_doc(robot: str, pset: Any, doc: dict[str, Any], direction: str, side: float
               ) -> dict[str, Any]:
    ref = {"shape": "square", "side": side, "direction": direction, "speed": SPEED,
           "rate": RATE, "ramp": RAMP}
    end = scenarios.load({"duration": 1.0, "reference": ref}).reference.end_time
    return scenario_doc(robot, pset, doc, f"umbmark_{direction}", ref,
                        float(math.ceil(end + SETTLE)))


def forms(robot: str, out: Path, side: float = 4.0) -> list[Path]:
    """Write DIR/cw.toml, DIR/ccw.toml and DIR/measured.toml; the paths written."""
    if not side > 0:
        raise files.CalibrationError(f"--side {side!r}: must be > 0 m")
    path, pset, doc = files.robot(robot)
    name = files.robot_name(robot, path)
    written = []
    for d in DIRECTIONS:
        p = out / f"{d}.toml"
        files.write_text(p, files.toml_text(
            square_doc(name, pset, doc, d, side),
            f"Written by `sbtwr calibrate umbmark`: UMBmark's {d} square of {side} m, turns "
            "in place at the corners,\ndriven on the robot's odometry."))
        written.append(p)
    runs = "\n".join(f'\n[[run]]\ndirection = "{d}"\nend = []  # [x, y] m: fill in'
                     for d in DIRECTIONS for _ in range(RUNS))
    form = (files.toml_text({"side": side}, FORM_HEADER.format(runs=RUNS)) + runs + "\n")
    files.write_text(out / "measured.toml", form)
    return [*written, out / "measured.toml"]


def _pair(v: object) -> bool:
    return isinstance(v, list) and len(v) == 2 and all(
        isinstance(x, int | float) and not isinstance(x, bool) and np.isfinite(x) for x in v)


def read_runs(path: Path) -> tuple[float, list[Run]]:
    """(side [m], the runs) of a filled form."""
    data = files.read_form(path)
    side = data.get("side")
    if not isinstance(side, int | float) or isinstance(side, bool) or not side > 0:
        raise files.CalibrationError(f"{path}: side = {side!r}: must be the square's side > 0 "
                                     "m (as written by the form)")
    runs = data.get("run")
    if not isinstance(runs, list) or not runs:
        raise files.CalibrationError(f"{path}: run: give one [[run]] table per run")
    out = []
    for i, r in enumerate(runs):
        d, end = r.get("direction"), r.get("end")
        if d not in DIRECTIONS:
            raise files.CalibrationError(f"{path}: run[{i}].direction = {d!r}: must be one of "
                                         f"{', '.join(map(repr, DIRECTIONS))}")
        if not _pair(end):
            raise files.CalibrationError(
                f"{path}: run[{i}].end = {end!r}: fill in [x, y] (m), where the axle midpoint "
                "stopped in the start pose's frame (x forward, y left)")
        odo_end = r.get("odometry_end", [0.0, 0.0])
        if not _pair(odo_end):
            raise files.CalibrationError(f"{path}: run[{i}].odometry_end = {odo_end!r}: must "
                                         "be [x, y] (m), the odometry's end (or left out)")
        out.append((DIRECTIONS[d], np.array(end, dtype=float), np.array(odo_end, float)))
    if {r[0] for r in out} != set(DIRECTIONS.values()):
        raise files.CalibrationError(f"{path}: run: needs runs in both directions (cw, ccw)")
    return float(side), out


def fit_runs(side: float, runs: list[Run], odo: Odometry) -> dict[str, Any]:
    """The least-squares fit (module docstring): the calibrated Odometry, the standard errors
    of e and b, the residuals' RMS and the expected end error [m]."""
    r0 = (odo.radius_right + odo.radius_left) / 2
    used = (odo.radius_right, odo.radius_left, odo.half_track)

    def truth(q: np.ndarray) -> tuple[float, float, float]:
        return r0 * (1 + q[0]), r0 * (1 - q[0]), q[1]

    def residual(q: np.ndarray) -> np.ndarray:
        return np.concatenate([stop(side, d, used, truth(q), o) - end for d, end, o in runs])

    e0 = (odo.radius_right - odo.radius_left) / (2 * r0)
    sol = least_squares(residual, [e0, odo.half_track], x_scale=[1e-3, odo.half_track * 1e-3],
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    dof = max(sol.fun.size - 2, 1)
    sigma = float(np.sqrt(np.sum(sol.fun**2) / dof))
    cov = np.linalg.inv(sol.jac.T @ sol.jac) * sigma**2
    cal = Odometry(*map(float, truth(sol.x)))
    # the end error left once the odometry is the calibrated one: the fit's uncertainty
    # through the model (first order), per direction, RMS of the end's distance
    expected = []
    for d in DIRECTIONS.values():
        def end_of(q: np.ndarray, d: float = d) -> np.ndarray:
            return end_pose(side, d, (cal.radius_right, cal.radius_left, cal.half_track),
                            truth(q))[:2]
        h = np.array([1e-7, 1e-7 * cal.half_track])
        J = np.column_stack([(end_of(sol.x + h[k] * np.eye(2)[k]) -
                              end_of(sol.x - h[k] * np.eye(2)[k])) / (2 * h[k])
                             for k in range(2)])
        expected.append(float(np.sqrt(np.trace(J @ cov @ J.T))))
    return {"odometry": cal, "ratio": cal.radius_right / cal.radius_left,
            "sigma_e": float(np.sqrt(cov[0, 0])), "sigma_b": float(np.sqrt(cov[1, 1])),
            "rms": float(np.sqrt(np.mean(sol.fun**2))), "sigma": sigma,
            "expected_end_error": max(expected), "runs": len(runs)}


def report(robot: Path, measured: Path, side: float, fit: dict[str, Any],
           before: Odometry, bf: dict[str, Any]) -> str:
    cal, b_f = fit["odometry"], bf["odometry"]
    return "\n".join([
        "# UMBmark calibration", "",
        f"Robot file: `{robot}`; measurements: `{measured}` ({fit['runs']} runs, square of "
        f"{side} m).", "",
        "Least-squares fit of the radius ratio and the half-track on the closed-form path of "
        "the square driven on the odometry (runtime/calibration/square.py); the mean radius "
        "is kept (`sbtwr calibrate distance` measures it).", "",
        "| quantity | before | calibrated | standard error |", "|---|---|---|---|",
        f"| radius_right (m) | {before.radius_right:.6g} | {cal.radius_right:.6g} | |",
        f"| radius_left (m) | {before.radius_left:.6g} | {cal.radius_left:.6g} | |",
        f"| ratio R_right / R_left | {before.radius_right / before.radius_left:.6f} | "
        f"{fit['ratio']:.6f} | {2 * fit['sigma_e']:.2e} |",
        f"| half_track (m) | {before.half_track:.6g} | {cal.half_track:.6g} | "
        f"{fit['sigma_b']:.2e} |", "",
        f"Residuals of the measured ends: RMS {fit['rms'] * 1e3:.2f} mm. Expected end error of "
        f"the square with the calibrated odometry (the fit's uncertainty through the model): "
        f"{fit['expected_end_error'] * 1e3:.2f} mm.", "",
        f"Borenstein and Feng's formulas on the same runs (first order in the errors, for "
        f"comparison; not used): E_d = {bf['E_d']:.6f}, E_b = {bf['E_b']:.6f}, the ratio "
        f"{bf['ratio']:.6f}, half_track {b_f.half_track:.6g} m.", ""])


def calibrate(robot: str, measured: Path, out: Path) -> list[Path]:
    """Write DIR/robot.toml (the robot file plus [odometry]) and DIR/umbmark.md; the paths."""
    path, pset, _ = files.robot(robot)
    side, runs = read_runs(measured)
    before = odometry_of(pset)
    fit = fit_runs(side, runs, before)
    cal = fit["odometry"]
    text = files.with_odometry(
        path.read_text(), cal,
        f"Written by `sbtwr calibrate umbmark` from {measured} ({fit['runs']} runs): the "
        f"ratio {fit['ratio']:.6f} +- {2 * fit['sigma_e']:.1e},\nhalf_track +- "
        f"{fit['sigma_b']:.1e} m (umbmark.md).")
    files.write_text(out / "robot.toml", text)
    files.write_text(out / "umbmark.md", report(path, measured, side, fit, before,
                                                borenstein.fit_runs(side, runs, before)))
    return [out / "robot.toml", out / "umbmark.md"]

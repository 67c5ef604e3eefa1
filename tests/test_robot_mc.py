"""The whole-robot Monte Carlo (runtime/robot_mc.py): seeded draws within their ranges, the
Wilson interval, local worker processes, and every failed draw written as a
scenario that `sbtwr simulate` replays exactly."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from sbtwr.core.errors import InputError
from sbtwr.robot import params
from sbtwr.scenario import scenarios
from sbtwr.studies import robot_montecarlo as robot_mc

pytestmark = pytest.mark.tools("cc")  # the compiled loop, built on the host

STUDY = """
description = "a test study"
scenarios = ["hobby_circle_sensors"]
variants = ["smc"]
n = 3
seed = 4
success_error = {err}
duration = 4.0

[draw]
spread = 0.3
mount_offset = [0.01, 0.01, 0.02]
gyro_bias = 0.02
accel_bias = 0.15
{extra}
"""


def _study(tmp_path, err=0.05, extra="", name="s.toml"):
    f = tmp_path / name
    f.write_text(STUDY.format(err=err, extra=extra))
    return robot_mc.load(f)


def test_draws_are_seeded_and_within_their_ranges(tmp_path):
    st = _study(tmp_path, extra="spread_of = { R = 0.001 }")
    sc = scenarios.load("hobby_circle_sensors")
    a = [robot_mc.draw(sc, st, i) for i in range(40)]
    assert a[3] == robot_mc.draw(sc, st, 3)  # per draw index, whatever was drawn before
    assert a[0] != a[1]
    f = np.array([[d["plant.scale"][k] for k in params.names()] for d in a])
    names = list(params.names())
    for k in ("g", "gear_ratio"):
        assert np.all(f[:, names.index(k)] == 1.0)
    r = f[:, names.index("R")]
    assert np.all(np.abs(r - 1) <= 0.001) and np.ptp(r) > 0
    others = np.delete(f, [names.index(k) for k in ("g", "gear_ratio", "R")], axis=1)
    assert others.min() >= 0.7 and others.max() <= 1.3 and others.min() < 0.75
    assert others.max() > 1.25
    mounts = np.array([d["sensors.imu.mount"] for d in a]) - np.array(sc.sensors.imu.mount)
    assert np.all(np.abs(mounts) <= [0.01, 0.01, 0.02]) and np.abs(mounts).max() > 0.015
    gyro = np.array([d["sensors.imu.gyro_bias"] for d in a])
    accel = np.array([d["sensors.imu.accel_bias"] for d in a])
    assert np.abs(gyro).max() <= 0.02 and np.abs(accel).max() <= 0.15
    assert len({d["sensors.seed"] for d in a}) == len(a)
    for d in a[:5]:  # every draw is a valid scenario, with a physical plant
        scenarios.load("hobby_circle_sensors", d)


def test_wilson_interval():
    z = robot_mc.Z95
    lo, hi = robot_mc.wilson(500, 500)
    assert lo == pytest.approx(500 / (500 + z * z), rel=1e-12) and hi == 1.0
    lo, hi = robot_mc.wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(z * z / (10 + z * z), rel=1e-12)
    lo, hi = robot_mc.wilson(498, 500)
    assert lo < 0.99 < 498 / 500 < hi  # 99.6 % observed in 500 runs does not show 99 %


def test_study_refuses_unmeasured_or_torque_scenarios(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(STUDY.format(err=0.05, extra="").replace("hobby_circle_sensors", "circle"))
    with pytest.raises(InputError, match=r"must have \[sensors\] and controller.output"):
        robot_mc.load(f)


def test_every_failed_draw_replays_exactly(tmp_path):
    """A study that must fail (no measured wheel radius, a 1 mm success radius): each failure
    is a scenario file; `sbtwr simulate` on it gives the Monte Carlo's final error, bit for
    bit."""
    st = _study(tmp_path, err=0.001)
    results = robot_mc.run(st, workers=2)
    summ = robot_mc.write(tmp_path / "out", results, st)
    assert summ[0]["runs"] == 3 and summ[0]["successes"] == 0
    lo, hi = robot_mc.wilson(0, 3)
    assert (summ[0]["ci_low"], summ[0]["ci_high"]) == (lo, hi)
    files = sorted((tmp_path / "out" / "failures").glob("*.toml"))
    assert len(files) == 3
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "| hobby_circle_sensors | smc | 0 | off track |" in text
    for f, r in zip(files, results, strict=True):
        out = tmp_path / f"replay_{f.stem}"
        proc = subprocess.run([sys.executable, "-m", "sbtwr", "simulate", "--scenario", str(f),
                               "--out", str(out), "--no-plots", "--quiet"],
                              capture_output=True, text=True, check=False)
        assert proc.returncode in (0, 1), proc.stderr
        m = json.loads((out / "metrics.json").read_text())
        m = m.get("data", m)
        assert m["final_position_error_m"] == r["final_position_error_m"], f.name
        assert m["max_abs_alpha_rad"] == r["max_abs_alpha_rad"]


def test_cli_runs_a_study_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(STUDY.format(err=0.05, extra="spread_of = { R = 0.0, b = 0.0 }")
                 .replace("n = 3", "n = 2"))
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "sbtwr", "robot", "--study", str(f), "--out",
                           str(out), "--workers", "1", "--quiet"], capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    summ = json.loads((out / "summary.json").read_text())["summary"]
    assert summ[0]["runs"] == 2 and math.isfinite(summ[0]["final_median_m"])
    assert "95 % CI" in proc.stdout


def test_calibrated_draws_beat_uncalibrated_and_replay(tmp_path):
    """Builder's wheels (1 % each, b 1 %): each draw calibrates first (a straight run and one
    UMBmark square each way, taped with 2 mm noise, the gyro fused), and ends far closer than
    without; a failed draw's file (plant.wheels, controller.odometry) replays bit for bit."""
    extra = ("spread_of = { R = 0.01, b = 0.01 }\nwheels = 0.01\n\n[calibration]\nruns = 1\n"
             "rounds = 1\nside = 1.0\nlength = 2.0\n")
    st = _study(tmp_path, err=0.001, extra=extra, name="cal.toml")
    st = robot_mc.Study(**{**st.__dict__, "n": 1, "duration": 20.0})
    results = robot_mc.run(st, workers=1)
    changes = results[0]["changes"]
    R = params.load("hobby")["R"] * changes["plant.scale"]["R"]
    w = changes["plant.wheels"]
    assert abs(w["right"] / R - 1) <= 0.01 and abs(w["left"] / R - 1) <= 0.01
    odo = changes["controller.odometry"]
    assert odo["radius_right"] / odo["radius_left"] == pytest.approx(w["right"] / w["left"],
                                                                      rel=2e-3)
    plain = robot_mc.Study(**{**st.__dict__, "calibration": ()})
    raw = robot_mc.run(plain, workers=1)
    assert "controller.odometry" not in raw[0]["changes"]
    assert results[0]["final_position_error_m"] < raw[0]["final_position_error_m"] / 3
    robot_mc.write(tmp_path / "out", results, st)
    (f,) = sorted((tmp_path / "out" / "failures").glob("*.toml"))
    out = tmp_path / "replay"
    proc = subprocess.run([sys.executable, "-m", "sbtwr", "simulate", "--scenario", str(f),
                           "--out", str(out), "--no-plots", "--quiet"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode in (0, 1), proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m.get("data", m)["final_position_error_m"] == results[0]["final_position_error_m"]


def test_a_draw_that_falls_in_its_calibration_fails_without_stopping_the_study(monkeypatch):
    from sbtwr.calibration import simulated

    def fell(*args, **kwargs):
        raise simulated.CalibrationRunError("cw.toml: the calibration run did not complete")

    monkeypatch.setattr(simulated, "calibrated", fell)
    settings = {"length": 2.0, "side": 2.0, "runs": 1, "rounds": 1, "straight_runs": 1,
                "tape": 0.002,
                "gyro": "off"}
    assert robot_mc.calibrate_draw("hobby", {}, 0, settings) == {}
    r = robot_mc.run_task(robot_mc.Task("hobby_circle_sensors", "smc", 3,
                                        (("controller.odometry", {}),), 0.05))
    assert (r["success"], r["mode"]) == (False, "fell")
    summ = robot_mc.summary([r])[0]
    assert (summ["successes"], summ["fell"]) == (0, 1)


def test_a_draw_whose_robot_cannot_follow_the_path_fails_without_stopping_the_study(
        monkeypatch):
    from sbtwr.scenario.feasibility import FeasibilityError

    def infeasible(*args, **kwargs):
        raise FeasibilityError("draw: reference: the path needs 2.1 N m, the motors give 1.2")

    monkeypatch.setattr(robot_mc, "run_scenario", infeasible)
    r = robot_mc.run_task(robot_mc.Task("hobby_circle_sensors", "smc", 4, (), 0.05))
    assert (r["success"], r["mode"], r["index"]) == (False, "infeasible", 4)
    assert "2.1 N m" in r["message"]
    summ = robot_mc.summary([r])[0]
    assert (summ["successes"], summ["infeasible"], summ["fell"]) == (0, 1, 0)

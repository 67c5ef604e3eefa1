"""The measured closed loop (issue #10): sensors -> estimator -> controller -> plant, the
targets with the default sensors, the estimator's convergence, the SIL loop against the compiled
one, the sensor errors, the delay, and the [sensors] / [estimator] sections."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.core import artifacts
from sbtwr.estimation import sensors as sensing
from sbtwr.estimation.sensors import EncoderSpec, ImuSpec, SensorSpec
from sbtwr.host_c.sil import SilLoop
from sbtwr.results.metrics import metrics
from sbtwr.run import gains_for, run_scenario, sensing_for
from sbtwr.scenario import scenarios
from sbtwr.scenario.scenarios import ScenarioError
from sbtwr.sim.loop import ClosedLoop, Sensing, SimConfig, SimulationError

MEASURED = ("line_sensors", "circle_sensors", "figure8_sensors")


@pytest.mark.parametrize("kind", ["smc", "fbfn"])
@pytest.mark.parametrize("name", MEASURED)
def test_default_sensors_meet_the_targets(name, kind):
    """With the default sensors and the EKF: no fall, final true position error < 3 cm,
    max |alpha| < 0.2 rad; the estimation metrics are reported."""
    sc = scenarios.load(name)
    assert sc.sensors == SensorSpec() and sc.estimator == "ekf" and sc.duration == 40.0
    m = run_scenario(sc, kind).metrics
    assert m["status"] == "completed", m["message"]
    assert m["final_position_error_m"] < 0.03
    assert m["max_abs_alpha_rad"] < 0.2
    assert m["final_position_error_m"] < dict(sc.targets)["final_position_error_m"]
    assert m["estimation_rms_alpha_rad"] < 0.002
    assert m["estimation_max_abs_alpha_error_rad"] < 0.02
    assert m["estimation_rms_position_m"] < 0.005


@pytest.mark.parametrize("offset", [0.1, -0.1])
def test_a_wrong_initial_tilt_estimate_is_corrected_within_a_second(offset):
    sc = scenarios.load("line_sensors").with_changes(duration=3.0)
    xhat0 = sc.x0.copy()
    xhat0[3] += offset
    res = run_scenario(sc, xhat0=xhat0)
    alpha = res.est_names.index("alpha")
    assert res.est[0, alpha] - sc.x0[3] == pytest.approx(offset)  # it did start 0.1 rad wrong
    err = np.abs(res.xhat[:, 3] - res.x[:-1, 3])
    assert np.all(err[res.t[:-1] >= 1.0] < 0.01), err[res.t[:-1] >= 1.0].max()


def test_gyro_bias_is_estimated_within_20_percent_after_10_s():
    sc = scenarios.load("circle_sensors").with_changes(duration=10.0)
    res = run_scenario(sc)
    true = np.array(sc.sensors.imu.gyro_bias)
    est = np.array([res.est[-1, res.est_names.index(n)] for n in ("b_x", "b_y", "b_z")])
    assert res.theta_t[-1] == pytest.approx(10.0, abs=0.011)
    assert np.all(np.abs(est - true) < 0.2 * np.abs(true)), (est, true)


def _loops(sc, kind, sensing_, real="double", **run_kw):
    ctl = controllers.load(kind)
    th = controllers.initial_theta(ctl) if ctl.adaptive else None
    args = (sc.x0, sc.reference_samples(), sc.plant_schedule(),
            sc.controller_params.vector(), gains_for(sc, kind), th)
    a = ClosedLoop(ctl, sc.sim, sensing_).run(*args, **run_kw)
    b = SilLoop(kind, sc.sim, real=real, sensing=sensing_).run(*args, **run_kw)
    return a, b


@pytest.mark.tools("cc")  # the C controller and estimator in the loop, compiled
@pytest.mark.parametrize(("estimator", "kind", "delay", "substeps"), [
    ("ekf", "smc", 0.001, 1), ("cf", "smc", 0.0, 1), ("ideal", "smc", 0.002, 1),
    ("ekf", "fbfn", 0.0005, 2)])
def test_double_sil_equals_the_compiled_measured_loop(estimator, kind, delay, substeps):
    """C sensors + C estimator + C controller on the C plant, double, against the CasADi
    loop: the same run to round-off (dropouts, a delay that splits the period, substeps)."""
    spec = SensorSpec(delay=delay, imu=ImuSpec(dropout=0.05), encoders=EncoderSpec(dropout=0.05))
    sc = scenarios.load("circle").with_changes(
        duration=8.0, sensors=spec, estimator=estimator,
        sim=SimConfig(substeps=substeps))
    a, b = _loops(sc, kind, sensing_for(sc))
    assert a.status == b.status == "completed"
    assert np.max(np.abs(a.x - b.x)) < 1e-9
    assert np.max(np.abs(a.u - b.u)) < 1e-8
    assert np.max(np.abs(a.xhat - b.xhat)) < 1e-9
    np.testing.assert_array_equal(a.readings[:, 6:], b.readings[:, 6:])  # the counts
    if a.est is not None:
        assert np.max(np.abs(a.est - b.est)) < 1e-9


@pytest.mark.tools("cc")  # the C controller and estimator in the loop, compiled
def test_float_sil_meets_the_targets():
    sc = scenarios.load("line_sensors")
    _, b = _loops(sc, "smc", sensing_for(sc), real="float")
    m = metrics(b, sc.sim.dt)
    assert m["status"] == "completed"
    assert m["final_position_error_m"] < 0.03 and m["max_abs_alpha_rad"] < 0.2


def test_readings_are_the_sensor_models_plus_the_drawn_errors():
    """The loop's gyro and accelerometer readings are the generated sensors at the true state
    (under the torque in effect before t_k) plus the run's errors; the encoders read
    floor((phi - alpha) counts_per_rev / 2 pi) with the wheel angles' increments consistent
    with the rolling of the axle midpoint."""
    spec = SensorSpec(delay=0.0)
    sc = scenarios.load("circle").with_changes(duration=2.0, sensors=spec, estimator="ideal")
    res = run_scenario(sc).sim
    errs = sensing.draw_errors(spec, res.u.shape[0], sc.sim.dt)
    dyn, sens = artifacts.function("dynamics"), artifacts.function("sensors")
    p = sc.plant.vector()
    for k in (1, 500, 1999):
        x = res.x[k]
        xdot = np.asarray(dyn(x, res.u[k - 1], p)).ravel()
        gyro, accel, _ = sens(x, xdot, p, spec.imu.mounting, np.zeros(2))
        np.testing.assert_allclose(res.readings[k, 0:3],
                                   np.asarray(gyro).ravel() + errs.gyro[k], atol=1e-12)
        np.testing.assert_allclose(res.readings[k, 3:6],
                                   np.asarray(accel).ravel() + errs.accel[k], atol=1e-12)
    counts = res.readings[:, 6:8]
    assert np.array_equal(counts, np.round(counts))
    q, R = 2 * math.pi / spec.encoders.counts_per_rev, p[3]
    # signed path length of the axle midpoint (no lateral slip: steps along the heading)
    # = R (mean wheel angle relative to the body + alpha)
    th = 0.5 * (res.x[1:, 2] + res.x[:-1, 2])
    steps = np.diff(res.x[:, 0]) * np.cos(th) + np.diff(res.x[:, 1]) * np.sin(th)
    path = np.concatenate([[0.0], np.cumsum(steps)])[:-1]
    rolled = R * (counts.mean(axis=1) * q + res.x[:-1, 3])
    rolled -= rolled[0]
    assert np.max(np.abs(rolled - path)) < 2 * R * q


def test_the_torque_is_applied_after_the_delay():
    """With a delay of one period the torque applied over period k is the one computed at
    k - 1 (zero first); without delay it is the one computed at k."""
    sc = scenarios.load("line").with_changes(duration=0.5)
    tau = {}
    for delay in (0.0, 0.001):
        s = sc.with_changes(sensors=SensorSpec(delay=delay), estimator="ideal")
        res = run_scenario(s).sim
        names = list(res.diag_names)
        c_theta, c_y = res.diag[:, names.index("C_theta")], res.diag[:, names.index("C_y")]
        tau[delay] = (res.u, np.clip(np.column_stack([(c_theta + c_y) / 2,
                                                      (c_theta - c_y) / 2]), -50, 50))
    u0, computed0 = tau[0.0]
    np.testing.assert_allclose(u0, computed0, atol=1e-12)
    u1, computed1 = tau[0.001]
    np.testing.assert_array_equal(u1[0], [0.0, 0.0])
    np.testing.assert_allclose(u1[1:], computed1[:-1], atol=1e-12)


def test_sensor_errors_have_the_stated_statistics():
    dt, n = 1e-3, 200_000
    spec = SensorSpec(seed=7, imu=ImuSpec(gyro_bias_walk=1e-3, dropout=0.1),
                      encoders=EncoderSpec(dropout=0.2))
    e = sensing.draw_errors(spec, n, dt)
    sd_g, sd_a = spec.imu.gyro_noise / math.sqrt(dt), spec.imu.accel_noise / math.sqrt(dt)
    white = np.diff(e.accel, axis=0)  # no walk on the accelerometer: differences of white
    assert np.std(white[:, 0]) == pytest.approx(math.sqrt(2) * sd_a, rel=0.02)
    assert np.mean(e.accel, axis=0) == pytest.approx(spec.imu.accel_bias,
                                                      abs=5 * sd_a / math.sqrt(n))
    drift = e.gyro[-1000:].mean(axis=0) - e.gyro[:1000].mean(axis=0)
    assert np.all(np.abs(drift) < 6 * spec.imu.gyro_bias_walk * math.sqrt(n * dt))
    assert np.std(e.gyro[:1000, 0]) == pytest.approx(sd_g, rel=0.1)
    assert e.imu_valid.mean() == pytest.approx(0.9, abs=0.005)
    assert e.enc_valid.mean() == pytest.approx(0.8, abs=0.005)
    again = sensing.draw_errors(spec, n, dt)
    assert np.array_equal(again.rows(), e.rows())  # the seed decides everything
    assert not np.array_equal(sensing.draw_errors(SensorSpec(seed=8), 100, dt).gyro,
                              sensing.draw_errors(SensorSpec(seed=7), 100, dt).gyro)


ISSUE_SECTION = """
[sensors]
delay = 0.001
seed = 1
imu = { mount = [0.0, 0.0, 0.10], gyro_noise = 8.7e-5, gyro_bias = [0.01, -0.005, 0.008], accel_noise = 3.9e-3, accel_bias = [0.05, -0.03, 0.02] }
encoders = { counts_per_rev = 2048 }
[estimator]
kind = "ekf"
"""  # noqa: E501 (the issue's section, verbatim)


def test_the_issue_section_runs_from_the_command_line(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('duration = 2.0\n[reference]\nshape = "circle"\nradius = 2.0\nspeed = 0.5\n'
                 + ISSUE_SECTION)
    sc = scenarios.load(f)
    assert sc.sensors == SensorSpec() and sc.estimator == "ekf"
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "sbtwr", "simulate", "--scenario", str(f),
                           "--out", str(out), "--no-plots"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "completed" and m["estimator"] == "ekf"
    for key in ("estimation_rms_alpha_rad", "estimation_max_abs_alpha_error_rad",
                "estimation_rms_position_m"):
        assert m[key] >= 0.0
    data = np.load(out / "timeseries.npz")
    assert data["xhat"].shape == (2000, 7) and data["est"].shape[1] == len(data["est_names"])


def test_without_sensors_the_controller_sees_the_true_state():
    sc = scenarios.load("line")
    assert sc.sensors is None and sc.estimator == "ideal"
    res = run_scenario(sc.with_changes(duration=1.0))
    assert res.xhat is None and not res.measured
    assert "estimation_rms_alpha_rad" not in res.metrics


@pytest.mark.parametrize(("body", "needle"), [
    ("[sensors]\ndelay = -1.0\n", "sensors.delay = -1.0: must be a number >= 0 [s]"),
    ("[sensors]\ndelay = 0.0005\n", "sensors.delay = 0.0005: must be a multiple of the plant"),
    ("[sensors]\nnoise = 1\n", "sensors.noise = 1: unknown key; known keys of [sensors]: "
     "delay, seed, imu, encoders"),
    ("[sensors]\nseed = 1.5\n", "sensors.seed = 1.5: must be an integer >= 0"),
    ("[sensors]\nimu = { mount = [0, 0] }\n", "sensors.imu.mount = [0, 0]: must be a list of 3"),
    ("[sensors]\nimu = { gyro_noise = -1 }\n",
     "sensors.imu.gyro_noise = -1: must be a number >= 0 [rad/s/sqrt(Hz)]"),
    ("[sensors]\nimu = { gyro_bias = 'x' }\n", "sensors.imu.gyro_bias = 'x': must be a finite "
     "number or a list of 3 finite numbers [rad/s]"),
    ("[sensors]\nimu = { accel_bias = [1, 'x', 2] }\n", "sensors.imu.accel_bias[1] = 'x'"),
    ("[sensors]\nimu = { dropout = 1.0 }\n", "sensors.imu.dropout = 1.0: must be a number >= 0 "
     "and < 1"),
    ("[sensors]\nencoders = { counts_per_rev = 0 }\n",
     "sensors.encoders.counts_per_rev = 0: must be an integer >= 1"),
    ("[sensors]\n[estimator]\nkind = 'kalman'\n", "estimator.kind = 'kalman': must be 'ekf', "
     "'cf' or 'ideal'"),
    ("[estimator]\nkind = 'ekf'\n", "estimator.kind = 'ekf': an estimator needs a [sensors]"),
    ("[targets]\nestimation_rms_alpha_rad = 0.01\n",
     "targets.estimation_rms_alpha_rad = 0.01: a metric of the estimate: needs a [sensors]"),
])
def test_bad_sensor_sections_are_named(tmp_path, body, needle):
    f = tmp_path / "bad.toml"
    f.write_text('duration = 1.0\n[reference]\nshape = "line"\nspeed = 0.5\n' + body)
    with pytest.raises(ScenarioError) as err:
        scenarios.load(f)
    msg = str(err.value)
    assert needle in msg and str(f) in msg and "\n" not in msg


def test_scalar_bias_means_every_axis_and_estimator_ideal_is_allowed(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('duration = 1.0\n[reference]\nshape = "line"\nspeed = 0.5\n'
                 '[sensors]\nimu = { gyro_bias = 0.01, accel_bias = 0.0 }\n'
                 '[estimator]\nkind = "ideal"\n')
    sc = scenarios.load(f)
    assert sc.sensors.imu.gyro_bias == (0.01, 0.01, 0.01) and sc.estimator == "ideal"


def test_loop_refuses_a_delay_that_is_not_whole_plant_steps():
    with pytest.raises(SimulationError, match="multiple of the plant step"):
        ClosedLoop(controllers.load("smc"), SimConfig(), Sensing(SensorSpec(delay=0.0004)))
    with pytest.raises(SimulationError, match="estimator = 'kalman'"):
        Sensing(SensorSpec(), "kalman")

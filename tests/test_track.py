"""The track width from the gyro (derive/estimation/track.py, runtime/estimation/track.py)."""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr import load_scenario, run_scenario
from sbtwr.core import artifacts
from sbtwr.estimation import track


def _synthetic(b: float, ratio: float, bias: float, n: int, dt: float, cpr: int,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Readings of a robot turning and driving (rolling constraint, gyro model), quantised."""
    t = np.arange(n) * dt
    R = 0.04
    e = (ratio - 1) / (ratio + 1)
    v, om = 0.3 + 0.1 * np.sin(0.3 * t), 0.8 * np.sin(0.5 * t)
    phi_r = np.cumsum((v + b * om) / (R * (1 + e))) * dt
    phi_l = np.cumsum((v - b * om) / (R * (1 - e))) * dt
    count = 2 * np.pi / cpr
    readings = np.zeros((n, 8))
    readings[:, 2] = om + bias + rng.normal(0, 8.7e-5 / np.sqrt(dt), n)
    readings[:, 6], readings[:, 7] = np.floor(phi_r / count), np.floor(phi_l / count)
    return readings, np.zeros((n, 7))


def test_synthetic_turns_give_b_and_the_ratio() -> None:
    p = np.array([r["value"] for r in artifacts.load_json("parameters.json")["parameters"]])
    p[3], p[9] = 0.04, 0.1
    readings, xhat = _synthetic(0.101, 1.005, 0.008, 60_000, 1e-3, 1920,
                                np.random.default_rng(0))
    est = track.estimate(readings, xhat, 1e-3, 1920, p)
    assert est.b[-1] == pytest.approx(0.101, rel=2e-3)
    assert est.ratio[-1] == pytest.approx(1.005, rel=5e-4)
    assert est.bias[-1] == pytest.approx(0.008, abs=1e-3)
    assert abs(est.b[-1] - 0.101) < 4 * est.sigma_b[-1] + 1e-5
    assert est.sigma_b[-1] < est.sigma_b[0] / 10
    assert est.converged(0.101, 2e-3) is not None


@pytest.mark.tools("cc")  # the compiled loop (CasADi's VM takes minutes for this run)
def test_gyro_sees_b_of_a_simulated_hobby_robot() -> None:
    R = 0.04
    sc = load_scenario("hobby_figure8_sensors", {
        "duration": 30.0, "plant.half_track": 0.101,
        "plant.wheels": {"right": R * 1.0025, "left": R * 0.9975}})
    res = run_scenario(sc)
    assert res.sim.status == "completed"
    p = sc.controller_params.vector()
    est = track.estimate(res.sim.readings, res.sim.xhat, sc.sim.dt,
                         sc.sensors.encoders.counts_per_rev, p)
    assert est.b[-1] == pytest.approx(0.101, rel=4e-3)
    assert est.ratio[-1] == pytest.approx(1.0025 / 0.9975, rel=2e-3)


@pytest.mark.tools("cc")  # the compiled loop (CasADi's VM takes minutes for this run)
def test_track_stage_online_feeds_the_odometry() -> None:
    """[estimator] track = true: the filter runs inside the loop and the EKF's odometry uses
    its half-track and ratio as the run goes; on wheels 0.5 % apart and b 1 % off the robot
    then tracks (without it the odometry's heading drifts: decimetres off)."""
    R, b = 0.04, 0.101
    ch = {"duration": 30.0, "plant.half_track": b,
          "plant.wheels": {"right": R * 1.0025, "left": R * 0.9975}}
    off = run_scenario(load_scenario("hobby_figure8_sensors", ch))
    on = run_scenario(load_scenario("hobby_figure8_sensors", {**ch, "estimator.track": True}))
    assert off.sim.track is None and on.sim.status == "completed"
    states = artifacts.load_json("track.json")["states"]
    tk = on.sim.track
    assert tk.shape[0] == on.sim.theta_t.size
    assert tk[0, states.index("b")] == pytest.approx(0.1)  # starts at the odometry's b
    assert tk[-1, states.index("b")] == pytest.approx(b, rel=2e-3)
    e = tk[-1, states.index("e")]
    assert (1 + e) / (1 - e) == pytest.approx(1.0025 / 0.9975, rel=5e-4)
    assert on.metrics["rms_position_error_m"] < off.metrics["rms_position_error_m"] / 3


def test_track_stage_needs_an_estimator_and_the_host() -> None:
    from sbtwr.core.errors import InputError
    from sbtwr.sim.config import Sensing, SimulationError

    with pytest.raises(InputError, match=r"estimator\.track"):
        load_scenario("circle", {"estimator.track": True})
    sc = load_scenario("circle_sensors")
    with pytest.raises(SimulationError, match="track"):
        Sensing(sc.sensors, "ideal", track=True)
    # the firmware loops (backend sil, pil) have no track stage: refused, not ignored
    with pytest.raises(InputError, match=r"estimator\.track.*backend = 'sil'"):
        run_scenario(load_scenario("hobby_circle_sensors", {"estimator.track": True,
                                                            "duration": 0.1}), backend="sil")


@pytest.mark.tools("cc")  # the compiled loop and the C SIL loop
@pytest.mark.parametrize(("real", "duration"), [("double", 6.0), ("float", 15.0)])
def test_sil_track_stage_equals_the_compiled_loop(real, duration) -> None:
    """[estimator] track = true in host_c's SIL loop: the generated C track filter
    (sbtwr_track.c) as the stage csrc/sil_track.c, before the C EKF, equals the compiled
    loop's CasADi stage; the plant's b 1 % over the odometry's (the C plant's wheels are
    equal), with IMU and encoder dropouts so that some windows are missed (a window is 50
    samples of each). Double, 6 s: the same encoder counts, the filter's state to round-off
    (on longer runs the loops' round-off flips a count now and then, a step of 0.003 rad in a
    window). Float, 15 s: b within half the filter's own standard deviation of the compiled
    loop's, both within 0.3 % of the plant's."""
    from sbtwr.control import controllers
    from sbtwr.host_c.sil import SilLoop
    from sbtwr.run import gains_for, sensing_for
    from sbtwr.sim.loop import ClosedLoop

    sc = load_scenario("hobby_figure8_sensors", {
        "duration": duration, "estimator.track": True, "plant.scale": {"b": 1.01},
        "sensors.imu.dropout": 0.001, "sensors.encoders.dropout": 0.001})
    ctl = controllers.load("smc")
    sensing = sensing_for(sc)
    assert sensing is not None and sensing.track
    args = (sc.x0, sc.reference_samples(), sc.plant_schedule(), sc.controller_params.vector(),
            gains_for(sc, "smc"), None)
    a = ClosedLoop(ctl, sc.sim, sensing).run(*args, drive=sc.drive)
    b = SilLoop("smc", sc.sim, real=real, sensing=sensing).run(*args, drive=sc.drive)
    assert a.status == b.status == "completed"
    assert a.track is not None and b.track is not None and a.track.shape == b.track.shape
    i_b = artifacts.load_json("track.json")["states"].index("b")
    n_est = len(artifacts.load_json("track.json")["est"])
    assert a.track[0, i_b] == pytest.approx(0.1)  # the odometry's b
    if real == "double":
        np.testing.assert_array_equal(a.readings[:, 6:8], b.readings[:, 6:8])  # the counts
        assert np.max(np.abs(a.track[:, :n_est] - b.track[:, :n_est])) < 1e-12
        assert np.max(np.abs(a.track[:, n_est:] - b.track[:, n_est:])) < 1e-9
        assert np.max(np.abs(a.x - b.x)) < 1e-9
        assert np.max(np.abs(a.xhat - b.xhat)) < 1e-9
        assert a.track[-1, i_b] > 0.1005  # on its way to 0.101
    else:  # 0.19 % its standard deviation here; measured 0.043 % apart, 0.12 % off
        assert b.track[-1, i_b] == pytest.approx(a.track[-1, i_b], rel=1e-3)
        assert a.track[-1, i_b] == pytest.approx(0.101, rel=3e-3)
        assert b.track[-1, i_b] == pytest.approx(0.101, rel=3e-3)

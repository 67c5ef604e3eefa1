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


def test_track_stage_needs_an_estimator_and_the_compiled_loop() -> None:
    from sbtwr.core.errors import InputError
    from sbtwr.host_c.sil import SilLoop
    from sbtwr.sim.config import Sensing, SimulationError

    with pytest.raises(InputError, match=r"estimator\.track"):
        load_scenario("circle", {"estimator.track": True})
    sc = load_scenario("circle_sensors")
    with pytest.raises(SimulationError, match="track"):
        Sensing(sc.sensors, "ideal", track=True)
    with pytest.raises(SimulationError, match="SIL loop has no track stage"):
        SilLoop("smc", sensing=Sensing(sc.sensors, "ekf", track=True))

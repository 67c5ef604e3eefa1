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

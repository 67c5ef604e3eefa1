"""The plant with unequal wheels (derive/model/wheels.py, [plant] wheels and half_track)."""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr import load_scenario, run_scenario
from sbtwr.core import artifacts, layout
from sbtwr.core.errors import InputError


def _points(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, ...]]:
    p0 = np.array([r["value"] for r in artifacts.load_json("parameters.json")["parameters"]])
    names = layout.parameters()
    out = []
    for _ in range(n):
        x = rng.uniform(-1, 1, len(layout.state()))
        u = rng.uniform(-20, 20, len(layout.inputs()))
        p = p0 * rng.uniform(0.5, 1.5, p0.size)
        p[names.index("rotor_inertia")] = rng.uniform(0, 1e-4)
        p[names.index("gear_ratio")] = rng.uniform(1, 60)
        out.append((x, u, p))
    return out


def test_equal_wheels_are_the_model_at_random_points() -> None:
    dyn, dyn_w = artifacts.function("dynamics"), artifacts.function("dynamics_wheels")
    rates, rates_w = artifacts.function("spin_rates"), artifacts.function("spin_rates_wheels")
    i_r = layout.parameters().index("R")
    for x, u, p in _points(np.random.default_rng(1), 200):
        w = [p[i_r], p[i_r]]
        np.testing.assert_allclose(np.asarray(dyn_w(x, u, p, w)).ravel(),
                                   np.asarray(dyn(x, u, p)).ravel(), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(np.asarray(rates_w(x, p, w)).ravel(),
                                   np.asarray(rates(x, p)).ravel(), rtol=1e-12)


def test_unequal_wheels_roll_on_their_own_radii() -> None:
    rates_w = artifacts.function("spin_rates_wheels")
    (x, _, p), = _points(np.random.default_rng(2), 1)
    xs, ps = layout.state(), layout.parameters()
    v, om, b = x[xs.index("v")], x[xs.index("omega")], p[ps.index("b")]
    w = np.array([0.0401, 0.0399])
    phidot = np.asarray(rates_w(x, p, w)).ravel()
    np.testing.assert_allclose(phidot, [(v + b * om) / w[0], (v - b * om) / w[1]], rtol=1e-12)


SENSORS = {"delay": 0.001, "seed": 1, "encoders": {"counts_per_rev": 1920},
           "imu": {"mount": [0.0, 0.0, 0.05]}}


def _straight(wheels: dict | None, **plant: object) -> object:
    doc = {"base": "hobby_line", "duration": 4.0, "plant": dict(plant), "sensors": SENSORS,
           "estimator": {"kind": "ekf"}}
    if wheels is not None:
        doc["plant"]["wheels"] = wheels
    return load_scenario(doc)


def test_equal_wheels_given_run_as_the_parameters() -> None:
    base = load_scenario("hobby_line")
    R = base.plant["R"]
    sc = _straight({"right": R, "left": R})
    assert sc.wheels is None and not sc.sim.wheels
    np.testing.assert_array_equal(sc.plant.vector(), base.plant.vector())


@pytest.mark.tools("cc")  # the compiled loop (CasADi's VM takes minutes for these runs)
def test_a_larger_right_wheel_turns_the_robot_left() -> None:
    # The controller follows the line on its odometry's nominal R; the truth turns towards the
    # smaller wheel, by (R_right - R_left) / (2 b) per radian of wheel rotation.
    base = load_scenario("hobby_line")
    R, b = base.plant["R"], base.plant["b"]
    i_th = layout.state().index("theta")
    drift = []
    for d in (+0.005, -0.005):
        sc = _straight({"right": R * (1 + d), "left": R * (1 - d)})
        assert sc.sim.wheels and sc.wheels == (R * (1 + d), R * (1 - d))
        assert sc.plant["R"] == pytest.approx(R)
        res = run_scenario(sc)
        assert res.sim.status == "completed"
        drift.append(res.sim.x[-1, i_th] - res.sim.xhat[-1, i_th])
        travelled = np.sum(np.hypot(*np.diff(res.sim.x[:, :2], axis=0).T))
        expected = 2 * d * R * (travelled / R) / (2 * b)
        assert drift[-1] == pytest.approx(expected, rel=0.1)
    assert drift[0] > 1e-3 and drift[1] < -1e-3


def test_half_track_overrides_b_after_scale() -> None:
    sc = _straight(None, half_track=0.101, scale={"b": 2.0})
    assert sc.plant["b"] == 0.101


@pytest.mark.parametrize(("plant", "text"), [
    ({"wheels": {"right": -0.04, "left": 0.04}}, "plant.wheels.right"),
    ({"wheels": {"right": 0.04}}, "plant.wheels.left"),
    ({"half_track": 0.0}, "plant.half_track"),
])
def test_bad_wheels_are_refused(plant: dict, text: str) -> None:
    with pytest.raises(InputError, match=text):
        load_scenario({"base": "hobby_line", "plant": plant})

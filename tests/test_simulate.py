"""The closed-loop simulator: the tracking targets, falls, non-finite states, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.core import layout
from sbtwr.results.metrics import metrics, position_error
from sbtwr.robot import params
from sbtwr.run import run_scenario
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop, SimConfig, SimulationError


@pytest.fixture(scope="module")
def ctl():
    return controllers.load("smc")


@pytest.mark.parametrize("name", ["line", "circle", "figure8"])
def test_tracking_targets(name):
    """From 0.3 m lateral and 0.2 rad heading off, a 40 s run ends within 2 cm, |alpha| < 0.2."""
    sc = scenarios.load(name)
    assert sc.duration == 40.0
    ref0 = sc.reference.sample(0.0)
    lateral = -np.sin(ref0[2]) * (sc.x0[0] - ref0[0]) + np.cos(ref0[2]) * (sc.x0[1] - ref0[1])
    assert lateral == pytest.approx(-0.3) and sc.x0[2] - ref0[2] == pytest.approx(-0.2)
    res = run_scenario(sc)
    m = metrics(res.sim, sc.sim.dt)
    assert m == {k: res.metrics[k] for k in m}
    assert m["status"] == "completed", m["message"]
    assert m["final_position_error_m"] < 0.02
    assert m["max_abs_alpha_rad"] < 0.2
    targets = dict(sc.targets)
    assert m["final_position_error_m"] < targets["final_position_error_m"]
    assert res.verdict == "met" and res.passed
    assert all(t["met"] and t["value"] == m[k] for k, t in res.targets.items())


def test_figure8_paper_gains_reported_not_hidden():
    """The figure-eight needs tuned gains; with the paper's it misses the 2 cm target (the
    scenario file says so and `make demo` reports both)."""
    sc = scenarios.load("figure8")
    assert dict(sc.gains) == {"k1": 1.0, "k2": 1.0}
    res = run_scenario(sc, ":gains=paper")
    m = res.metrics
    assert m["status"] == "completed" and m["final_position_error_m"] > 0.02
    assert res.verdict == "missed: final_position_error_m" and not res.passed
    assert res.targets["final_position_error_m"] == {
        "limit": 0.02, "value": m["final_position_error_m"], "met": False}
    assert (res.gain_set, res.variant) == ("paper", "smc:gains=paper")


def test_compiled_loop_equals_casadi_vm(ctl):
    sc = scenarios.load("circle").with_changes(duration=1.5)
    p = sc.plant.vector()
    ref = sc.reference_samples()
    g = ctl.gains()
    a = ClosedLoop(ctl, SimConfig()).run(sc.x0, ref, p, p, g)
    b = ClosedLoop(ctl, SimConfig(compiled=False)).run(sc.x0, ref, p, p, g)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.u, b.u, rtol=1e-12, atol=1e-12)


def test_substeps_converge(ctl):
    sc = scenarios.load("circle").with_changes(duration=5.0)
    p, ref, g = sc.plant.vector(), sc.reference_samples(), ctl.gains()
    one = ClosedLoop(ctl, SimConfig(substeps=1)).run(sc.x0, ref, p, p, g)
    four = ClosedLoop(ctl, SimConfig(substeps=4)).run(sc.x0, ref, p, p, g)
    assert np.max(np.abs(one.x - four.x)) < 1e-6  # RK4 at 1 ms is already converged


def test_stops_cleanly_on_a_fall(ctl):
    sc = scenarios.load("line").with_changes(duration=5.0)
    p = sc.plant.vector()
    x0 = np.array([0, 0, 0, 0.6, 1.0, 0, 0])
    res = ClosedLoop(ctl, SimConfig(torque_limit=1.0)).run(x0, sc.reference_samples(), p, p,
                                                           ctl.gains())
    assert res.status == "fell" and res.fell
    assert "fell" in res.message and "t = " in res.message
    assert res.t[-1] < 5.0 and np.all(np.isfinite(res.x))
    assert abs(res.x[-1, 3]) < 1.0  # the last kept state is the last one standing
    assert len(res.t) == len(res.x) == len(res.u) + 1 == len(res.ref)


def test_stops_cleanly_on_a_non_finite_state(ctl):
    sc = scenarios.load("line").with_changes(duration=2.0)
    p = sc.plant.vector()
    x0 = np.array([0, 0, 0, 0, 0, 1e200, 1e200])  # v^2 overflows in the first step
    res = ClosedLoop(ctl, SimConfig()).run(x0, sc.reference_samples(), p, p, ctl.gains())
    assert res.status == "non-finite" and "non-finite" in res.message
    assert res.x.shape == (1, 7) and np.all(np.isfinite(res.x))


def test_payload_changes_mid_run(ctl):
    """A per-period plant schedule is honoured: a heavier body from t = 1 s changes the run."""
    sc = scenarios.load("circle").with_changes(duration=2.0)
    p = sc.plant.vector()
    ref, g = sc.reference_samples(), ctl.gains()
    sched = np.tile(p, (len(ref) - 1, 1))
    sched[1000:, 7] *= 1.3
    loop = ClosedLoop(ctl, SimConfig())
    a, b = loop.run(sc.x0, ref, p, p, g), loop.run(sc.x0, ref, sched, p, g)
    np.testing.assert_array_equal(a.x[:1001], b.x[:1001])
    assert np.max(np.abs(a.x[1001:] - b.x[1001:])) > 1e-6


@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"x0": np.zeros(6)}, "x0 must have 7 entries"),
        ({"x0": np.array([0, 0, 0, np.nan, 0, 0, 0])}, "x0 has a non-finite entry nan"),
        ({"p_ctrl": np.ones(10)}, rf"p_ctrl must have shape \({len(layout.parameters())},\)"),
        ({"ref": np.zeros((1, 7))}, "ref must have shape"),
    ],
)
def test_bad_input_is_named(ctl, kw, needle):
    p = params.table_i().vector()
    args = {"x0": np.zeros(7), "ref": np.zeros((10, 7)), "p_plant": p, "p_ctrl": p,
            "gains": ctl.gains()}
    args.update(kw)
    with pytest.raises(SimulationError, match=needle):
        ClosedLoop(ctl, SimConfig()).run(**args)


def test_bad_settings_are_named(ctl):
    with pytest.raises(SimulationError, match=r"dt = -0\.001: must be a number from 0.0001"):
        ClosedLoop(ctl, SimConfig(dt=-1e-3))
    with pytest.raises(SimulationError, match=r"substeps = 0: must be an integer from 1 to 1000"):
        ClosedLoop(ctl, SimConfig(substeps=0))


def test_the_adaptive_update_period_is_the_control_period():
    """fbfn's dt gain is set from the simulation's dt; a gain vector that disagrees is
    refused rather than silently run with update laws discretised at the wrong period."""
    fb = controllers.load("fbfn")
    sc = scenarios.load("circle", {"duration": 0.1, "simulation.dt": 0.002})
    res = run_scenario(sc, "fbfn")
    assert res.gains["dt"] == 0.002
    p = sc.plant.vector()
    with pytest.raises(SimulationError, match=r"gains: dt = 0.001: fbfn's update laws are "
                                              r"discretised at the control period"):
        ClosedLoop(fb, sc.sim).run(sc.x0, sc.reference_samples(), p, p, fb.gains(),
                                   controllers.initial_theta(fb))


def test_position_error_metric():
    sc = scenarios.load("line").with_changes(duration=0.01)
    res = run_scenario(sc)
    assert position_error(res.sim)[0] == pytest.approx(0.3)

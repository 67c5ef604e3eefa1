"""Software-in-the-loop: the generated C controller on the generated C plant (runtime/sil.py)
against the CasADi closed loop (runtime/simulate.py)."""

from __future__ import annotations

import c_support
import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.host_c.sil import SilLoop
from sbtwr.results.metrics import metrics
from sbtwr.run import gains_for, run_scenario
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop, SimConfig, SimulationError

pytestmark = pytest.mark.tools("cc")  # the C controller and plant, compiled on the host


@pytest.fixture(scope="module", autouse=True)
def _generated_c():
    c_support.cdir()


def _sil(sc, real, kind=None, **run_kw):
    name = kind or sc.controller_kind
    ctl = controllers.load(name)
    theta0 = controllers.initial_theta(ctl) if ctl.adaptive else None
    return SilLoop(name, sc.sim, real=real).run(
        sc.x0, sc.reference_samples(), sc.plant_schedule(), sc.controller_params.vector(),
        gains_for(sc, kind), theta0, **run_kw)


@pytest.mark.parametrize("name", ["line", "circle"])
def test_double_sil_matches_the_casadi_run_to_1e9(name):
    sc = scenarios.load(name)
    assert sc.duration == 40.0
    a, b = run_scenario(sc), _sil(sc, "double")
    assert a.status == b.status == "completed"
    assert a.x.shape == b.x.shape
    assert np.max(np.abs(a.x - b.x)) < 1e-9
    assert np.max(np.abs(a.u - b.u)) < 1e-9
    assert b.diag_names == a.diag_names


@pytest.mark.parametrize("name", ["line", "circle"])
def test_float_sil_meets_the_tracking_targets(name):
    sc = scenarios.load(name)
    res = _sil(sc, "float")
    m = metrics(res, sc.sim.dt)
    assert m["status"] == "completed", m["message"]
    assert m["final_position_error_m"] < 0.02
    assert m["max_abs_alpha_rad"] < 0.2


def test_adaptive_sil_matches_casadi_with_theta():
    sc = scenarios.load("circle").with_changes(duration=5.0)
    a = run_scenario(sc, "fbfn")
    b = _sil(sc, "double", kind="fbfn")
    assert a.status == b.status == "completed"
    assert np.max(np.abs(a.x - b.x)) < 1e-9
    assert a.theta.shape == b.theta.shape
    assert np.max(np.abs(a.theta - b.theta)) < 1e-9


def test_sil_honours_friction_substeps_and_schedules():
    """Friction, 2 RK4 substeps, a plant and a controller-model schedule: still CasADi's run."""
    sc = scenarios.load("circle").with_changes(duration=3.0)
    cfg = SimConfig(substeps=2, friction=0.3, torque_limit=30.0)
    ctl = controllers.load("smc")
    n = sc.steps
    pp = np.tile(sc.plant.vector(), (n, 1))
    pp[n // 2:, 7] *= 1.3
    pc = np.tile(sc.controller_params.vector(), (n, 1))
    pc[n // 3:, 7] *= 1.2
    args = (sc.x0, sc.reference_samples(), pp, pc, ctl.gains())
    a = ClosedLoop(ctl, cfg).run(*args)
    b = SilLoop("smc", cfg, real="double").run(*args)
    assert a.status == b.status == "completed"
    assert np.max(np.abs(a.x - b.x)) < 1e-9


@pytest.mark.parametrize(("x0", "cfg", "status"), [
    (np.array([0, 0, 0, 0.6, 1.0, 0, 0]), SimConfig(torque_limit=1.0), "fell"),
    (np.array([0, 0, 0, 0, 0, 1e200, 1e200]), SimConfig(), "non-finite"),
])
def test_sil_stops_like_the_casadi_loop(x0, cfg, status):
    sc = scenarios.load("line").with_changes(duration=5.0)
    ctl = controllers.load("smc")
    p = sc.plant.vector()
    a = ClosedLoop(ctl, cfg).run(x0, sc.reference_samples(), p, p, ctl.gains())
    b = SilLoop("smc", cfg, real="double").run(x0, sc.reference_samples(), p, p,
                                                      ctl.gains())
    assert a.status == b.status == status
    assert a.x.shape == b.x.shape and len(b.t) == len(b.u) + 1
    assert np.max(np.abs(a.x - b.x)) < 1e-9
    assert b.message.split(" at ")[0] == a.message.split(" at ")[0]


def test_sil_rejects_what_the_c_init_refuses():
    sc = scenarios.load("line").with_changes(duration=1.0)
    ctl = controllers.load("smc")
    g = ctl.gains()
    g[ctl.gain_names.index("tau_max")] = -1.0
    p = sc.plant.vector()
    loop = SilLoop("smc", sc.sim)
    with pytest.raises(SimulationError, match="SBTWR_ERR_GAIN"):
        loop.run(sc.x0, sc.reference_samples(), p, p, g)
    with pytest.raises(SimulationError, match="theta0"):
        SilLoop("fbfn", sc.sim).run(sc.x0, sc.reference_samples(), p, p,
                                                controllers.load("fbfn").gains())

"""The kinematic law at the edges of (15): driving backwards and e3 = +-pi, measured.

The paper's (15), as sbtwr implemented it before the periodic law (``paper_kinematic_steps``),
is built here into a sliding-mode controller of its own (no generated file holds it) and
driven in the same closed loop as the generated controllers, so the audit's statements about
it (generated/model_check.md, "What (15) does with v_r < 0 and at e3 = +-pi") are measured.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.derive.codegen.casadi_backend import build_function
from sbtwr.derive.control.kinematic import derive_kinematic
from sbtwr.derive.control.laws import controller_program, paper_kinematic_steps
from sbtwr.derive.control.sliding import derive_sliding
from sbtwr.host_c import controllers as cctl
from sbtwr.results.metrics import heading_error, metrics, position_error
from sbtwr.run import run_scenario
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop

# The state of bench/step_cost.py; the reference's heading is set to put e3 near +-pi.
X_BENCH = np.array([0.0, -0.3, -0.2, 0.02, 0.1, 0.3, 0.05])
REF_BENCH = np.array([0.1, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def paper_smc(model) -> controllers.Controller:
    """The sliding-mode controller with (15) (regularised as before) for its kinematic law."""
    kin = derive_kinematic()
    prog = controller_program(model, kin, derive_sliding(model),
                              kinematic=paper_kinematic_steps(kin), name="smc_eq15")
    return dataclasses.replace(controllers.load("smc"), name="smc_eq15",
                               function=build_function(prog))


def _run(ctl: controllers.Controller, sc: scenarios.Scenario, ref: np.ndarray | None = None):
    ref = sc.reference_samples() if ref is None else ref
    return ClosedLoop(ctl, sc.sim).run(sc.x0, ref, sc.plant_schedule(),
                                       sc.controller_params.vector(), ctl.gains())


def test_paper_law_turns_round_on_the_backwards_line(paper_smc):
    """Issue #12's failure, measured: with (15) the backwards line ends pi/k3 = 4.19 m off with
    a heading error of pi (the spurious equilibrium ebar3 = 0 at e3 = pi); the periodic law
    ends on the line."""
    sc = scenarios.load("line_backwards")
    res = _run(paper_smc, sc)
    m = metrics(res, sc.sim.dt)
    assert m["status"] == "completed"
    k3 = dict(zip(paper_smc.gain_names, paper_smc.gains(), strict=True))["k3"]
    assert m["final_position_error_m"] == pytest.approx(np.pi / k3, rel=0.02)
    assert m["final_heading_error_rad"] == pytest.approx(np.pi, abs=0.02)
    e2 = res.diag[:, list(res.diag_names).index("e2")]
    assert abs(e2[-1]) == pytest.approx(np.pi / k3, rel=0.02)
    new = metrics(run_scenario(sc), sc.sim.dt)
    assert new["final_position_error_m"] < 0.02 and new["final_heading_error_rad"] < 0.01


def _torques_across_pi(ctl: controllers.Controller, delta: float) -> tuple[np.ndarray, ...]:
    g = ctl.gains({"tau_max": 1e6})  # the raw torques, not the saturation
    p = scenarios.load("line").plant.vector()
    out = []
    for side in (1.0, -1.0):
        ref = REF_BENCH.copy()
        ref[2] = X_BENCH[2] + side * (np.pi - delta)  # e3 = +-(pi - delta)
        out.append(ctl.step(X_BENCH, ref, p, g)[0])
    return tuple(out)


def test_no_jump_at_e3_pi(paper_smc):
    """Across e3 = +-pi (a change of 2 delta in e3) the periodic law's torques change by
    O(delta) (about 75 N m/rad at the benchmark state); (15)'s jump by tens of N m there (issue
    #13 item 7)."""
    smc = controllers.load("smc")
    for delta in (1e-3, 1e-6, 1e-9):
        up, down = _torques_across_pi(smc, delta)
        assert np.max(np.abs(up - down)) < 500 * delta
        old_up, old_down = _torques_across_pi(paper_smc, delta)
        assert np.max(np.abs(old_up - old_down)) > 20.0


@pytest.mark.tools("cc")
def test_c_float_and_double_agree_at_e3_pi():
    """Within 2e-7 rad of e3 = pi (where (15)'s float and double C picked different branches)
    the float and double libraries give the same torques to float accuracy."""
    p = scenarios.load("line").plant.vector()
    libs = {real: cctl.library(real).controller("smc") for real in ("float", "double")}
    g = controllers.load("smc").gains({"tau_max": 1e6})
    us = {}
    for delta in (-2e-7, -1e-7, 0.0, 1e-7, 2e-7):
        ref = REF_BENCH.copy()
        ref[2] = X_BENCH[2] + np.pi + delta
        for real, lib in libs.items():
            status, u, _, _ = lib.evaluate(X_BENCH, ref, p, g)
            assert status == 0
            us[real, delta] = u
    scale = max(np.max(np.abs(u)) for u in us.values())
    spread = max(np.max(np.abs(us["float", d] - us["double", d]))
                 for d in (-2e-7, -1e-7, 0.0, 1e-7, 2e-7))
    assert spread < 1e-4 * scale + 1e-3


def test_heading_noise_at_e3_pi(paper_smc):
    """The robot starts facing against a line (e3 = pi) and the reference heading carries white
    noise of 0.02 rad: the periodic law's torques change smoothly from step to step while it
    turns round; (15)'s jump whenever the noise crosses e3 = +-pi."""
    sc = scenarios.load("line").with_changes(duration=5.0)
    x0 = sc.reference.sample(0.0)[:3]
    sc = sc.with_changes(x0=np.array([*x0[:2], x0[2] + np.pi, 0, 0, 0, 0]))
    ref = sc.reference_samples()
    rng = np.random.default_rng(7)
    ref[:, 2] += rng.normal(0.0, 0.02, ref.shape[0])
    steps = {}
    for name, ctl in (("periodic", controllers.load("smc")), ("eq15", paper_smc)):
        res = _run(ctl, sc, ref)
        assert res.status == "completed", res.message
        du = np.max(np.abs(np.diff(res.u, axis=0)), axis=1)
        steps[name] = du[:500]  # the first 0.5 s, while e3 is near pi
    # noise times the law's slope (a few N m per step) against (15)'s jumps of about 29 N m
    assert np.max(steps["periodic"]) < 8.0
    assert np.max(steps["eq15"]) > 20.0 and np.sum(steps["eq15"] > 10.0) >= 10


def test_periodic_law_turns_round_from_e3_pi():
    """From e3 = pi (the unstable equilibrium of the periodic law) the robot turns round and
    tracks: the law does not get stuck facing backwards."""
    sc = scenarios.load("line").with_changes(duration=40.0)
    x0 = sc.reference.sample(0.0)[:3]
    sc = sc.with_changes(x0=np.array([x0[0], x0[1] - 0.01, x0[2] + np.pi - 1e-3, 0, 0, 0, 0]))
    res = run_scenario(sc)
    assert res.status == "completed"
    assert position_error(res)[-1] < 0.02 and abs(heading_error(res)[-1]) < 0.01

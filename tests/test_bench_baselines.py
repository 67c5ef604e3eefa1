"""The benchmark baselines compute the same closed loop as ours (not timed).

The zero-order-hold RK4 variants (the Python RK4 loop and python-control's RK4-step nlsys) run
the same algorithm as ours, so over the first 2 s of the circle they must agree with
``runtime.run.run_scenario``'s compiled loop to 1e-9 in state; the solve_ivp ZOH variant
(RK45 per period, rtol 1e-6) to its tolerance. Takes about 20 s, mostly the SymPy derivation.
"""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr.run import run_scenario
from sbtwr.scenario import scenarios

from bench import pycontrol, scipy_script
from bench.research_setup import problem, research_of

STEPS = 2000  # 2 s at 1 kHz

pytestmark = pytest.mark.slow  # the baselines are slow by design (pure-Python loops, solve_ivp)


@pytest.fixture(scope="module")
def x_ours() -> np.ndarray:
    res = run_scenario(scenarios.load("circle").with_changes(duration=STEPS * 1e-3))
    assert res.status == "completed"
    return res.x


@pytest.fixture(scope="module")
def research(model):
    """The research script's lambdified model and controller, from the session's model (the
    bench's ``research()`` derives its own: the same ``build_model(derive_lagrange())``)."""
    return research_of(model)


@pytest.fixture(scope="module")
def short():
    return problem().shortened(STEPS)


def test_problem_is_runtime_scenario(short, x_ours) -> None:
    assert x_ours.shape == (STEPS + 1, 7)
    np.testing.assert_array_equal(short.x0, x_ours[0])


def test_python_rk4_loop_agrees(short, x_ours, research) -> None:
    x = scipy_script.simulate_zoh_rk4(research, short)
    assert np.max(np.abs(x - x_ours)) < 1e-9


def test_python_control_agrees(short, x_ours, research) -> None:
    x = pycontrol.simulate(pycontrol.closed_loop(research, short), short)
    assert x.shape == x_ours.shape
    assert np.max(np.abs(x - x_ours)) < 1e-9


def test_solve_ivp_zoh_close(short, x_ours, research) -> None:
    x, _ = scipy_script.simulate_zoh_ivp(research, short)
    assert np.max(np.abs(x - x_ours)) < 1e-6

"""Negative gear ratios (issue #18 item 10): a gearbox that turns the rotor against the wheel.

Signs are defined at the wheel: the electrical model uses |N| (``derive.model.actuators``'
N_e), so a positive voltage drives forward whatever the sign of N; the mechanics keep the signed
N (the rotor's absolute rate alpha_dot + N w couples with the body's pitch rate: the rotors'
mass terms 2 J_m (N - 1)^2 and -2 J_m N (N - 1) / R differ between N = +30 and N = -30)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from sbtwr.core import artifacts
from sbtwr.robot import motors, params
from sbtwr.robot.motors import MotorError
from sbtwr.run import run_scenario
from sbtwr.scenario import scenarios

HOBBY = Path(params.__file__).resolve().parent / "robots" / "hobby.toml"


def _robot(tmp_path: Path, ratio: float) -> Path:
    """The bundled hobby robot with its gear ratio replaced."""
    text = re.sub(r"(?m)^gear_ratio = 30\.0$", f"gear_ratio = {ratio!r}", HOBBY.read_text(),
                  count=1)
    out = tmp_path / f"hobby_{'neg' if ratio < 0 else 'pos'}.toml"
    out.write_text(text)
    return out


def test_gear_ratio_may_be_negative_but_not_zero_or_non_finite():
    base = dict(motors.load("hobby").table())
    assert motors.validate({**base, "gear_ratio": -30.0})["gear_ratio"] == -30.0
    for bad in (0.0, float("nan"), float("inf")):
        with pytest.raises(MotorError, match="gear_ratio"):
            motors.validate({**base, "gear_ratio": bad})


@pytest.mark.parametrize("ratio", [30.0, -30.0])
def test_positive_voltage_drives_forward_and_draws_positive_current(ratio):
    """At rest, upright: V = [1, 1] V gives a positive current and the forward acceleration a
    positive wheel torque gives (the torque model at the same state)."""
    p = params.load("hobby").vector()
    p[params.index("gear_ratio")] = ratio
    m = motors.load("hobby").vector()
    x = np.zeros(7)
    xdot, i = (np.asarray(v).ravel() for v in artifacts.function("dynamics_motors_l0")(
        x, np.ones(2), p, m))
    assert np.all(i > 0)
    tau = np.asarray(artifacts.function("dynamics")(x, np.ones(2), p)).ravel()
    v_dot = 5
    assert np.sign(xdot[v_dot]) == np.sign(tau[v_dot]) != 0


def test_both_signs_balance_and_track_and_differ_by_the_rotor_coupling(tmp_path):
    """The hobby circle (voltage output, 40 s) with N = +30 and N = -30 in plant and
    controller: both meet the scenario's targets and track to about 1 mm over the last 10 s;
    the runs differ only through the rotors' coupling with the pitch rate (measured: max
    |alpha| 0.065 vs 0.057 rad, max |torque| 0.056 vs 0.064 N m)."""
    out = {}
    for ratio in (30.0, -30.0):
        path = str(_robot(tmp_path, ratio))
        sc = scenarios.load("hobby_circle", {"plant.parameters": path,
                                             "controller.parameters": path})
        res = run_scenario(sc)
        assert not res.sim.fell and res.verdict == "met", (ratio, res.sim.message)
        assert res.metrics["rms_position_error_last10s_m"] < 3e-3, ratio
        out[ratio] = res
    pos, neg = out[30.0], out[-30.0]
    # the signed N matters (the rotors' mass terms differ): the runs are not the same
    assert np.max(np.abs(pos.sim.x - neg.sim.x)) > 1e-4

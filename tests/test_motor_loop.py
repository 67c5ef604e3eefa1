"""The motor closed loop of the issue #11 studies (bench/motor_loop.py): with the motor terms
vanishing it is the torque-input loop; with the rotors it is not (the studies' premise)."""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr import controllers, motors, params, scenarios
from sbtwr.simulate import ClosedLoop, SimConfig

from bench import motor_loop

pytestmark = pytest.mark.tools("cc")  # bench/motor_loop.py compiles its loop on the host

STEPS = 3000


def _setup(robot: str):
    p = params.load(motors.ROBOT_DIR / f"{robot}.toml").vector()
    m = motors.load(robot)
    idx = {str(r["name"]): i for i, r in enumerate(motors.layout())}
    sc = scenarios.load("figure8")
    ctl = controllers.load("smc")
    tmax = min(50.0, m.stall_torque())
    g = ctl.gains({**dict(sc.gains), "tau_max": tmax})
    return p, m, idx, sc, ctl, g, tmax


def test_ideal_motors_are_the_torque_loop():
    """J_m = 0, no friction, limits out of reach, L = 0: the output stage inverts the motor
    exactly at each sample, so only the back-EMF's change within a period separates the two
    loops: the electrical damping N^2 k_t k_e / R acts on the wheel's rate change over the
    period, so the difference scales with k^2 (k_t = k_e = k): 100 times smaller for k / 10."""
    p, m, idx, sc, ctl, g, tmax = _setup("hobby")
    ref = sc.reference_samples()[:STEPS + 1]
    torque = ClosedLoop(ctl, SimConfig(torque_limit=tmax)).run(sc.x0, ref, p, p, g)
    diffs = []
    for k in (m["torque_constant"], m["torque_constant"] / 10):
        mv = m.vector().copy()
        for name in ("rotor_inertia", "coulomb", "viscous", "inductance"):
            mv[idx[name]] = 0.0
        mv[idx["voltage_max"]] = mv[idx["current_max"]] = 1e6
        mv[idx["torque_constant"]] = mv[idx["back_emf_constant"]] = k
        ideal = motor_loop.run(ctl, motor_loop.LoopConfig(substeps=1), sc.x0, ref, p, p, g, mv,
                               1e6)
        assert ideal.status == torque.status == "completed"
        diffs.append(np.abs(ideal.x - torque.x).max() / np.abs(torque.x[:, 3:]).max())
        assert np.sqrt(np.mean((ideal.tau - ideal.u) ** 2)) < 0.05 * np.abs(ideal.u).max()
    assert diffs[0] < 0.1 and diffs[1] < 1e-3, diffs
    assert 50 < diffs[0] / diffs[1] < 200, diffs
    # the rotors, absent from the controller's model, change the run by far more
    real = m.vector().copy()
    real[idx["voltage_max"]] = real[idx["current_max"]] = 1e6
    rotors = motor_loop.run(ctl, motor_loop.LoopConfig(), sc.x0, ref, p, p, g, real, 1e6)
    n = min(len(rotors.x), len(torque.x))
    assert np.abs(rotors.x[:n] - torque.x[:n]).max() / np.abs(torque.x[:, 3:]).max() > 0.3


def test_limits_hold_in_the_loop():
    """Through the motors of Table I's robot the voltages and currents stay within the
    limits, and the motor torque follows the command."""
    p, m, _, sc, ctl, g, _ = _setup("table1")
    ref = sc.reference_samples()[:STEPS + 1]
    r = motor_loop.run(ctl, motor_loop.LoopConfig(inductive=True, substeps=8), sc.x0, ref, p, p,
                       g, m.vector(), m["voltage_max"])
    assert r.status == "completed"
    assert np.abs(r.V).max() <= m["voltage_max"] and np.abs(r.i).max() <= m["current_max"]
    assert np.sqrt(np.mean((r.tau - r.u) ** 2)) < 0.02 * np.abs(r.u).max()

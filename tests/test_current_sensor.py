"""The motors' current measurement (issue #18 item 7), added through the measurement registry
alone (``derive/estimation/measurements.py``): ``[sensors] current = { noise = ... }`` runs in
CasADi's virtual machine, the compiled loop and the C SIL loop, the EKF fuses it, and it makes
the speed estimate better under coarse encoders."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.core.errors import InputError
from sbtwr.estimation import measurement
from sbtwr.estimation.sensors import draw_errors
from sbtwr.host_c.sil import SilLoop
from sbtwr.run import gains_for, run_scenario, sensing_for
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop
from sbtwr.sim.result import reading_names

V = 5  # the state's v (sbtwr.core.layout.state())


def _scenario(current: bool, cpr: int = 128, duration: float = 2.0):
    ch: dict = {"sensors.encoders.counts_per_rev": cpr, "duration": duration}
    if current:
        ch["sensors.current"] = {"noise": 0.01}
    return scenarios.load("hobby_circle_sensors", ch)


def _loop_args(sc):
    kind = sc.controller_kind
    return kind, (sc.x0, sc.reference_samples(), sc.plant_schedule(),
                  sc.controller_params.vector(), gains_for(sc, kind), None)


def _rms(res, col: int) -> float:
    return float(np.sqrt(np.mean((res.xhat[:, col] - res.x[:-1, col]) ** 2)))


def test_without_the_sensor_the_group_is_never_delivered():
    sc = _scenario(False)
    errs = draw_errors(sc.sensors, 100, sc.sim.dt)
    assert np.all(errs.column("valid_current") == 0.0)
    assert np.all(errs.column("current") == 0.0)
    with_cur = draw_errors(_scenario(True).sensors, 100, sc.sim.dt)
    assert np.all(with_cur.column("valid_current") == 1.0)
    assert 0.005 < np.std(with_cur.column("current")) < 0.02  # noise = 0.01 A per sample
    # the groups before it keep their columns and draws
    n = measurement.error_columns()["valid_encoders"].stop
    np.testing.assert_array_equal(errs.table[:, :n], with_cur.table[:, :n])


@pytest.mark.tools("cc")
def test_current_runs_in_the_vm_the_compiled_loop_and_the_sil():
    sc = _scenario(True, duration=1.0)
    kind, args = _loop_args(sc)
    ctl = controllers.load(kind)
    sensing = sensing_for(sc)
    comp = ClosedLoop(ctl, sc.sim, sensing).run(*args, drive=sc.drive)
    vm = ClosedLoop(ctl, dataclasses.replace(sc.sim, compiled=False), sensing).run(
        *args, drive=sc.drive)
    sil = SilLoop(kind, sc.sim, real="double", sensing=sensing).run(*args, drive=sc.drive)
    for res in (comp, vm, sil):
        assert not res.fell, res.message
    np.testing.assert_allclose(vm.xhat, comp.xhat, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sil.xhat, comp.xhat, rtol=1e-6, atol=1e-6)
    # the logged current readings are the plant's currents plus the 0.01 A noise
    names = [n for n, _ in reading_names()]
    cur = comp.readings[:, [names.index("current_r"), names.index("current_l")]]
    i_end = comp.motor[:-1, 4:6]  # the plant's currents at the end of period k = t_k+1
    assert np.std(cur[1:] - i_end) < 0.02 and np.all(np.isfinite(cur))
    np.testing.assert_allclose(sil.readings, comp.readings, rtol=1e-9, atol=1e-9)


def test_current_improves_the_speed_estimate_under_coarse_encoders():
    """128-count encoders, 2 s on the hobby circle: the speed estimate's RMS error falls by
    more than half with the current (measured 8.2e-3 -> 1.2e-3 m/s over 10 s)."""
    without = run_scenario(_scenario(False)).sim
    with_cur = run_scenario(_scenario(True)).sim
    assert not without.fell and not with_cur.fell
    assert _rms(with_cur, V) < 0.5 * _rms(without, V), (_rms(with_cur, V), _rms(without, V))


def test_a_current_sensor_needs_motors():
    with pytest.raises(InputError, match=r"sensors\.current.*needs motors"):
        scenarios.load("line_sensors", {"sensors.current": {"noise": 0.01}})

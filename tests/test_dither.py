"""The torque dither stage (``[reference] dither``): one C source (runtime/sim/csrc/
sbtwr_dither.h) in the compiled loop, the C SIL and the firmware (backends sil and pil), its
numpy twin (``sbtwr.sim.dither.Dither.torques``) in the VM; the loops agree as for the other
stages."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.run import run_scenario
from sbtwr.scenario import references, scenarios
from sbtwr.sim import loop
from sbtwr.sim.dither import Dither
from sbtwr.sim.loop import ClosedLoop, SimConfig, SimulationError
from tools import CORTEX_M4F

#: A multisine experiment with a dither (as ``sbtwr excite`` writes), on the hobby robot.
REFERENCE = {"shape": "multisine", "speed": 0.0, "frequencies": [0.3, 0.7, 1.3],
             "speed_amplitudes": [0.08, 0.0, 0.08], "yaw_amplitudes": [0.0, 0.5, 0.0],
             "ramp": 0.2, "dither": {"amplitude": 0.04, "band": [5.0, 40.0]}}


def _scenario(tmp: Path, duration: float, dither: bool = True) -> scenarios.Scenario:
    """hobby_figure8_sensors (voltage output, sensors, EKF) on the multisine ``REFERENCE``."""
    d = REFERENCE["dither"]
    text = (f'base = "hobby_figure8_sensors"\nduration = {duration}\n[reference]\n'
            'shape = "multisine"\nspeed = 0.0\nfrequencies = [0.3, 0.7, 1.3]\n'
            "speed_amplitudes = [0.08, 0.0, 0.08]\nyaw_amplitudes = [0.0, 0.5, 0.0]\n"
            "ramp = 0.2\n" + (f"dither = {{ amplitude = {d['amplitude']}, band = "
                              f"{d['band']} }}\n" if dither else ""))
    path = tmp / f"dithered_{int(dither)}.toml"
    path.write_text(text)
    return scenarios.load(path)


def test_block_is_the_multisine_dither() -> None:
    # the stage's frequencies are rounded to 2^-32 cycles per period: after 60 s the torques
    # are still the multisine's to 1e-4 of their peak; the ramp and the RMS are the multisine's
    ref = references.make_reference(REFERENCE)
    n, dt = 60000, 1e-3
    stage = ref.dither_stage(dt).torques(n)
    exact = ref.dither(np.arange(n) * dt)
    assert np.abs(stage - exact).max() < 1e-4 * np.abs(exact).max()
    assert np.all(stage[0] == 0.0) and np.abs(stage[100]).max() > 0.0
    assert np.sqrt(np.mean(stage[1000:] ** 2, axis=0)) == pytest.approx([0.04, 0.04], rel=0.05)
    # a late start continues the same sequence
    np.testing.assert_array_equal(ref.dither_stage(dt).torques(10, start=59990), stage[-10:])
    with pytest.raises(ValueError, match="sines"):
        Dither.of(np.arange(1.0, 10.0), np.zeros(9), 0.01, 0.0, dt)


def _line_args() -> tuple:
    sc = scenarios.load("line").with_changes(duration=0.3)
    ctl, p = controllers.load("smc"), sc.plant.vector()
    return ctl, (sc.x0, sc.reference_samples(), p, p, ctl.gains())


@pytest.mark.tools("cc")
def test_compiled_loop_adds_the_block_and_equals_the_vm() -> None:
    ctl, args = _line_args()
    d = Dither.of([7.0, 13.0, 31.0], [0.0, 1.0, 2.0], 0.02, 0.05, 1e-3)
    n = len(args[1]) - 1
    plain = ClosedLoop(ctl, SimConfig()).run(*args)
    dithered = ClosedLoop(ctl, SimConfig(), dither=True).run(*args, dither=d)
    np.testing.assert_allclose(dithered.u[0] - plain.u[0], d.torques(n)[0], atol=1e-12)
    assert np.max(np.abs(dithered.x[-1] - plain.x[-1])) > 1e-6
    vm = ClosedLoop(ctl, SimConfig(compiled=False), dither=True).run(*args, dither=d)
    np.testing.assert_allclose(vm.x, dithered.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(vm.u, dithered.u, rtol=1e-12, atol=1e-12)
    with pytest.raises(SimulationError, match="dither"):
        ClosedLoop(ctl, SimConfig()).run(*args, dither=d)
    with pytest.raises(SimulationError, match="dither"):
        ClosedLoop(ctl, SimConfig(), dither=True).run(*args)
    with pytest.raises(SimulationError, match="Dither"):
        ClosedLoop(ctl, SimConfig(), dither=True).run(*args, dither=d.torques(n))


@pytest.mark.tools("cc")
def test_chunks_carry_the_period_count(monkeypatch, tmp_path) -> None:
    # the chunks' first period is passed to the C loop: chunked equals one call
    sc = _scenario(tmp_path, 0.4)
    monkeypatch.setattr(loop, "FIRST_CHUNK", 10**9)
    one = run_scenario(sc).sim
    monkeypatch.setattr(loop, "FIRST_CHUNK", 37)
    monkeypatch.setattr(loop, "CHUNK_SECONDS", 1e-9)  # every later chunk as short as allowed
    chunked = run_scenario(sc).sim
    np.testing.assert_array_equal(one.x, chunked.x)
    np.testing.assert_array_equal(one.u, chunked.u)


@pytest.mark.tools("cc")
def test_c_sil_adds_the_block_as_the_compiled_loop() -> None:
    from sbtwr.host_c.sil import SilLoop

    ctl, args = _line_args()
    d = Dither.of([7.0, 13.0, 31.0], [0.0, 1.0, 2.0], 0.02, 0.05, 1e-3)
    host = ClosedLoop(ctl, SimConfig(), dither=True).run(*args, dither=d)
    sil = SilLoop("smc", SimConfig(), real="double", dither=True).run(*args, dither=d)
    plain = SilLoop("smc", SimConfig(), real="double").run(*args)
    assert np.abs(sil.x - plain.x).max() > 1e-6
    np.testing.assert_allclose(sil.x, host.x, rtol=1e-9, atol=1e-9)
    with pytest.raises(SimulationError, match="dither"):
        SilLoop("smc", SimConfig(), real="double").run(*args, dither=d)


@pytest.mark.tools("cc")
def test_host_and_sil_backends_agree_with_a_dither(tmp_path) -> None:
    # the double compiled loop against the float firmware on the host (as for the faults)
    sc = _scenario(tmp_path, 0.8)
    host, sil = run_scenario(sc, backend="host").sim, run_scenario(sc, backend="sil").sim
    plain = run_scenario(_scenario(tmp_path, 0.8, dither=False), backend="sil").sim
    assert host.status == sil.status == "completed"
    d = sc.reference.dither_stage(sc.sim.dt).torques(host.u.shape[0])
    assert np.abs(sil.u - plain.u).max() > 0.5 * np.abs(d).max()  # the firmware dithers
    assert np.abs(host.x - sil.x).max() < 1e-4
    assert np.abs(host.u - sil.u).max() < 1e-3
    assert host.motor is not None and sil.motor is not None
    assert np.abs(host.motor[:, :4] - sil.motor[:, :4]).max() < 1e-3  # V and duty


@pytest.mark.tools("cc", "make", *CORTEX_M4F)
def test_pil_equals_sil_bit_for_bit_with_a_dither(tmp_path) -> None:
    sc = _scenario(tmp_path, 0.4)
    sil, pil = run_scenario(sc, backend="sil"), run_scenario(sc, backend="pil")
    for name in ("x", "u", "xhat", "motor"):
        assert np.array_equal(getattr(pil.sim, name), getattr(sil.sim, name)), name


@pytest.mark.tools("cc")
def test_dither_is_its_own_series(tmp_path) -> None:
    # timeseries.npz and .csv carry what the stage added; the sensor log's fixed header does
    # not (its voltages already include it)
    import csv

    from sbtwr.identify import logs
    from sbtwr.results.result import load

    sc = _scenario(tmp_path, 0.3)
    res = run_scenario(sc)
    n = res.sim.u.shape[0]
    expected = sc.reference.dither_stage(sc.sim.dt).torques(n)
    np.testing.assert_array_equal(res.sim.dither, expected)
    plain = run_scenario(_scenario(tmp_path, 0.3, dither=False))
    assert plain.sim.dither is None and not plain.has("dither")
    # the first period's command differs by the dither alone (the same state and estimate)
    np.testing.assert_allclose(res.sim.u[1] - plain.sim.u[1], expected[1], atol=1e-12)
    res.save(tmp_path / "run", plots=False, csv=True)
    with open(tmp_path / "run" / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]  # names with their units
    cols = [head.index("dither_tau_r [N m]"), head.index("dither_tau_l [N m]")]
    table = np.array([[float(r[c]) for c in cols] for r in rows[1:-1]])
    np.testing.assert_allclose(table, expected, rtol=1e-6, atol=1e-9)
    back = load(tmp_path / "run")
    np.testing.assert_allclose(back.sim.dither, expected, rtol=1e-6, atol=1e-9)
    log = logs.write(tmp_path / "log.csv", logs.from_result(res))
    assert tuple(log.read_text().splitlines()[0].split(",")) == logs.COLUMNS

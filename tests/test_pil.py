"""The firmware loop (backend "sil": the firmware's C on the host; "pil": on the emulated
Cortex-M4F) and the [[faults]] of a scenario (runtime/sim/faults.py, runtime/target/pil_*)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from sbtwr.cli import main
from sbtwr.core import layout
from sbtwr.core.errors import InputError, ToolMissingError
from sbtwr.core.schema import Loc
from sbtwr.estimation import measurement
from sbtwr.run import gains_for, run_scenario, sensing_for
from sbtwr.scenario import scenarios
from sbtwr.sim import faults, step
from sbtwr.sim.result import reading_names
from sbtwr.target import pil_loop
from sbtwr.target import pil_protocol as proto
from tools import CORTEX_M4F

from bench import pil_rate

HOBBY = "hobby_figure8_sensors"
REINIT = 8  # SBTWR_REINIT (generated/c/sbtwr_common.h)


def _scenario(duration: float = 1.0, fault_rows: list | None = None, name: str = HOBBY
              ) -> scenarios.Scenario:
    changes: dict = {"duration": duration}
    if fault_rows:
        changes["faults"] = fault_rows
    return scenarios.load(scenarios.resolve(name, None, "--scenario"), changes)


# -- faults: schema and injection (Python only) -------------------------------------------

@pytest.mark.parametrize("row, field", [
    ({"kind": "imu_stuck", "t": 0.1, "duration": 0.1, "wheel": "left"}, "faults[0].wheel"),
    ({"kind": "current_missing", "t": 0.1, "duration": 0.1, "wheel": "left"},
     "faults[0].wheel"),
    ({"kind": "encoder_stuck", "t": 0.1, "duration": 0.1}, "faults[0].wheel"),
    ({"kind": "overrun", "t": 0.1, "duration": 0.1}, "faults[0].factor"),
    ({"kind": "overrun", "t": 0.1, "duration": 0.1, "factor": 1.0}, "faults[0].factor"),
    ({"kind": "imu_spike", "t": 0.1, "duration": 0.1}, "faults[0].gyro"),
    ({"kind": "imu_glitch", "t": 0.1, "duration": 0.1}, "faults[0].kind"),
    ({"kind": "reset", "t": -1.0, "duration": 0.1}, "faults[0].t"),
    ({"kind": "reset", "t": 0.1, "duration": 0.0}, "faults[0].duration"),
])
def test_fault_tables_are_checked(row: dict, field: str) -> None:
    with pytest.raises(InputError) as err:
        _scenario(fault_rows=[row])
    msg = str(err.value)
    assert field in msg and "\n" not in msg


def test_backend_is_checked() -> None:
    with pytest.raises(InputError, match=r"simulation\.backend"):
        scenarios.load(scenarios.resolve(HOBBY, None, "x"), {"simulation.backend": "fpga"})


def test_injector_changes_only_the_window() -> None:
    fs = faults.build([
        {"kind": "imu_stuck", "t": 0.002, "duration": 0.002, "gyro": [0, 0, 0],
         "accel": [0, 0, 0], "wheel": None, "factor": None},
        {"kind": "encoder_stuck", "t": 0.001, "duration": 0.003, "gyro": [0, 0, 0],
         "accel": [0, 0, 0], "wheel": "left", "factor": None},
        {"kind": "imu_missing", "t": 0.005, "duration": 0.001, "gyro": [0, 0, 0],
         "accel": [0, 0, 0], "wheel": None, "factor": None},
        {"kind": "current_stuck", "t": 0.003, "duration": 0.002, "gyro": [0, 0, 0],
         "accel": [0, 0, 0], "wheel": "right", "factor": None},
    ], Loc("x", "faults"))
    inj = faults.Injector(fs, 1e-3)
    g, a, cur = (measurement.entry(n).slice for n in ("gyro", "accel", "current"))
    imu_bit = next(x.bit for x in measurement.groups() if x.name == "imu")
    seen = []
    for k in range(7):
        z = np.zeros(measurement.n_z())
        z[g], z[a], z[cur] = float(k), 10.0 + k, [20.0 + k, 30.0 + k]
        c = np.array([k, 100.0 + k])
        missing, reset, factor = inj.apply(k, z, c)
        seen.append((z[g][0], z[a][0], c[0], c[1], missing, z[cur][0], z[cur][1]))
        assert not reset and factor is None
    assert [s[0] for s in seen] == [0, 1, 2, 2, 4, 5, 6]  # stuck at k = 2, 3
    assert [s[1] for s in seen] == [10, 11, 12, 12, 14, 15, 16]
    assert [s[3] for s in seen] == [100, 101, 101, 101, 104, 105, 106]  # left held k = 1..3
    assert [s[2] for s in seen] == list(range(7))  # right untouched
    assert [s[4] for s in seen] == [0] * 5 + [imu_bit, 0]
    assert [s[5] for s in seen] == [20, 21, 22, 23, 23, 25, 26]  # the right current, k = 3, 4
    assert [s[6] for s in seen] == [30 + k for k in range(7)]  # the left current untouched


def test_every_sample_group_has_its_stuck_and_missing_faults() -> None:
    # from the registry's groups (generated/estimators.json), beside the kinds scenario
    # files already use
    kinds = faults.kinds()
    for g in measurement.groups():
        assert f"{g.name}_stuck" in kinds and f"{g.name}_missing" in kinds
    assert {"imu_spike", "imu_stuck", "imu_missing", "encoder_stuck", "reset",
            "overrun"} <= set(kinds)
    stuck = faults.Fault("current_stuck", 0.0, 1.0)
    assert stuck.components() == tuple(range(measurement.entry("current").slice.start,
                                             measurement.entry("current").slice.stop))
    assert faults.Fault("encoder_stuck", 0.0, 1.0, wheel="left").components() == (
        measurement.entry("dphi").slice.start + 1,)


#: one fault of each kind at 0.3 s (the short runs of the agreement tests)
ONE_OF_EACH = {
    "imu_spike": {"kind": "imu_spike", "t": 0.3, "duration": 0.005, "gyro": [0.0, 30.0, 0.0]},
    "imu_stuck": {"kind": "imu_stuck", "t": 0.3, "duration": 0.05},
    "imu_missing": {"kind": "imu_missing", "t": 0.3, "duration": 0.1},
    "encoder_stuck": {"kind": "encoder_stuck", "t": 0.3, "duration": 0.1, "wheel": "right"},
    "reset": {"kind": "reset", "t": 0.3, "duration": 0.02},
    "overrun": {"kind": "overrun", "t": 0.3, "duration": 0.01, "factor": 1.5},
}


def test_host_errors_columns() -> None:
    rows = [dict(ONE_OF_EACH[k], t=0.002, duration=0.003) for k in ("imu_stuck", "reset")]
    fs = faults.build([{"gyro": [0, 0, 0], "accel": [0, 0, 0], "wheel": None, "factor": None,
                        **r} for r in rows], Loc("x", "faults"))
    out = faults.host_errors(fs, np.ones((8, 8)), 1e-3)
    cols = step.sens_columns(True)
    assert out.shape == (8, list(cols.values())[-1].stop)
    hold = out[:, cols["hold"]]
    for e in measurement.z_entries():  # the IMU's components held after t, no other
        want = [0, 0, 0, 1, 1, 0, 0, 0] if e.group == "imu" else [0] * 8
        for j in range(e.slice.start, e.slice.stop):
            assert hold[:, j].tolist() == want, e.name
    assert out[:, cols["reset"]].ravel().tolist() == [0, 0, 1, 1, 1, 0, 0, 0]
    assert out[:, cols["boot"]].ravel().tolist() == [0, 0, 0, 0, 0, 1, 0, 0]


@pytest.mark.parametrize("kind", list(ONE_OF_EACH))
def test_host_backend_acts_out_every_fault(kind: str) -> None:
    res = run_scenario(_scenario(0.5, [ONE_OF_EACH[kind]]))
    sim, plain = res.sim, run_scenario(_scenario(0.5)).sim
    assert sim.status == "completed" and sim.readings is not None and sim.motor is not None
    assert np.array_equal(sim.x[:301], plain.x[:301])  # nothing before the fault
    window = slice(301, 350)
    if kind == "imu_stuck":  # the sample of the fault's first period, repeated
        assert np.all(sim.readings[window, :6] == sim.readings[300, :6])
    elif kind == "encoder_stuck":
        assert np.all(sim.readings[window, 6] == sim.readings[300, 6])
    elif kind == "reset":  # held in reset: no command, no estimate, 0 V
        assert np.all(sim.u[300:320] == 0.0) and np.all(sim.xhat[300:320] == 0.0)
        assert np.all(sim.motor[300:320, :4] == 0.0) and np.any(sim.xhat[320] != 0.0)
    elif kind == "overrun":  # the estimator is told the previous period's torque
        assert not np.array_equal(sim.x[-1], plain.x[-1])
    assert not np.array_equal(sim.xhat[300:], plain.xhat[300:])


def test_host_fault_loop_compiled_equals_casadi_vm() -> None:
    sc = _scenario(0.4, [dict(ONE_OF_EACH["reset"], t=0.1), dict(ONE_OF_EACH["imu_stuck"],
                                                                  t=0.2)])
    vm = replace(sc, sim=replace(sc.sim, compiled=False))
    a, b = run_scenario(sc).sim, run_scenario(vm).sim
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.xhat, b.xhat, rtol=1e-12, atol=1e-12)


@pytest.mark.tools("cc")
@pytest.mark.parametrize("kind", list(ONE_OF_EACH))
def test_host_and_sil_agree_on_every_fault(kind: str) -> None:
    # the double CasADi loop against the float firmware on the host: the same samples, the
    # same handling of the fault (to float rounding)
    sc = _scenario(0.8, [ONE_OF_EACH[kind]])
    host, sil = run_scenario(sc, backend="host").sim, run_scenario(sc, backend="sil").sim
    assert host.status == sil.status == "completed"
    assert host.readings is not None and sil.readings is not None
    assert np.abs(host.x - sil.x).max() < 1e-4
    assert np.abs(host.xhat - sil.xhat).max() < 1e-4
    assert np.abs(host.readings[:, :6] - sil.readings[:, :6]).max() < 1e-3
    counts = slice(6, 8)  # the encoders' counts (sbtwr.sim.result.reading_names)
    assert np.abs(host.readings[:, counts] - sil.readings[:, counts]).max() <= 1.0
    assert host.motor is not None and sil.motor is not None
    assert np.abs(host.motor[:, :4] - sil.motor[:, :4]).max() < 1e-3  # V and duty


#: the faults of groups the bundled fault tests above do not cover, in a run with the current
#: sensor (a group's faults follow from the registry)
GROUP_FAULTS = {
    "current_stuck": {"kind": "current_stuck", "t": 0.3, "duration": 0.05},
    "current_missing": {"kind": "current_missing", "t": 0.3, "duration": 0.1},
    "encoders_missing": {"kind": "encoders_missing", "t": 0.3, "duration": 0.05},
    "reset": {"kind": "reset", "t": 0.3, "duration": 0.002},
}


def _with_current(duration: float, rows: list | None = None) -> scenarios.Scenario:
    changes: dict = {"duration": duration, "sensors.current": {"noise": 0.01}}
    if rows:
        changes["faults"] = rows
    return scenarios.load(scenarios.resolve(HOBBY, None, "x"), changes)


@pytest.mark.tools("cc")
@pytest.mark.parametrize("kind", list(GROUP_FAULTS))
def test_host_and_sil_agree_on_the_current_groups_faults(kind: str) -> None:
    sc = _with_current(0.6, [GROUP_FAULTS[kind]])
    host, sil = run_scenario(sc, backend="host").sim, run_scenario(sc, backend="sil").sim
    plain = run_scenario(_with_current(0.6), backend="host").sim
    assert host.status == sil.status == "completed"
    assert host.readings is not None and sil.readings is not None
    assert np.abs(host.x - sil.x).max() < 1e-4
    assert np.abs(host.xhat - sil.xhat).max() < 1e-4
    cur = _current_columns()
    assert np.abs(host.readings[:, cur] - sil.readings[:, cur]).max() < 1e-3
    assert not np.array_equal(host.xhat[300:], plain.xhat[300:])  # the fault acted
    if kind == "current_stuck":  # the fault's first period's sample, repeated
        assert np.all(host.readings[301:350, cur] == host.readings[300, cur])


def _current_columns() -> list[int]:
    names = [n for n, _ in reading_names()]
    return [names.index("current_r"), names.index("current_l")]


@pytest.mark.tools("cc")
def test_host_and_sil_agree_with_a_current_sensor() -> None:
    # the sample block carries the registry's whole z: the current group reaches the
    # firmware's EKF (with the voltages it applied) as it reaches the host loop's
    sc = _with_current(0.8)
    host, sil = run_scenario(sc, backend="host").sim, run_scenario(sc, backend="sil").sim
    assert host.status == sil.status == "completed"
    assert host.readings is not None and sil.readings is not None
    cur = _current_columns()
    assert np.all(np.isfinite(sil.readings[:, cur]))
    assert np.abs(host.readings[:, cur] - sil.readings[:, cur]).max() < 1e-3
    assert np.abs(host.x - sil.x).max() < 1e-4
    assert np.abs(host.xhat - sil.xhat).max() < 1e-4
    # and the firmware fuses it: its estimate differs from the run without the sensor
    plain = run_scenario(_scenario(0.8), backend="sil").sim
    assert np.abs(plain.xhat - sil.xhat).max() > 1e-6


# -- the firmware's C on the host (sil) ----------------------------------------------------

@pytest.mark.tools("cc")
def test_sil_tracks_like_the_host_loop() -> None:
    sc = _scenario(1.0)
    host, sil = run_scenario(sc, backend="host"), run_scenario(sc, backend="sil")
    assert sil.sim.status == "completed" and sil.sim.x.shape == host.sim.x.shape
    # float firmware against the double CasADi loop: close, not equal
    assert np.abs(sil.sim.x - host.sim.x).max() < 1e-3
    assert sil.firmware.events.max() == 0


@pytest.mark.tools("cc")
def test_sil_reset_restarts_from_the_sensors() -> None:
    sc = _scenario(1.5, [{"kind": "reset", "t": 0.5, "duration": 0.02}])
    res = run_scenario(sc, backend="sil")
    ev = res.firmware.events
    assert np.all(ev[500:520] == proto.EV_IN_RESET)
    assert ev[520] & proto.EV_BOOTED and not np.any(ev[:500]) and not np.any(ev[521:])
    motor = res.sim.motor
    assert motor is not None and np.all(motor[500:520, :2] == 0.0)  # held in reset: V = 0
    assert res.sim.status == "completed"


# -- the firmware on the emulated Cortex-M4F (pil) -----------------------------------------

@pytest.mark.tools("cc", "make", *CORTEX_M4F)
def test_pil_equals_sil_bit_for_bit_with_faults() -> None:
    rows = [{"kind": "imu_spike", "t": 0.3, "duration": 0.002, "gyro": [0.0, 2.0, 0.0]},
            {"kind": "overrun", "t": 0.6, "duration": 0.003, "factor": 1.5},
            {"kind": "encoder_stuck", "t": 0.7, "duration": 0.05, "wheel": "right"}]
    sc = _scenario(1.0, rows)
    sil, pil = run_scenario(sc, backend="sil"), run_scenario(sc, backend="pil")
    assert np.array_equal(pil.sim.x, sil.sim.x)
    assert np.array_equal(pil.sim.xhat, sil.sim.xhat)
    assert np.array_equal(pil.sim.motor, sil.sim.motor)
    assert np.array_equal(pil.firmware.events, sil.firmware.events)
    over = np.flatnonzero(pil.firmware.events & proto.EV_OVERRUN)
    assert over.tolist() == [600, 601, 602]  # detected by the firmware from SysTick


@pytest.mark.tools("cc", "make", *CORTEX_M4F)
def test_pil_equals_sil_bit_for_bit_with_torque_output() -> None:
    sc = _scenario(0.5, [ONE_OF_EACH["reset"], ONE_OF_EACH["imu_stuck"]], name="circle_sensors")
    assert sc.sim.output == "torque"
    sil, pil = run_scenario(sc, backend="sil"), run_scenario(sc, backend="pil")
    for name in ("x", "u", "xhat", "diag"):
        assert np.array_equal(getattr(pil.sim, name), getattr(sil.sim, name)), name
    assert np.array_equal(pil.firmware.events, sil.firmware.events)


@pytest.mark.tools("cc", "make", *CORTEX_M4F)
def test_pil_equals_sil_bit_for_bit_with_a_current_sensor() -> None:
    rows = [{"kind": "reset", "t": 0.2, "duration": 0.01},
            {"kind": "overrun", "t": 0.3, "duration": 0.003, "factor": 1.5}]
    sc = _with_current(0.5, rows)
    sil, pil = run_scenario(sc, backend="sil"), run_scenario(sc, backend="pil")
    for name in ("x", "u", "xhat", "motor", "readings"):
        assert np.array_equal(getattr(pil.sim, name), getattr(sil.sim, name)), name
    assert np.array_equal(pil.firmware.events, sil.firmware.events)
    assert pil.sim.readings is not None
    assert np.all(np.isfinite(pil.sim.readings[:, _current_columns()]))


def _firmware_run(sc: scenarios.Scenario, backend: str, ahead: bool) -> pil_loop.FirmwareRun:
    loop = pil_loop.FirmwareLoop("smc", sc.sim, sensing_for(sc), backend, sc.faults)
    assert loop.ahead  # the 1 ms sensor delay: period k's output first acts in period k + 1
    loop.ahead = ahead
    return loop.run_firmware(sc.x0, sc.reference_samples(), sc.plant_schedule(),
                             sc.controller_params.vector(), gains_for(sc), drive=sc.drive)


@pytest.mark.parametrize("backend", [
    pytest.param("sil", marks=pytest.mark.tools("cc")),
    pytest.param("pil", marks=pytest.mark.tools("cc", "make", *CORTEX_M4F))])
def test_sending_ahead_equals_lockstep(backend: str) -> None:
    # an overrun (the actuators keep the last outputs), then a reset long enough for the
    # robot, started tilted, to fall: the run stops with one period in flight
    rows = [{"kind": "overrun", "t": 0.01, "duration": 0.003, "factor": 1.5},
            {"kind": "reset", "t": 0.02, "duration": 0.5}]
    x0 = [0.0] * len(layout.state())
    x0[layout.state().index("alpha")] = 0.1
    sc = scenarios.load(scenarios.resolve(HOBBY, None, "x"),
                        {"duration": 0.6, "faults": rows, "initial.state": x0})
    ahead, lockstep = _firmware_run(sc, backend, True), _firmware_run(sc, backend, False)
    assert ahead.sim.status == lockstep.sim.status == "fell"
    for name in ("x", "u", "xhat", "diag", "motor"):
        assert np.array_equal(getattr(ahead.sim, name), getattr(lockstep.sim, name)), name
    assert np.array_equal(ahead.events, lockstep.events)
    if backend == "pil":
        assert ahead.profile is not None and lockstep.profile is not None
        assert np.array_equal(ahead.profile.counts["period"], lockstep.profile.counts["period"])
        assert ahead.report["periods"] == lockstep.report["periods"] + 1  # the one in flight


@pytest.mark.tools("cc", "make", *CORTEX_M4F)
def test_pil_command_reports_the_budget(tmp_path: Path) -> None:
    out = tmp_path / "pil"
    code = main(["pil", "--scenario", HOBBY, "--out", str(out), "--duration", "1",
                 "--no-plots", "--quiet", "--mhz", "84"])
    assert code in (0, 1)  # 1: the 40 s scenario's targets are not met in 1 s
    data = json.loads((out / "firmware.json").read_text())
    prof = data["profile"]
    st = prof["stages"]
    assert prof["mhz"] == 84 and prof["periods_profiled"] == 1000
    assert 0 < st["estimator"]["worst"] and 0 < st["controller"]["worst"]
    parts = st["estimator"]["mean"] + st["controller"]["mean"] + st["output"]["mean"]
    assert parts < st["period"]["mean"] < 33_600  # the target: 20 % of 168 MHz
    assert st["period"]["utilisation_worst"] == pytest.approx(st["period"]["worst"] / 84_000)
    assert 0 < prof["stack_high_water_bytes"] < prof["stack_reserved_bytes"]
    assert prof["image"]["flash"] > prof["image"]["text"] > 0
    assert sum(prof["histogram"]["counts"]) == 1000
    assert json.loads((out / "metrics.json").read_text())["status"] == "completed"
    with np.load(out / "firmware.npz") as per:
        assert per["instructions_period"].size == 1000
        assert per["instructions_period"].max() == st["period"]["worst"]


@pytest.mark.tools("cc")
def test_scenario_backend_runs_the_firmware(tmp_path: Path) -> None:
    out = tmp_path / "sil"
    code = main(["simulate", "--scenario", HOBBY, "--out", str(out), "--duration", "0.5",
                 "--no-plots", "--quiet", "--set", "simulation.backend=sil", "--set",
                 'faults=[{kind = "imu_missing", t = 0.1, duration = 0.05}]'])
    assert code in (0, 1)
    data = json.loads((out / "firmware.json").read_text())
    assert data["backend"] == "sil" and data["periods"] == 500 and "profile" not in data
    (fault,) = data["faults"]
    assert fault["kind"] == "imu_missing" and fault["tilt_error_max_rad"] < 0.05


def test_pil_without_its_tools_says_which(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pil_loop.shutil, "which", lambda tool: None)
    with pytest.raises(ToolMissingError, match="arm-none-eabi-gcc, qemu-system-arm"):
        run_scenario(_scenario(0.1), backend="pil")


@pytest.mark.tools("cc", "make", *CORTEX_M4F)
def test_block_counting_equals_instruction_counting() -> None:
    sc = _scenario(0.3, [{"kind": "reset", "t": 0.1, "duration": 0.01},
                         {"kind": "overrun", "t": 0.2, "duration": 0.002, "factor": 1.2}])
    runs = []
    for per_insn in (False, True):
        loop = pil_loop.FirmwareLoop("smc", sc.sim, sensing_for(sc), "pil", sc.faults,
                                     per_insn=per_insn)
        runs.append(loop.run_firmware(sc.x0, sc.reference_samples(), sc.plant_schedule(),
                             sc.controller_params.vector(), gains_for(sc), drive=sc.drive))
    fast, exact = (r.profile for r in runs)
    assert fast is not None and exact is not None and fast.periods.size == 290
    for stage in ("estimator", "controller", "output", "period"):
        assert np.array_equal(fast.counts[stage], exact.counts[stage]), stage
    assert np.array_equal(runs[0].sim.x, runs[1].sim.x)


@pytest.mark.tools("cc")
def test_sil_an_estimator_error_keeps_the_last_good_estimate() -> None:
    # a sample beyond float's range reaches the firmware as inf: SBTWR_ERR_INPUT (the finite
    # garbage of the issue, 1e30, the hardened estimator rejects with SBTWR_OK)
    sc = _scenario(0.4, [{"kind": "imu_spike", "t": 0.2, "duration": 0.002,
                          "accel": [1e39, 0.0, 0.0]}])
    res = run_scenario(sc, backend="sil")
    fw, sim = res.firmware, res.sim
    assert sim.readings is not None and sim.readings[200, 3] == np.inf  # the firmware got it
    reinit = fw.statuses[:, 0] == REINIT  # not an error: the restarted estimate is used
    bad = np.flatnonzero((fw.statuses[:, 0] != 0) & ~reinit)
    assert bad.size and np.all(fw.events[bad] & proto.EV_EST_ERROR)
    assert not np.any(fw.events[~np.isin(np.arange(fw.events.size), bad)] & proto.EV_EST_ERROR)
    assert np.array_equal((fw.events & proto.EV_EST_REINIT) != 0, reinit)
    for k in bad[bad > 0]:
        assert np.array_equal(sim.xhat[k], sim.xhat[k - 1])  # held, not garbage
    safe = np.flatnonzero(fw.events & proto.EV_SAFE)
    assert sim.motor is not None and np.all(sim.motor[safe, :4] == 0.0)  # V and duty zero


@pytest.mark.tools("cc", "make", *CORTEX_M4F)
def test_rate_bench_small() -> None:
    row = pil_rate.rate("smc", 0.05)
    assert row["periods"] == 50 and row["status"] == "completed"
    assert row["rate"] == pytest.approx(50 / row["wall_s"]) and row["load0"] >= 0.0
    assert row["qemu_cpu_us"] > 0.0 and row["host_cpu_us"] > 0.0
    assert pil_rate.cpu_reference(1000) > 0.0

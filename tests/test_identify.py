"""Grey-box identification from a sensor log: the log contract and its bad logs, the prior
file, the sensor-log writer of sbtwr simulate, and a short round trip (one seed; the 20-seed
targets are ``make bench``'s identify section)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import sbtwr
from sbtwr import cli
from sbtwr.identify import logs, prior
from sbtwr.robot.motors import ROBOT_DIR

HEADER = logs.COLUMNS
#: The issue's free list and the IMU's misalignment about the axle.
FREE = ('["cz", "Iyy", "Ixx", "Izz", "Iwa", "Iwd", "rotor_inertia", "viscous", "coulomb", '
        '"imu.mount", "imu.gyro_bias", "imu.accel_bias", "imu.pitch_offset"]')
#: The logged IMU's misalignment about the axle [rad] (the prior says 0).
PITCH_OFFSET = 0.03


def run(capsys, *argv) -> tuple[int, str, str]:
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as stop:
        code = int(stop.code)
    out, err = capsys.readouterr()
    return code, out, err


def prior_text(free: str = FREE, extra: str = "") -> str:
    """The hobby robot 30-50 % off in what is free, with the logged robot's sensors."""
    text = (ROBOT_DIR / "hobby.toml").read_text().split("\n[source]")[0]
    for old, new in (("cz = 0.0666", "cz = 0.095"), ("Iyy = 6.45e-3", "Iyy = 9.2e-3"),
                     ("Izz = 2.19e-3", "Izz = 3.0e-3"),
                     ("rotor_inertia = 3.8e-6", "rotor_inertia = 5.4e-6"),
                     ("coulomb = 0.0669", "coulomb = 0.04")):
        assert old in text
        text = text.replace(old, new)
    return text + f"""
[sensors]
delay = 0.001
imu = {{ mount = [0.0, 0.0, 0.07], gyro_bias = 0.0, accel_bias = 0.0 }}
encoders = {{ counts_per_rev = 1920 }}
[identify]
free = {free}
segments = 2
{extra}"""


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> dict:
    """One 8 s log of the hobby robot on the figure eight with its sensors and motors, the
    IMU misaligned about the axle by ``PITCH_OFFSET``."""
    d = tmp_path_factory.mktemp("ident")
    sc = sbtwr.load_scenario("hobby_figure8_sensors", {
        "duration": 8.0, "sensors.imu.pitch_offset": PITCH_OFFSET})
    res = sbtwr.run_scenario(sc)
    path = logs.write(d / "log.csv", logs.from_result(res))
    (d / "prior.toml").write_text(prior_text())
    return {"dir": d, "log": path, "prior": d / "prior.toml", "scenario": sc, "result": res}


def write_csv(path: Path, rows: list[list[object]], header=HEADER) -> Path:
    lines = [",".join(header)] + [",".join(str(c) for c in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def good_rows(n: int = 50, dt: float = 0.001) -> list[list[object]]:
    return [[k * dt, 0.0, 0.01, 0.0, 0.0, 0.0, 9.81, k, k, 1.0, 1.0, 0.1, 0.1]
            for k in range(n)]


def test_the_log_reads_back_what_the_run_wrote(simulated):
    res, lg = simulated["result"], logs.read(simulated["log"])
    assert lg.drive_kind == "voltage" and lg.n == res.sim.readings.shape[0]
    assert lg.dt == pytest.approx(simulated["scenario"].sim.dt)
    np.testing.assert_allclose(lg.imu, res.sim.readings[:, :6], rtol=1e-8, atol=1e-9)
    np.testing.assert_array_equal(lg.enc, res.sim.readings[:, 6:8])
    # the voltage of row k is the command of row k - 1 (the 1 ms delay), 0 before it
    np.testing.assert_allclose(lg.drive[1:], res.sim.motor[:-1, :2], rtol=1e-8, atol=1e-9)
    assert np.all(lg.drive[0] == 0.0)
    assert lg.current is not None and np.all(np.isfinite(lg.current))


@pytest.mark.parametrize(("edit", "message"), [
    (lambda r, h: (r, [c if c != "gyro_z" else "gyroz" for c in h]),
     "column = 'gyro_z': is missing"),
    (lambda r, h: ([*r[:10], r[9], *r[11:]], h), "does not increase"),
    (lambda r, h: ([[x[0] + (3e-4 if k % 3 == 0 else 0), *x[1:]] for k, x in enumerate(r)], h),
     "t is irregular"),
    (lambda r, h: ([*r[:5], [r[5][0], "nan", *r[5][2:]], *r[6:]], h), "must be finite"),
    (lambda r, h: ([*r[:5], [*r[5][:2], 57.3, *r[5][3:]], *r[6:]], h), "degrees per second"),
    (lambda r, h: ([*r[:5], [*r[5][:9], "", *r[5][10:]], *r[6:]], h), "column voltage/torque "
     "is empty"),
    (lambda r, h: ([*r[:5], [*r[5][:7], 2.5, *r[5][8:]], *r[6:]], h), "must be integers"),
    (lambda r, h: (r[:1], h), "1 data rows"),
])
def test_bad_logs_are_one_line_errors(tmp_path, edit, message):
    rows, head = edit(good_rows(), list(HEADER))
    path = write_csv(tmp_path / "bad.csv", rows, head)
    with pytest.raises(logs.LogError) as err:
        logs.read(path)
    text = str(err.value)
    assert message in text and "\n" not in text and str(path) in text


def test_a_little_jitter_is_a_warning_naming_the_row(tmp_path):
    rows = good_rows(300)
    rows[100][0] = rows[100][0] + 0.0002
    lg = logs.read(write_csv(tmp_path / "j.csv", rows))
    assert len(lg.warnings) == 1 and "rows 102, 103" in lg.warnings[0]  # into and out of it


def test_an_empty_cell_is_a_missing_sample_not_a_zero(tmp_path):
    rows = good_rows()
    rows[7][4] = ""
    lg = logs.read(write_csv(tmp_path / "d.csv", rows))
    assert math.isnan(lg.imu[7, 3]) and np.isfinite(lg.imu[6]).all()


def test_counts_that_jump_and_a_saturated_log_are_refused(tmp_path):
    rows = good_rows()
    rows[20][7] = 5000
    lg = logs.read(write_csv(tmp_path / "e.csv", rows))
    with pytest.raises(logs.LogError, match="rows 22, 23: the encoder counts jump by 4981"):
        logs.check_robot(lg, 100.0, 1920, 12.0)
    sat = [[*r[:9], 12.0, -12.0, *r[11:]] for r in good_rows()]
    lg = logs.read(write_csv(tmp_path / "s.csv", sat))
    with pytest.raises(logs.LogError, match="mostly saturated"):
        logs.check_robot(lg, 100.0, 1920, 12.0)


def test_a_quiet_or_short_log_is_refused_by_identify(tmp_path, simulated):
    quiet = [[*r[:9], 0.0, 0.0, 0.0, 0.0] for r in good_rows(3000)]
    for r in quiet:
        r[2] = 0.0
    with pytest.raises(logs.LogError, match="too quiet"):
        sbtwr.identify(write_csv(tmp_path / "q.csv", quiet), simulated["prior"])
    short = logs.read(simulated["log"]).rows(0, 1500)
    with pytest.raises(logs.LogError, match="too short"):
        sbtwr.identify(short, simulated["prior"])


@pytest.mark.parametrize(("free", "extra", "message"), [
    ('["cz", "Iyz"]', "", "identify.free[1] = 'Iyz': unknown"),
    ('["cz"]', "bounds = { Iyy = [0.001, 0.1] }", "bounds an entry that is not free"),
    ('["cz"]', "bounds = { cz = [0.5, 0.1] }", "lower < upper"),
    ('["voltage_max"]', "", "not identifiable"),
])
def test_bad_priors_are_one_line_errors(tmp_path, free, extra, message):
    path = tmp_path / "p.toml"
    path.write_text(prior_text(free, extra))
    with pytest.raises(sbtwr.InputError) as err:
        prior.load(path)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_simulate_writes_the_sensor_log(tmp_path, capsys):
    sc = tmp_path / "sc.toml"
    sc.write_text('base = "hobby_line"\nname = "logged"\nduration = 0.5\n'
                  '[sensors]\ndelay = 0.001\nlog = true\n')
    code, _, err = run(capsys, "simulate", "--scenario", sc, "--out", tmp_path / "r",
                       "--no-plots", "--sensor-log", tmp_path / "copy.csv")
    assert code in (0, 1), err
    written = (tmp_path / "r" / "sensor_log.csv").read_text()
    assert written.splitlines()[0] == ",".join(HEADER)
    assert written == (tmp_path / "copy.csv").read_text()
    assert logs.read(tmp_path / "r" / "sensor_log.csv").n == 500


def test_a_sensor_log_needs_sensors_and_a_whole_delay(tmp_path, capsys):
    code, _, err = run(capsys, "simulate", "--scenario", "hobby_line", "--out", tmp_path / "a",
                       "--sensor-log", tmp_path / "x.csv")
    assert code == 2 and "needs a scenario with [sensors]" in err
    sc = tmp_path / "sc.toml"
    sc.write_text('base = "hobby_line"\nname = "odd"\n[sensors]\ndelay = 0.0005\nlog = true\n')
    code, _, err = run(capsys, "simulate", "--scenario", sc, "--out", tmp_path / "b")
    assert code == 2 and "sensors.delay = 0.0005: must be a whole number" in err
    assert not (tmp_path / "b").exists()


def test_round_trip_of_one_short_log(simulated, capsys):
    """The hobby robot's 8 s log under a 30-50 % wrong prior: the estimates near the truth,
    their 95 % intervals covering it, the files written (the bench runs 20 longer seeds)."""
    out = simulated["dir"] / "out"
    code, _text, err = run(capsys, "identify", simulated["log"], "--robot", simulated["prior"],
                          "--out", out)
    assert code == 0, err
    summary = json.loads((out / "identify.json").read_text())
    est = {r["name"]: r for r in summary["statistics"]["parameters"]}
    plant = simulated["scenario"].plant
    truth = {**plant.as_dict(), **plant.motors.as_dict()}
    for name, tol in (("cz", 0.02), ("Iyy", 0.03), ("rotor_inertia", 0.05), ("coulomb", 0.2)):
        assert est[name]["estimate"] == pytest.approx(truth[name], rel=tol), name
    truth["imu.mount[2]"] = simulated["scenario"].sensors.imu.mount[2]
    truth["imu.pitch_offset"] = PITCH_OFFSET
    assert est["imu.pitch_offset"]["estimate"] == pytest.approx(PITCH_OFFSET, abs=3e-3)
    # coverage is a pooled rate (the bench: 20 seeds); one seed checks the sharpest entries
    for name in ("cz", "rotor_inertia", "imu.mount[2]", "imu.pitch_offset"):
        assert est[name]["low95"] <= truth[name] <= est[name]["high95"], name
    # 4 s of estimation rows leave the mount's height at +-4 mm (the bench's 60 s logs: 3 mm)
    assert est["imu.mount[2]"]["high95"] - est["imu.mount[2]"]["low95"] < 0.01
    verdict = summary["statistics"]["verdict"]
    assert any("Iwd" in d["entries"] for d in verdict["directions"])  # no yaw in 4 s
    ident = sbtwr.load_parameters(out / "robot.toml")
    assert ident["cz"] == pytest.approx(est["cz"]["estimate"])
    assert "Identifiability" in (out / "identify.md").read_text()
    assert set(summary["held_out"]["channels"]) >= {"gyro_y", "enc_r"}
    assert summary["held_out"]["channels"]["enc_r"]["nrmse"] < 0.05
    # the innovations of the one-step predictor on the identified model: the IMU's are white
    # (Ljung-Box, p > 0.05 on most channels), the encoders' quantisation is not
    white = summary["held_out"]["channels"]
    imu = [white[c]["p_value"] > 0.05 for c in ("gyro_x", "gyro_z", "accel_x", "accel_y",
                                                  "accel_z")]
    assert sum(imu) >= 4, white
    assert white["enc_r"]["p_value"] < 0.05
    assert "Ljung-Box" in summary["held_out"]["whiteness_test"]
    text = (out / "robot.toml").read_text()
    assert f"pitch_offset = {est['imu.pitch_offset']['estimate']!r}" in text


def test_the_multisine_reference_follows_8_and_checks_its_keys():
    from sbtwr.scenario import references

    spec = {"shape": "multisine", "frequencies": [0.2, 0.5, 1.1],
            "speed_amplitudes": [0.2, 0.0, 0.05], "yaw_amplitudes": [0.0, 0.6, 0.0]}
    ref = references.make_reference(spec)
    t = np.linspace(0.0, 12.0, 1201)
    references.check_consistency(ref.sample, t, "multisine")
    rows = ref.sample(t)
    assert np.all(rows[0, 3:] == 0.0) and np.ptp(rows[:, 3]) > 0.2  # from rest, then moving
    with pytest.raises(references.ReferenceSpecError, match=r"yaw_amplitudes .* 3 finite"):
        references.make_reference({**spec, "yaw_amplitudes": [0.1]})
    with pytest.raises(references.ReferenceSpecError, match=r"frequencies .* > 0"):
        references.make_reference({**spec, "frequencies": [0.2, -1.0, 1.0]})


def test_excite_writes_a_scenario_that_runs_and_expects_intervals(simulated, capsys,
                                                                   monkeypatch):
    from sbtwr.identify import excite

    # a small family (the bench's experiments use the whole one): one band, the faster speed
    # multisine, both yaw amplitudes, with and without the torque dither
    monkeypatch.setattr(excite, "BANDS", ((0.2, 2.0),))
    monkeypatch.setattr(excite, "SPEEDS", (0.3,))
    out = simulated["dir"] / "excite"
    code, text, err = run(capsys, "excite", "--robot", simulated["prior"], "--out", out,
                          "--duration", "12", "--json")
    assert code == 0, err
    lines = err.splitlines()  # progress: one line per candidate, under sbtwr's prefix
    assert lines and all(ln.startswith("sbtwr: excite: candidate ") for ln in lines), err
    design = json.loads(text)
    sc = sbtwr.load_scenario(out / "excite.toml")
    assert sc.reference.shape == "multisine" and sc.sensors.log
    res = sbtwr.run_scenario(sc)
    assert not res.fell
    half = {r["name"]: r["expected_half_width95"] for r in design["expected"]}
    assert half["cz"] < 0.1 * 0.095 and half["rotor_inertia"] < 0.1 * 5.4e-6
    # the design stays within the tilt, voltage and current limits on the prior model, and
    # the margins are those of the written experiment run on it
    marg = design["margins"]
    assert marg["tilt"] >= 0.0 and marg["current"] >= 0.0 and marg["saturated"] <= 0.05
    assert excite.margins(prior.load(simulated["prior"]), res) == pytest.approx(marg)
    # the torque dither adds information on the wheels' inertia: the D-optimal design has it
    assert sc.reference.has_dither and "dither" in design["reference"]


def test_the_torque_dither_has_its_rms_and_band():
    """The multisine's dither has the stated RMS and band, and a bad dither table is refused
    (the stage in the loops: tests/test_dither.py)."""
    from sbtwr.scenario import references

    spec = {"shape": "multisine", "frequencies": [0.2], "speed_amplitudes": [0.1],
            "ramp": 0.0, "dither": {"amplitude": 0.02, "band": [5.0, 40.0]}}
    t = np.arange(20000) * 1e-3
    w = references.make_reference(spec).dither(t)
    assert np.sqrt(np.mean(w ** 2, axis=0)) == pytest.approx([0.02, 0.02], rel=0.02)
    power = np.abs(np.fft.rfft(w[:, 0])) ** 2
    f = np.fft.rfftfreq(t.size, 1e-3)
    assert power[(f >= 4.9) & (f <= 40.1)].sum() > 0.999 * power.sum()
    for bad in ({"amplitude": -1.0}, {"amplitude": 0.1, "band": [40.0, 5.0]}, {"amp": 1}):
        with pytest.raises(references.ReferenceSpecError, match="dither"):
            references.make_reference({**spec, "dither": bad})


def test_ljung_box_p_value_is_the_chi2_survival_function():
    """Ljung-Box's Q against chi2 with LAGS degrees of freedom (scipy.special's chdtrc, which
    scipy.stats.chi2.sf calls): white noise passes, a random walk fails."""
    from sbtwr.identify import innovations
    from scipy import stats

    rng = np.random.default_rng(3)
    white = innovations.ljung_box(rng.standard_normal(2000))
    assert white["p_value"] == stats.chi2.sf(white["ljung_box_q"], innovations.LAGS)
    assert white["p_value"] > 0.05
    walk = innovations.ljung_box(np.cumsum(rng.standard_normal(2000)))
    assert walk["p_value"] == stats.chi2.sf(walk["ljung_box_q"], innovations.LAGS) < 1e-6

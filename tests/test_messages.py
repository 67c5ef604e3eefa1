"""What users read: the origin of a bad value (their file, --set, the base it came from),
did-you-mean in every table, all errors of a file at once, paths as a user sees them, terminal
tables within 100 columns, a short repr of a result."""

from __future__ import annotations

import pytest
from sbtwr import cli
from sbtwr.results import tables as report
from sbtwr.scenario.scenarios import SCENARIO_DIR
from test_cli import run


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "base.toml").write_text('duration = 5\n[reference]\nshape = "circle"\n'
                                        "radius = -1\nspeed = 0.5\n")
    (tmp_path / "child.toml").write_text('base = "base.toml"\n')
    (tmp_path / "typo.toml").write_text('base = "circle"\n[reference]\nsped = 1\n')
    (tmp_path / "many.toml").write_text('base = "circle"\nduratoin = 3\nduration = -1\n'
                                        '[simulaton]\ndt = 1\n[controller]\nkind = "pd"\n')
    return tmp_path


def _errors(capsys, *argv) -> list[str]:
    code, out, err = run(capsys, "simulate", "--out", "o", "--no-plots", "--scenario", *argv)
    assert code == 2 and out == "" and "Traceback" not in err
    return [line.removeprefix("sbtwr: error: ") for line in err.splitlines()]


def test_a_bad_value_names_where_it_came_from(here, capsys):
    assert _errors(capsys, "child.toml") == ["base.toml:4: reference: radius = -1 must be "
                                             "positive"]  # inherited: the base's file, line
    assert _errors(capsys, "child.toml", "--set", "reference.radius=-2") == [
        "--set: reference: radius = -2 must be positive"]


def test_every_table_suggests_the_key_meant(here, capsys):
    (msg,) = _errors(capsys, "typo.toml")
    assert msg.startswith("typo.toml:3: reference: unknown key(s) sped for shape 'circle'; "
                          "did you mean 'speed'?"), msg


def test_all_errors_of_a_file_at_once(here, capsys):
    got = _errors(capsys, "many.toml")
    assert len(got) == 4, got
    assert got[0].startswith("many.toml:2: duratoin = 3: unknown key; did you mean "
                             "'duration'?")
    assert any(m.startswith("many.toml:4: simulaton = ") and "did you mean 'simulation'?" in m
               for m in got)
    assert "many.toml:3: duration = -1: must be a number > 0 [s]" in got
    assert "many.toml:7: controller.kind = 'pd': must be 'smc', 'fbfn' or 'lqr'" in got


def test_the_line_of_a_value_in_an_inline_table_or_an_array_of_tables(here, capsys):
    (here / "inline.toml").write_text(
        'base = "circle_sensors"\n[sensors]\nimu = { mount = [0.0, 0.0,\n  0.1], '
        "gyro_noise = -1 }\n")
    assert _errors(capsys, "inline.toml") == [
        "inline.toml:4: sensors.imu.gyro_noise = -1: must be a number >= 0 [rad/s/sqrt(Hz)]"]
    (here / "faults.toml").write_text(
        'base = "circle_sensors"\n\n[[faults]]\nkind = "imu_missing"\nt = 0.1\n'
        'duration = 0.1\n[[faults]]\nkind = "imu_missing"\n# the second\nt = -2\n'
        "duration = 0.1\n")
    (msg,) = _errors(capsys, "faults.toml")
    assert msg.startswith("faults.toml:10: faults[1].t = -2: "), msg


def test_paths_inside_the_package_are_shown_as_bundled_names():
    text = f"{SCENARIO_DIR / 'circle.toml'}: duration = -1: must be a number > 0 [s]"
    assert cli.shown_paths(text) == ("bundled scenario circle.toml: duration = -1: must be a "
                                     "number > 0 [s]")


def test_terminal_tables_fit_100_columns(tmp_path, capsys):
    code, out, _ = run(capsys, "simulate", "--scenario", "line", "--duration", "1", "--out",
                       tmp_path / "r", "--no-plots")
    assert code in (0, 1)
    assert max(len(line) for line in out.splitlines()[:-1]) <= report.TERMINAL_WIDTH
    cols = report.RUN_COLUMNS
    row = {c.key: "x" * 30 for c in cols}
    text = report.terminal([row], cols)
    assert max(map(len, text.splitlines())) <= report.TERMINAL_WIDTH
    for c in cols:  # every column is still there, in some block
        assert c.title in text

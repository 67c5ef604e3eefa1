"""Scenario files: bundled ones load; bad ones are rejected naming file, field and value."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from sbtwr.core import layout
from sbtwr.scenario import scenarios

ROOT = Path(__file__).resolve().parent.parent


def test_bundled_scenarios_load():
    names = scenarios.available()
    for name in ("line", "circle", "figure8"):
        assert names.get(name)
        sc = scenarios.load(name)
        assert sc.steps == 40000 and sc.reference_samples().shape == (40001, 7)


def test_events_schedule(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(
        'duration = 2.0\n[reference]\nshape = "line"\nspeed = 0.5\n'
        "[plant]\nevents = [{ t = 1.0, scale = { Mb = 1.3, cz = 1.2 } }]\n")
    sc = scenarios.load(f)
    sched = sc.plant_schedule()
    assert sched.shape == (2000, len(layout.parameters()))
    assert sched[999, 7] == 70.0 and sched[1000, 7] == pytest.approx(91.0)
    assert sched[1000, 4] == pytest.approx(0.252)


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ('[reference]\nshape = "line"\nspeed = 1.0\n',
         "duration is missing: required (must be a number > 0 [s])"),
        ('duration = -1.0\n[reference]\nshape = "line"\nspeed = 1.0\n',
         "duration = -1.0: must be a number > 0 [s]"),
        ("duration = 1.0\n", "reference is missing: required"),
        ('duration = 1.0\ncolour = 3\n[reference]\nshape = "line"\nspeed = 1.0\n',
         "colour = 3: unknown key; known keys of the top level: name,"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[simulaton]\ndt = 0.001\n',
         "simulaton = {'dt': 0.001}: unknown key; did you mean 'simulation'?"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[plant]\nscale = {Mb = -2}\n',
         "plant.scale.Mb = -2: must be a number > 0"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[plant]\nscale = {Mbb = 2}\n',
         "plant.scale.Mbb = 2: unknown key; did you mean 'Mb'?"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[controller]\nkind = "pid"\n',
         "controller.kind = 'pid': must be 'smc', 'fbfn' or 'lqr'"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[controller]\n'
         'gains = { k11 = 1.0 }\n', "controller.gains.k11 = 1.0: not a gain of smc; did you "
         "mean 'k1'? gains: k1, k2,"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[controller]\n'
         'kind = "fbfn"\ngains = { dt = 0.002 }\n', "controller.gains.dt = 0.002: fbfn's update "
         "period is the simulation's control period: set simulation.dt instead"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[initial]\nstate = [0, 0]\n',
         "initial.state = [0, 0]: must be a list of 7 items"),
        ('duration = 1.0\n[reference]\nshape = "circle"\nspeed = 1.0\n', "missing 'radius'"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[simulation]\ndt = 0.5\n',
         "simulation.dt = 0.5: must be a number from 0.0001 to 0.02 [s] (0.1 to 20 ms"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[simulation]\n'
         "dt = 0.00003\n", "simulation.dt = 3e-05: must be a number from 0.0001"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[simulation]\n'
         "dt = 0.0003\n", "simulation.dt = 0.0003: must divide duration = 1 s into whole"),
        ('duration = 1e9\n[reference]\nshape = "line"\nspeed = 1.0\n',
         "duration = 1000000000.0: too long"),
        ('duration = nan\n[reference]\nshape = "line"\nspeed = 1.0\n',
         "duration = nan: not finite"),
        ('duration = "long"\n[reference]\nshape = "line"\nspeed = 1.0\n',
         "duration = 'long': must be a number > 0 [s]"),
        ('duration = 1.0\n[reference]\nshape = "line"\nspeed = 1.0\n[targets]\n'
         "final_position_eror_m = 0.1\n", "targets.final_position_eror_m = 0.1: unknown key; "
         "did you mean 'final_position_error_m'?"),
        ("duration = = 1\n", "not valid TOML: Invalid value (at line 1, column 12)"),
    ],
)
def test_bad_scenarios_are_named(tmp_path, body, needle):
    f = tmp_path / "bad.toml"
    f.write_text(body)
    with pytest.raises(scenarios.ScenarioError) as err:
        scenarios.load(f)
    msg = str(err.value)
    # the file, and the line where the file gives the field (core/toml_lines)
    assert needle in msg and re.match(re.escape(str(f)) + r"(:\d+)?: ", msg) and "\n" not in msg


def test_unknown_scenario_lists_the_bundled_ones(tmp_path):
    with pytest.raises(scenarios.ScenarioError, match=r"bundled: .*circle"):
        scenarios.load("nonesuch")
    with pytest.raises(scenarios.ScenarioError, match=r"did you mean 'circle'"):
        scenarios.load("circel")
    with pytest.raises(scenarios.ScenarioError, match="is a directory"):
        scenarios.load(tmp_path)


def test_a_folder_named_like_a_bundled_scenario_does_not_hide_it(tmp_path, monkeypatch, capsys):
    """A directory is never a scenario (nor a robot file): ``--scenario line`` beside a folder
    ``./line`` is the bundled line, ``plant.parameters = "hobby"`` beside ``./hobby`` the
    bundled robot; a folder with no bundled namesake says both in one line."""
    from sbtwr import cli

    monkeypatch.chdir(tmp_path)
    for name in ("line", "hobby", "lines"):
        (tmp_path / name).mkdir()
    assert scenarios.resolve("line") == scenarios.SCENARIO_DIR / "line.toml"
    (tmp_path / "mine.toml").write_text('base = "line"\n[plant]\nparameters = "hobby"\n')
    assert scenarios.load("mine.toml").plant == scenarios.load("hobby_line").plant
    code = cli.main(["simulate", "--scenario", "line", "--duration", "0.1", "--out", "o",
                     "--no-plots", "--quiet"])
    assert code in (0, 1), capsys.readouterr().err
    with pytest.raises(scenarios.ScenarioError) as err:
        scenarios.resolve("lines", None, "--scenario")
    assert str(err.value) == ("--scenario = 'lines': is a directory, not a scenario file, and "
                              "no bundled scenario has that name; did you mean 'line'? give a "
                              "scenario TOML file or a bundled name")
    with pytest.raises(scenarios.ScenarioError, match="is a directory"):
        scenarios.resolve("./line")  # a path to the folder: what was asked for is the folder


def test_base_and_changes_name_where_a_value_came_from(tmp_path):
    """A field inherited from a base file is blamed on that file; a changed one on the
    change's origin (the CLI's --set)."""
    base = tmp_path / "base.toml"
    base.write_text('duration = 2.0\n[reference]\nshape = "line"\nspeed = 0.5\n'
                    "[simulation]\ndt = 0.0007\n")
    child = tmp_path / "child.toml"
    child.write_text('base = "base.toml"\nname = "child"\nduration = 1.4\n')
    sc = scenarios.load(child)
    assert (sc.name, sc.steps, sc.sim.dt) == ("child", 2000, 0.0007)
    child.write_text('base = "base.toml"\nduration = 1.0\n')
    with pytest.raises(scenarios.ScenarioError) as err:
        scenarios.load(child)
    assert str(err.value).startswith(f"{base}:6: simulation.dt = 0.0007: must divide")
    with pytest.raises(scenarios.ScenarioError) as err:  # a changed duration is blamed
        scenarios.load(base, {"duration": 1.0}, origin="--duration")
    assert str(err.value).startswith("--duration: duration = 1.0: must be a whole number of "
                                     "control periods, simulation.dt = 0.0007 s")
    child.write_text('base = "base.toml"\nname = "child"\nduration = 1.4\n')
    with pytest.raises(scenarios.ScenarioError) as err:
        scenarios.load(child, {"simulation.dt": 0.5}, origin="--set")
    assert str(err.value).startswith("--set: simulation.dt = 0.5: must be a number from")
    changed = sc.updated({"simulation.dt": 0.001, "controller.gains.k1": 0.5})
    assert changed.steps == 1400 and dict(changed.gains) == {"k1": 0.5} and sc.steps == 2000


def test_a_mapping_is_a_scenario():
    sc = scenarios.load({"base": "circle", "duration": 1.0, "controller": {"kind": "fbfn"}})
    assert (sc.controller_kind, sc.steps, sc.source) == ("fbfn", 1000, "<scenario mapping>")
    with pytest.raises(scenarios.ScenarioError, match=r"^<scenario mapping>: duration = 0"):
        scenarios.load({"base": "circle", "duration": 0})


def test_with_changes_checks_the_duration():
    sc = scenarios.load("line")
    with pytest.raises(scenarios.ScenarioError, match=r"^with_changes\(\): duration = 0.0005: "
                                                      r"must be a whole number"):
        sc.with_changes(duration=0.0005)


def test_a_parameter_file_error_names_both_files(tmp_path):
    from sbtwr.robot import params

    d = params.table_i().as_dict()
    p = tmp_path / "p.toml"
    p.write_text("\n".join(f"{k} = {v!r}" for k, v in d.items()).replace("Mb = 70.0",
                                                                         "Mb = -70"))
    f = tmp_path / "s.toml"
    f.write_text('base = "circle"\n[plant]\nparameters = "p.toml"\n')
    with pytest.raises(scenarios.ScenarioError) as err:
        scenarios.load(f)
    line = 1 + list(d).index("Mb")  # the user's file and the parameter file, each with its line
    assert str(err.value) == (f"{f}:3: plant.parameters = 'p.toml': {p}:{line}: Mb = -70: must "
                              "be a number > 0 [kg]")

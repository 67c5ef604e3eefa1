"""The `sbtwr` command: one-line errors (exit 2), exit status from the run and its [targets],
fresh results directories, --set, --json, --version, help texts with units and defaults."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest
from sbtwr import cli
from sbtwr.results import export as outdir
from sbtwr.robot import params

ROOT = Path(__file__).resolve().parent.parent


def run(capsys, *argv: str) -> tuple[int, str, str]:
    """``sbtwr <argv>`` in this process: (exit status, stdout, stderr)."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as stop:  # argparse
        code = int(stop.code)
    out, err = capsys.readouterr()
    return code, out, err


def _param_file(path: Path, old: str, new: str) -> Path:
    d = params.table_i().as_dict()
    path.write_text("[parameters]\n" + "\n".join(f"{k} = {v!r}" for k, v in d.items()
                                                 ).replace(old, new) + "\n")
    return path


@pytest.fixture
def files(tmp_path, monkeypatch):
    """A directory of bad inputs (the issue's list), as the working directory."""
    monkeypatch.chdir(tmp_path)
    _param_file(tmp_path / "neg.toml", "Mb = 70.0", "Mb = -70")
    _param_file(tmp_path / "abc.toml", "Ixx = 2.1073", 'Ixx = "abc"')
    _param_file(tmp_path / "extra.toml", "g = 9.81", "g = 9.81\nMbb = 3.0")
    scen = {
        "p_neg": '[plant]\nparameters = "neg.toml"\n',
        "p_abc": '[plant]\nparameters = "abc.toml"\n',
        "p_extra": '[plant]\nparameters = "extra.toml"\n',
        "typo": "[simulaton]\ndt = 0.001\n",
        "typo_key": "[simulation]\ndtt = 0.001\n",
        "negdur": "duration = -5\n",
        "pid": '[controller]\nkind = "pid"\n',
        "gain": "[controller]\ngains = { k11 = 3 }\n",
        "syntax": "duration = = 3\n",
        "wrongtype": 'duration = "long"\n',
        "nan": "duration = nan\n",
        "dt_big": "[simulation]\ndt = 0.5\n",
        "dt_small": "[simulation]\ndt = 0.00001\n",
        "dt_div": "[simulation]\ndt = 0.0015\n",
        "fbfn_dt": '[controller]\nkind = "fbfn"\ngains = { dt = 0.002 }\n',
    }
    for name, body in scen.items():
        (tmp_path / f"{name}.toml").write_text('base = "circle"\n' + body)
    (tmp_path / "noref.toml").write_text("duration = 10.0\n")
    (tmp_path / "a_file").write_text("not a directory\n")
    (tmp_path / "a_folder").mkdir()
    return tmp_path


SIM = ("simulate", "--out", "o", "--scenario")
ERRORS = [
    # (argv, the whole message after "sbtwr: error: ", or its start when it ends with "...")
    ((*SIM, "nonesuch"), "--scenario = 'nonesuch': no bundled scenario or file of that name; "
                         "bundled: circle, ..."),
    ((*SIM, "circel"), "--scenario = 'circel': no bundled scenario or file of that name; "
                       "did you mean 'circle'? bundled: circle, ..."),
    ((*SIM, "a_folder"), "--scenario = 'a_folder': is a directory, not a scenario file, and no "
                         "bundled scenario has that name; give a scenario TOML file or a "
                         "bundled name"),
    ((*SIM, "p_neg.toml"), "p_neg.toml:3: plant.parameters = 'neg.toml': neg.toml:9: "
                           "parameters.Mb = -70: must be a number > 0 [kg]"),
    ((*SIM, "p_abc.toml"), "p_abc.toml:3: plant.parameters = 'abc.toml': abc.toml:2: "
                           "parameters.Ixx = 'abc': must be a number > 0 [kg m^2]"),
    ((*SIM, "p_extra.toml"), "p_extra.toml:3: plant.parameters = 'extra.toml': extra.toml:13: "
                             "parameters.Mbb = 3.0: unknown parameter; did you mean 'Mb'? "
                             "parameters: Ixx, Iyy, Izz, R, cz, Iwa, Iwd, Mb, Mw, b, g, "
                             "rotor_inertia, gear_ratio"),
    ((*SIM, "typo.toml"), "typo.toml:2: simulaton = {'dt': 0.001}: unknown key; did you mean "
                          "'simulation'? known keys of the top level: ..."),
    ((*SIM, "typo_key.toml"), "typo_key.toml:3: simulation.dtt = 0.001: unknown key; did you "
                              "mean 'dt'? known keys of [simulation]: dt, substeps, "
                              "torque_limit, fall_angle, coulomb_speed, log_every, backend"),
    ((*SIM, "noref.toml"), "noref.toml: reference is missing: required (must be a table: "
                           "shape = 'line', 'circle', 'figure8', 'waypoints' or 'turn' and "
                           "its fields ..."),
    ((*SIM, "negdur.toml"), "negdur.toml:2: duration = -5: must be a number > 0 [s]"),
    ((*SIM, "pid.toml"), "pid.toml:3: controller.kind = 'pid': must be 'smc', 'fbfn' or 'lqr'"),
    ((*SIM, "gain.toml"), "gain.toml:3: controller.gains.k11 = 3: not a gain of smc; did you "
                          "mean 'k1'? gains: k1, k2, k3, k_alpha, r1, r2, ..."),
    ((*SIM, "syntax.toml"), "syntax.toml: not valid TOML: Invalid value (at line 2, column 12)"),
    ((*SIM, "wrongtype.toml"), "wrongtype.toml:2: duration = 'long': must be a number > 0 [s]"),
    ((*SIM, "nan.toml"), "nan.toml:2: duration = nan: not finite: must be a number > 0 [s]"),
    ((*SIM, "dt_big.toml"), "dt_big.toml:3: simulation.dt = 0.5: must be a number from 0.0001 "
                            "to 0.02 [s] (0.1 to 20 ms, dividing the duration)"),
    ((*SIM, "dt_small.toml"), "dt_small.toml:3: simulation.dt = 1e-05: must be a number from "
                              "0.0001 to 0.02 [s] ..."),
    ((*SIM, "dt_div.toml"), "dt_div.toml:3: simulation.dt = 0.0015: must divide duration = 40 s "
                            "into whole control periods (it gives 26666.7)"),
    ((*SIM, "fbfn_dt.toml"), "fbfn_dt.toml:4: controller.gains.dt = 0.002: fbfn's update period "
                             "is the simulation's control period: set simulation.dt instead"),
    (("simulate", "--scenario", "circle", "--out", "a_file"),
     "--out = 'a_file': is a file, not a directory"),
    (("simulate", "--scenario", "circle", "--out", ".", "--duration", "1"),
     "--out = '.': exists and is not a results directory of sbtwr (no .sbtwr-results file); "
     "choose a new or empty directory"),
    ((*SIM, "circle", "--duration", "-5"), "--duration = -5: must be a number > 0 [s]"),
    ((*SIM, "circle", "--duration", "0"), "--duration = 0: must be a number > 0 [s]"),
    ((*SIM, "circle", "--duration", "0.0005"), "--duration: duration = 0.0005: must be a "
                                               "whole number of control periods, "
                                               "simulation.dt = 0.001 s (it gives 0.5)"),
    ((*SIM, "circle", "--set", "simulation.dt=0.5"), "--set: simulation.dt = 0.5: must be a "
                                                     "number from 0.0001 to 0.02 [s] ..."),
    ((*SIM, "circle", "--set", "simulation.dtt=1"), "--set: simulation.dtt = 1: unknown key; "
                                                    "did you mean 'dt'? ..."),
    ((*SIM, "circle", "--set", "controller.gains.k9=1"), "--set: controller.gains.k9 = 1: not "
                                                         "a gain of smc; ..."),
    ((*SIM, "circle", "--set", "duration.x=1"), "--set: duration.x = 1: duration is not a "
                                                "table"),
    ((*SIM, "circle", "--set", "dt"), "--set = 'dt': must be section.key=value, e.g. "
                                      "simulation.dt=0.002 or controller.kind=fbfn"),
    (("montecarlo", "--n", "0"), "--n = 0: must be an integer >= 1"),
    (("montecarlo", "--n", "2.5"), "--n = 2.5: must be an integer >= 1"),
    (("montecarlo", "--phi", "-1"), "--phi = -1: must be a number > 0 [rad/s]"),
    (("montecarlo", "--spread", "1"), "--spread = 1: must be a number >= 0 and < 1"),
    (("montecarlo", "--variants", "smc_nominal"), "--variants = 'smc_nominal': unknown "
                                                  "controller 'smc_nominal'; controllers: "
                                                  "'smc', 'fbfn' or 'lqr'"),
    (("montecarlo", "--variants", "fbfn:rules=7"), "--variants = 'fbfn:rules=7': rules = 7: "
                                                   "fbfn is generated with 9, 25, 49, 81 "
                                                   "rules per network"),
    (("montecarlo", "--scenario", "nonesuch", "--n", "1"), "--scenario = 'nonesuch': no "
                                                           "bundled scenario ..."),
    (("adaptive", "--scenarios", "line,nonesuch"), "--scenarios = 'nonesuch': no bundled "
                                                   "scenario or file of that name; ..."),
    (("demo", "--study", "nonesuch"), "--study = 'nonesuch': no bundled study or file of that "
                                      "name; bundled: adaptive, compare, demo, robot, "
                                      "robot_calibrated, robot_uncalibrated, robot_wheels"),
    (("simulate", "--out", "o"), "the following arguments are required: --scenario (see "
                                 "`sbtwr simulate --help`)"),
    (("simulate", "--scenario", "circle", "--out", "o", "--controller", "pid"),
     "argument --controller: invalid choice: 'pid' (choose from ..."),
]


@pytest.mark.parametrize(("argv", "message"), ERRORS, ids=[" ".join(a) for a, _ in ERRORS])
def test_user_errors_are_one_line_with_status_2(files, capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert "Traceback" not in err and err.endswith("\n") and err.count("\n") == 1, err
    got = err.removeprefix("sbtwr: error: ").rstrip("\n")
    assert err.startswith("sbtwr: error: ")
    if message.endswith("..."):
        assert got.startswith(message[:-3]), got
    else:
        assert got == message
    assert not (files / "o").exists() or not any((files / "o").iterdir()) or (
        files / "o" / outdir.MARKER).exists()


def test_debug_shows_the_traceback(files, capsys):
    code, _, err = run(capsys, *SIM, "negdur.toml", "--debug")
    assert code == 2 and "Traceback" in err and err.rstrip().endswith(
        "sbtwr: error: negdur.toml:2: duration = -5: must be a number > 0 [s]")


def _scenario(path: Path, body: str) -> Path:
    path.write_text('base = "circle"\nduration = 2.0\n' + body)
    return path


def test_exit_status_follows_the_targets(tmp_path, capsys):
    """0: completed, every target met; 1: a target missed or the robot fell (metrics.json
    says which)."""
    met = _scenario(tmp_path / "met.toml", "[targets]\nmax_abs_alpha_rad = 0.2\n"
                    "final_position_error_m = 10.0\n")
    code, out, _ = run(capsys, "simulate", "--scenario", met, "--out", tmp_path / "a",
                       "--no-plots")
    assert code == 0 and any(ln.rstrip().endswith("  met") for ln in out.splitlines()), out
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert m["verdict"] == "met" and m["passed"] is True
    assert m["targets"]["max_abs_alpha_rad"]["met"] is True
    assert m["targets"]["max_abs_alpha_rad"]["limit"] == 0.2

    code, out, err = run(capsys, "simulate", "--scenario", "circle", "--out", tmp_path / "b",
                         "--duration", "2", "--no-plots")  # 2 s: still 0.3 m off
    assert code == 1 and "missed: final_position_error_m" in out
    m = json.loads((tmp_path / "b" / "metrics.json").read_text())
    t = m["targets"]["final_position_error_m"]
    assert t == {"limit": 0.02, "value": m["final_position_error_m"], "met": False}
    assert m["verdict"] == "missed: final_position_error_m" and m["passed"] is False
    assert "targets missed: final_position_error_m" in err

    fall = _scenario(tmp_path / "fall.toml", "[initial]\nstate = [0, 0, 0, 0.6, 1, 0, 0]\n"
                     "[simulation]\ntorque_limit = 1.0\n")
    code, out, err = run(capsys, "simulate", "--scenario", fall, "--out", tmp_path / "c",
                         "--no-plots", "--json", "--allow-infeasible")
    m = json.loads(out)  # --json: stdout is the metrics alone
    assert code == 1 and m["status"] == "fell" and m["verdict"] == "fell"
    assert "robot fell" in err
    assert m == json.loads((tmp_path / "c" / "metrics.json").read_text())


def test_set_changes_the_scenario_like_the_file(tmp_path, capsys):
    code, out, _ = run(capsys, "simulate", "--scenario", "circle", "--out", tmp_path / "r",
                       "--no-plots", "--json", "--set", "duration=1", "--set",
                       "simulation.dt=0.002", "--set", "controller.kind=fbfn",
                       "--set", "controller.gains.nominal_weight=1")
    m = json.loads(out)
    assert code == 1 and m["duration_s"] == 1.0 and m["controller"] == "fbfn"
    assert m["gains"]["nominal_weight"] == 1.0 and m["gains"]["dt"] == 0.002  # dt: from the sim


def test_a_results_directory_is_written_fresh(tmp_path, capsys):
    out = tmp_path / "r"
    args = ("simulate", "--scenario", "circle", "--duration", "1", "--out", out)
    assert run(capsys, *args)[0] == 1
    assert (out / "summary.png").is_file() and (out / outdir.MARKER).is_file()
    (out / "notes.txt").write_text("mine")
    assert run(capsys, *args, "--no-plots")[0] == 1
    assert not (out / "summary.png").exists() and not (out / "xy.png").exists()  # no stale plot
    assert (out / "metrics.json").is_file() and (out / "notes.txt").read_text() == "mine"
    listed = json.loads((out / outdir.MARKER).read_text())["files"]
    assert "notes.txt" not in listed and "metrics.json" in listed


def test_a_directory_that_is_not_ours_is_not_wiped(tmp_path, capsys):
    d = tmp_path / "mine"
    d.mkdir()
    (d / "thesis.tex").write_text("precious")
    code, _, err = run(capsys, "simulate", "--scenario", "circle", "--duration", "1",
                       "--out", d)
    assert code == 2 and "is not a results directory of sbtwr" in err
    assert [p.name for p in d.iterdir()] == ["thesis.tex"]


def test_version_and_audit_json(capsys):
    from sbtwr import __version__

    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"sbtwr {__version__}"
    code, out, _ = run(capsys, "audit", "--json")
    recs = json.loads(out)
    assert code == 0 and {"equation", "quantity", "verdict"} <= set(recs[0])


def test_every_option_has_a_help_text_with_its_default_and_unit():
    parser = cli.build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    checked = 0
    for name, sub in subs.choices.items():
        specs = {o.flags[-1]: o.spec for o in cli.commands()[name][2]}
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            flag = action.option_strings[-1] if action.option_strings else action.dest
            assert action.help and "(default: " in action.help, (name, flag)
            unit = getattr(specs.get(flag), "unit", "")
            if unit and unit != "1":
                assert f"[{unit}]" in action.help, (name, flag)
            checked += 1
    assert checked > 25


def test_the_command_works_from_another_directory(tmp_path):
    """The installed module (no checkout paths): a user error is one line, status 2."""
    proc = subprocess.run([sys.executable, "-m", "sbtwr", "simulate", "--scenario", "circel",
                           "--out", "o"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith("sbtwr: error: --scenario = 'circel'")
    assert proc.stderr.count("\n") == 1


def test_simulate_writes_results_via_the_checkout_alias(tmp_path):
    """`python -m runtime` from the checkout is the same command."""
    out = tmp_path / "res"
    proc = subprocess.run([sys.executable, "-m", "runtime", "simulate", "--scenario", "circle",
                           "--out", str(out), "--duration", "2", "--csv"], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 1, proc.stderr  # 2 s: the 2 cm target is missed
    assert "final distance to ref [mm]" in proc.stdout
    for f in ("timeseries.npz", "timeseries.csv", "metrics.json", "summary.png", "xy.png"):
        assert (out / f).is_file(), f
    import numpy as np

    data = np.load(out / "timeseries.npz")
    assert data["x"].shape == (2001, 7)


def test_help_lists_the_bundled_scenarios(capsys):
    code, out, _ = run(capsys, "simulate", "--help")
    assert code == 0
    for name in ("line", "circle", "figure8"):
        assert name in out


def test_without_a_c_compiler_the_loop_runs_in_casadis_vm(tmp_path):
    """No compiler on the machine: the same run, in CasADi's virtual machine, with one warning."""
    import os

    env = {**os.environ, "CC": str(tmp_path / "no-such-cc")}
    proc = subprocess.run([sys.executable, "-m", "sbtwr", "simulate", "--scenario", "circle",
                           "--duration", "0.5", "--no-plots", "--json", "--out",
                           str(tmp_path / "o")], env=env, capture_output=True, text=True)
    assert proc.returncode == 1, proc.stderr  # ran; 0.5 s misses the 2 cm target
    assert proc.stderr.count("warning: no C compiler") == 1
    vm = json.loads(proc.stdout)
    ref = json.loads(subprocess.run(
        [sys.executable, "-m", "sbtwr", "simulate", "--scenario", "circle", "--duration", "0.5",
         "--no-plots", "--json", "--out", str(tmp_path / "c")], capture_output=True,
        text=True).stdout)
    assert vm["final_position_error_m"] == pytest.approx(ref["final_position_error_m"],
                                                         rel=1e-12)

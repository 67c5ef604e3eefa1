"""No library warning reaches stderr from a command (issue #19): matplotlib's (a fall's figures),
numpy's floating-point warnings, casadi's, scipy's. One process runs a small version of every
command that does work (a run with figures, a fall, a measured run, its animation, its sensor
log and an identification and an experiment design from it, the studies: compare, adaptive,
Monte Carlo with a worker process, the whole-robot Monte Carlo, a tiny demo; the audit, a
calibration form; PIL where its tools are); every line it writes to stderr (the file descriptor,
so C libraries' output counts too) is sbtwr's own. ``sbtwr estimation`` is the one command left
out: it has no size setting, and even ``--quick`` runs 24 whole scenarios and a 20 s
convergence run (minutes); its figure and study code are drawn by tests/test_figure_layout.py."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest
import tools

#: name -> argv of ``sbtwr`` (run in one process, in this order, in a scratch folder).
COMMANDS = {
    "simulate": ["simulate", "--scenario", "line", "--duration", "1", "--out", "o_line"],
    "fall": ["simulate", "--scenario", "line", "--duration", "1", "--out", "o_fall", "--set",
             "initial.state=[0, 0, 0, 0.9, 0, 0, 0]"],
    "measured": ["simulate", "--scenario", "circle_sensors", "--duration", "1", "--out",
                 "o_measured", "--figure-format", "png,svg"],
    "animate": ["animate", "o_measured", "--format", "gif", "--fps", "5"],
    "log": ["simulate", "--scenario", "hobby_figure8_sensors", "--duration", "2", "--out",
            "o_log", "--no-plots", "--sensor-log", "log.csv"],
    "identify": ["identify", "log.csv", "--robot", "prior.toml", "--out", "ident"],
    "excite": ["excite", "--robot", "prior.toml", "--out", "exc", "--duration", "4"],
    "compare": ["compare", "--study", "study.toml", "--out", "compare"],
    "adaptive": ["adaptive", "--study", "adaptive.toml", "--out", "adaptive"],
    "montecarlo": ["montecarlo", "--n", "2", "--duration", "1", "--scenario", "line",
                   "--workers", "2", "--out", "mc"],
    "robot": ["robot", "--study", "robot.toml", "--workers", "1", "--out", "robot"],
    "demo": ["demo", "--study", "demo.toml", "--out", "demo"],
    "audit": ["audit"],
    "calibrate": ["calibrate", "umbmark", "--robot", "hobby", "--out", "cal"],
}
#: PIL, where the cross compiler and QEMU are (its own test).
PIL = {"pil": ["pil", "--scenario", "hobby_circle_sensors", "--duration", "0.5", "--out",
               "o_pil"]}


#: The tiny inputs the commands read (written into the scratch folder first).
INPUTS = {
    "short.toml": 'base = "line"\nname = "short"\nduration = 1.0\n',
    "fall.toml": 'base = "line"\nname = "tilted"\nduration = 1.0\n[initial]\n'
                 'state = [0, 0, 0, 0.9, 0, 0, 0]\n',
    "study.toml": 'description = "two short runs"\nvariants = ["smc", "lqr"]\n'
                  'scenarios = ["short.toml", "fall.toml"]\n',
    "adaptive.toml": 'variants = ["smc", "fbfn"]\nboundary_layers = [1.0]\n'
                     '[comparison]\nscenarios = ["short.toml"]\n'
                     '[rate_sweep]\nscenarios = ["short.toml"]\nvariants = ["fbfn"]\n'
                     'multipliers = [1]\nboundary_layers = [1.0]\n'
                     '[rule_sweep]\nscenario = "short.toml"\n'
                     'variant = "fbfn:nominal_weight=1"\nrules = [9]\nmultipliers = [1]\n'
                     'boundary_layer = 1.0\n'
                     '[error_plots]\nscenarios = ["short.toml"]\nboundary_layers = [1.0]\n'
                     '[learned_plots]\nscenario = "short.toml"\nvariant = "fbfn"\n'
                     'multipliers = [1]\nboundary_layer = 1.0\n',
    "robot.toml": 'description = "two draws"\nscenarios = ["hobby_circle_sensors"]\n'
                  'variants = ["smc"]\nn = 2\nseed = 4\nsuccess_error = 0.05\n'
                  'duration = 1.0\n[draw]\nspread = 0.3\n',
    "demo.toml": 'description = "a tiny demo"\n[tracking]\nscenarios = ["short.toml"]\n'
                 'variants = ["", "lqr"]\njudged = []\nanimate = [""]\nlog_every = 10\n'
                 '[compare]\nstudy = "study.toml"\n[adaptive]\n'
                 '[[montecarlo]]\nout = "mc"\nn = 2\nduration = 0.5\n'
                 'scenario = "short.toml"\nvariants = ["smc"]\n',
}

DRIVER = textwrap.dedent("""
    import sys, warnings
    from pathlib import Path
    from sbtwr import cli
    from sbtwr.identify import excite
    from sbtwr.robot.files import ROBOT_DIR
    warnings.simplefilter("always")  # as loud as a library could be made: all shown
    for name, text in INPUTS.items():
        Path(name).write_text(text)
    # the logged robot as prior (identify's round trip is tests/test_identify.py's)
    Path("prior.toml").write_text(
        (ROBOT_DIR / "hobby.toml").read_text().split("\\n[source]")[0]
        + '\\n[sensors]\\ndelay = 0.001\\n'
        'imu = { mount = [0.0, 0.0, 0.07], gyro_bias = 0.0, accel_bias = 0.0 }\\n'
        'encoders = { counts_per_rev = 1920 }\\n[identify]\\nfree = ["cz"]\\nsegments = 2\\n'
        'segment_seconds = 0.5\\n')
    excite.BANDS, excite.SPEEDS = ((0.2, 2.0),), (0.3,)  # a small family of experiments
    for name, argv in COMMANDS.items():
        print(f"=== {name}", file=sys.stderr, flush=True)
        code = cli.main([*argv, "--quiet"] if argv[0] != "audit" else argv)
        sys.stdout.flush()
        sys.stderr.flush()
        print(f"=== {name} exit {code}", file=sys.stderr, flush=True)
""")


def _run(tmp_path, commands: dict) -> dict[str, list[str]]:
    """Run ``commands`` in one process; each one's stderr only sbtwr's own lines, exit 0/1."""
    proc = subprocess.run([sys.executable, "-c", f"COMMANDS = {commands!r}\n"
                           f"INPUTS = {INPUTS!r}\n{DRIVER}"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=1500)
    sections: dict[str, list[str]] = {}
    current = None
    for line in proc.stderr.splitlines():
        if line.startswith("=== "):
            current = line[4:].split(" exit ")[0]
            sections.setdefault(current, [])
            if " exit " in line:
                assert int(line.rsplit(" ", 1)[1]) in (0, 1), (current, sections[current])
        else:
            sections.setdefault(current, []).append(line)
    assert proc.returncode == 0 and set(sections) >= set(commands), proc.stderr[-3000:]
    for name, lines in sections.items():
        foreign = [ln for ln in lines if ln.strip() and not ln.startswith("sbtwr: ")]
        assert foreign == [], (name, foreign)
        assert not [ln for ln in lines if "Warning" in ln], (name, lines)
    return sections


@pytest.mark.slow  # every command, small, in one process: ~3 min on a loaded machine
@pytest.mark.tools("cc")
def test_no_command_writes_a_library_warning_to_stderr(tmp_path):
    sections = _run(tmp_path, COMMANDS)
    assert any("fell" in ln for ln in sections["fall"])  # the fall's own line is still there
    for out in ("ident/identify.json", "exc/excite.toml", "adaptive/adaptive.md",
                "robot/summary.json", "demo/index.html"):
        assert (tmp_path / out).is_file(), out  # each command did its work


@pytest.mark.slow
@pytest.mark.tools("cc", "make", *tools.CORTEX_M4F)
def test_pil_writes_no_library_warning_to_stderr(tmp_path):
    _run(tmp_path, PIL)
    assert (tmp_path / "o_pil" / "firmware.json").is_file()


def test_warnings_inside_a_command_are_recorded_not_printed(capfd):
    import warnings

    import numpy as np
    from sbtwr.core.errors import library_warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a filter outside does not leak in, nor out
        with library_warnings() as seen:
            for _ in range(3):  # once per place
                warnings.warn("a library's warning", UserWarning, stacklevel=1)
            with np.errstate(divide="warn"):
                np.float64(1.0) / np.float64(0.0)
        assert capfd.readouterr().err == ""
        assert [s.split(":")[0] for s in seen] == ["UserWarning", "RuntimeWarning"], seen
        with library_warnings(show=True):
            warnings.warn("shown with --debug", UserWarning, stacklevel=1)
    err = capfd.readouterr().err
    assert err.startswith("sbtwr: debug: UserWarning: shown with --debug (") and \
        err.count("\n") == 1

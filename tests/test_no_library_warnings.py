"""No library warning reaches stderr from a command (issue #19): matplotlib's (a fall's figures),
numpy's floating-point warnings, casadi's, scipy's. One process runs a command of each kind
(a run with figures, a fall, a measured run, its animation, a study, the Monte Carlo study with
a worker process, the audit, a calibration form); every line it writes to stderr (the file
descriptor, so C libraries' output counts too) is sbtwr's own."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

#: name -> argv of ``sbtwr`` (run in one process, in this order, in a scratch folder).
COMMANDS = {
    "simulate": ["simulate", "--scenario", "line", "--duration", "1", "--out", "o_line"],
    "fall": ["simulate", "--scenario", "line", "--duration", "1", "--out", "o_fall", "--set",
             "initial.state=[0, 0, 0, 0.9, 0, 0, 0]"],
    "measured": ["simulate", "--scenario", "circle_sensors", "--duration", "1", "--out",
                 "o_measured", "--figure-format", "png,svg"],
    "animate": ["animate", "o_measured", "--format", "gif", "--fps", "5"],
    "compare": ["compare", "--study", "study.toml", "--out", "compare"],
    "montecarlo": ["montecarlo", "--n", "2", "--duration", "1", "--scenario", "line",
                   "--workers", "2", "--out", "mc"],
    "audit": ["audit"],
    "calibrate": ["calibrate", "umbmark", "--robot", "hobby", "--out", "cal"],
}

DRIVER = textwrap.dedent("""
    import sys, warnings
    from pathlib import Path
    from sbtwr import cli
    warnings.simplefilter("always")  # as loud as a library could be made: all shown
    Path("short.toml").write_text('base = "line"\\nname = "short"\\nduration = 1.0\\n')
    Path("fall.toml").write_text(
        'base = "line"\\nname = "tilted"\\nduration = 1.0\\n[initial]\\n'
        'state = [0, 0, 0, 0.9, 0, 0, 0]\\n')
    Path("study.toml").write_text(
        'description = "two short runs"\\nvariants = ["smc", "lqr"]\\n'
        'scenarios = ["short.toml", "fall.toml"]\\n')
    for name, argv in COMMANDS.items():
        print(f"=== {name}", file=sys.stderr, flush=True)
        code = cli.main([*argv, "--quiet"] if argv[0] != "audit" else argv)
        sys.stdout.flush()
        sys.stderr.flush()
        print(f"=== {name} exit {code}", file=sys.stderr, flush=True)
""")


@pytest.mark.slow  # eight commands in one process: ~1.5 min on a loaded machine
@pytest.mark.tools("cc")
def test_no_command_writes_a_library_warning_to_stderr(tmp_path):
    proc = subprocess.run([sys.executable, "-c", f"COMMANDS = {COMMANDS!r}\n{DRIVER}"],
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
    assert proc.returncode == 0 and set(sections) >= set(COMMANDS), proc.stderr[-3000:]
    for name, lines in sections.items():
        foreign = [ln for ln in lines if ln.strip() and not ln.startswith("sbtwr: ")]
        assert foreign == [], (name, foreign)
        assert not [ln for ln in lines if "Warning" in ln], (name, lines)
    assert any("fell" in ln for ln in sections["fall"])  # the fall's own line is still there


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

"""Results folders as transactions (``sbtwr.results.export``): a user's files are never deleted,
an interruption leaves the previous complete results or the new ones, one writer per folder,
forms are the user's, a demo folder is replaced only with --force; corrupt or truncated result
files give one-line errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from sbtwr.core.errors import InputError
from sbtwr.results import export, lock
from sbtwr.results import result as results
from test_cli import run


def _marker(folder) -> dict:
    return json.loads((folder / export.MARKER).read_text())


def _write(folder, files: dict[str, str], **kw) -> None:
    with export.results_dir(folder, **kw) as tmp:
        for rel, text in files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_text(text)


def test_a_file_the_user_drops_in_during_a_run_is_not_listed_nor_deleted(tmp_path):
    out = tmp_path / "r"
    _write(out, {"a.txt": "1", "sub/b.txt": "2"})
    with export.results_dir(out) as tmp:
        assert tmp != out and tmp.parent == out.parent  # written beside the target
        (tmp / "a.txt").write_text("new")
        (out / "my_notes.txt").write_text("mine")  # during the run, into the target
    m = _marker(out)
    assert m["complete"] is True and m["files"] == ["a.txt"]
    assert not (out / "sub").exists()  # the previous run's file and the folder it left empty
    _write(out, {"c.txt": "3"})
    assert (out / "my_notes.txt").read_text() == "mine" and not (out / "a.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # no lock, no temporary left


@pytest.mark.parametrize("error", [KeyboardInterrupt, RuntimeError])
def test_an_interrupted_or_failed_run_leaves_the_previous_results(tmp_path, error):
    out = tmp_path / "r"
    _write(out, {"metrics.json": "old"})
    with pytest.raises(error), export.results_dir(out) as tmp:
        (tmp / "metrics.json").write_text("new, half")
        raise error
    assert (out / "metrics.json").read_text() == "old"
    assert _marker(out) == {**_marker(out), "complete": True, "files": ["metrics.json"]}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_a_commit_cut_short_is_never_trusted_and_the_next_run_cleans_it(tmp_path, monkeypatch):
    out = tmp_path / "r"
    _write(out, {"old.txt": "o", "keep.txt": "k"})
    real = os.replace
    calls = []

    def dying(src, dst):  # the process dies (SIGKILL, power) after two moves
        calls.append(dst)
        if len(calls) == 3:
            raise SystemExit("killed")
        real(src, dst)

    monkeypatch.setattr(export.os, "replace", dying)
    with pytest.raises(SystemExit):
        _write(out, {"new1.txt": "1", "new2.txt": "2", "new3.txt": "3"})
    monkeypatch.setattr(export.os, "replace", real)
    m = _marker(out)
    assert m["complete"] is False and {"old.txt", "new1.txt", "new3.txt"} <= set(m["files"])
    with pytest.raises(InputError, match=r"incomplete results .*run it again$"):
        export.check_complete(out)
    with pytest.raises(InputError, match="incomplete results"):
        results.load(out)
    _write(out, {"x.txt": "x"})
    assert sorted(p.name for p in out.iterdir()) == [export.MARKER, "x.txt"]


def test_sigint_during_the_commit_is_held_until_it_ends(tmp_path, monkeypatch):
    import signal

    out = tmp_path / "r"
    real = os.replace

    def replace_and_signal(src, dst):
        real(src, dst)
        if str(dst).endswith("a.txt"):
            signal.raise_signal(signal.SIGINT)  # Ctrl-C in the middle of the moves

    monkeypatch.setattr(export.os, "replace", replace_and_signal)
    with pytest.raises(KeyboardInterrupt):
        _write(out, {"a.txt": "1", "b.txt": "2"})
    assert _marker(out)["complete"] is True and (out / "b.txt").read_text() == "2"


def test_sigint_during_the_cleanup_still_removes_the_lock(tmp_path, monkeypatch):
    """Ctrl-C landing in the cleanup after the commit (the SIGINT test found it once in 10
    runs: the lock left beside the folder): the cleanup runs whole, then the interrupt."""
    import signal

    out = tmp_path / "r"
    real = export.shutil.rmtree

    def rmtree_and_signal(path, *args, **kw):
        if (out / export.MARKER).exists():  # committed: Ctrl-C as the temporary folder goes
            signal.raise_signal(signal.SIGINT)
        real(path, *args, **kw)

    monkeypatch.setattr(export.shutil, "rmtree", rmtree_and_signal)
    with pytest.raises(KeyboardInterrupt):
        _write(out, {"a.txt": "1"})
    assert _marker(out)["complete"] is True and (out / "a.txt").read_text() == "1"
    assert not lock.lock_path(out).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # nor the temporary folder


def test_a_second_writer_is_refused_naming_the_first_ones_pid(tmp_path, capsys):
    out = tmp_path / "outer" / "r"
    _write(out.parent, {"old.txt": "o"})  # a results folder around the locked one
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock.lock_path(out).write_text(json.dumps({"pid": other.pid, "command": "demo"}))
        code, _, err = run(capsys, "simulate", "--scenario", "line", "--duration", "0.1",
                                "--out", out, "--no-plots")
        assert code == 2 and err.count("\n") == 1 and f"(pid {other.pid})" in err, err
        inner = out / "circle"
        code, _, err = run(capsys, "simulate", "--scenario", "line", "--duration", "0.1",
                           "--out", inner, "--no-plots")  # nested in the locked folder
        assert code == 2 and f"inside {out}" in err and f"(pid {other.pid})" in err, err
        code, _, err = run(capsys, "simulate", "--scenario", "line", "--duration", "0.1",
                           "--out", out.parent, "--no-plots")  # around it
        assert code == 2 and f"around {out}" in err, err
    finally:
        other.kill()
        other.wait()
    # its pid is gone now: a stale lock, taken over
    code, _, err = run(capsys, "simulate", "--scenario", "line", "--duration", "0.1",
                       "--out", out, "--no-plots")
    assert code in (0, 1), err
    assert _marker(out)["complete"] and not lock.lock_path(out).exists()


def test_a_demo_folder_is_replaced_by_simulate_only_with_force(tmp_path, capsys):
    out = tmp_path / "results"
    _write(out, {"index.html": "<p>demo</p>", "circle/metrics.json": "{}"}, command="demo")
    args = ("simulate", "--scenario", "line", "--duration", "0.1", "--out", out, "--no-plots")
    code, _, err = run(capsys, *args)
    assert code == 2 and "holds the results of `sbtwr demo`; pass --force" in err
    assert (out / "index.html").is_file()
    code, _, err = run(capsys, *args, "--force")
    assert code in (0, 1) and not (out / "index.html").exists()
    assert _marker(out)["command"] == "simulate"


def test_forms_are_the_users_never_listed_never_overwritten(tmp_path):
    out = tmp_path / "cal"
    with export.results_dir(out) as tmp:
        (tmp / "report.md").write_text("r")
        assert export.write_form(tmp, "measured.toml", "speed = 0  # fill in\n") == (
            out / "measured.toml")
    assert _marker(out)["files"] == ["report.md"]
    (out / "measured.toml").write_text("speed = 1.25\n")  # the user fills it in
    with export.results_dir(out) as tmp:
        export.write_form(tmp, "measured.toml", "speed = 0  # fill in\n")
    assert (out / "measured.toml").read_text() == "speed = 1.25\n"
    assert not (out / "report.md").exists() and _marker(out)["files"] == []


def test_nested_parts_of_a_run_are_committed_with_it(tmp_path):
    out = tmp_path / "demo"
    with export.results_dir(out, command="demo") as tmp:
        with export.results_dir(tmp / "circle") as sub:
            (sub / "metrics.json").write_text("{}")
        (tmp / "index.html").write_text("i")
        assert not out.exists()  # nothing in place before the end
    assert _marker(out)["files"] == ["circle/.sbtwr-results", "circle/metrics.json",
                                     "index.html"]
    assert _marker(out / "circle") == {**_marker(out / "circle"), "command": "demo",
                                       "files": ["metrics.json"], "complete": True}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    from sbtwr import run_scenario
    from sbtwr.scenario import scenarios

    out = tmp_path_factory.mktemp("saved") / "line"
    res = run_scenario(scenarios.load("line").updated({"duration": 0.5}))
    with export.results_dir(out, command="simulate") as tmp:
        res.save(tmp, plots=False)
    return out, res


def _corrupt(src, dst, how: str):
    dst.mkdir()
    data = (src / "timeseries.npz").read_bytes()
    if how == "truncated":
        data = data[: len(data) * 4 // 5]
    elif how == "flipped":  # the bytes of a compressed member changed
        with zipfile.ZipFile(src / "timeseries.npz") as z:
            info = z.getinfo("x.npy")
        extra = int.from_bytes(data[info.header_offset + 28:info.header_offset + 30], "little")
        at = info.header_offset + 30 + len(info.filename) + extra + 16  # inside the deflate data
        data = data[:at] + bytes(b ^ 0x5A for b in data[at:at + 64]) + data[at + 64:]
    else:
        data = b"not a zip at all"
    (dst / "timeseries.npz").write_bytes(data)
    for name in (export.MARKER, "metrics.json"):
        (dst / name).write_text((src / name).read_text())


@pytest.mark.parametrize("how", ["truncated", "flipped", "garbage"])
def test_corrupt_result_files_give_one_line_errors_everywhere(saved, tmp_path, capsys, how):
    src, _ = saved
    bad = tmp_path / "bad"
    _corrupt(src, bad, how)
    with pytest.raises(InputError, match=r"timeseries\.npz.*(truncated or corrupt)") as err:
        results.load(bad)
    assert "\n" not in str(err.value)
    code, _, stderr = run(capsys, "animate", bad)
    assert code == 2 and stderr.count("\n") == 1 and "truncated or corrupt" in stderr, stderr
    from sbtwr.results import html

    page = html.write(tmp_path, "t").read_text()  # the index names it, and does not fail
    assert "truncated or corrupt" in page


def test_animate_on_a_missing_folder_says_it_does_not_exist(tmp_path, capsys):
    code, _, err = run(capsys, "animate", tmp_path / "nonesuch")
    assert code == 2 and "does not exist" in err and err.count("\n") == 1


def test_series_are_float32_and_time_float64(saved):
    out, res = saved
    with np.load(out / "timeseries.npz") as z:
        assert z["t"].dtype == np.float64 and z["x"].dtype == np.float32
        assert np.array_equal(z["t"], res.t)
        np.testing.assert_allclose(z["x"], res.x, rtol=1e-6, atol=1e-7)
    back = results.load(out)
    assert back.x.dtype == np.float64 and "x=" not in repr(back)


def _snapshot(folder) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


#: Moments [s] after the start of `sbtwr simulate` at which Ctrl-C is sent (unless the run
#: has finished): on the idle machine (0.45 s to the end of the loop, 3.0 s in all) the
#: start-up and the scenario's loading, the figures three times, after the commit; on a
#: loaded one the later ones land in the figures and the commit. Each outcome is checked
#: whatever stage it hit.
MOMENTS = (0.3, 0.8, 1.6, 2.6, 4.0)


def _sigint_default() -> None:
    """In the child before it runs: SIGINT as a command started from a shell has it (pytest
    run in the background or under nohup passes SIGINT on ignored, and Python keeps it so)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


# Also without a C compiler (CI's Python-only pass): the loop in CasADi's VM checks for Ctrl-C
# after every step (runtime/sim/loop.py, interruptible).
def test_sigint_at_several_moments_leaves_old_or_new_results_and_exits_130(tmp_path, capsys):
    """Ctrl-C (SIGINT) into a folder that holds complete results and a user's notes: exit 130
    within 2 s, the previous results intact (or, once the run has finished, the new ones);
    never a mix, never the notes lost, nothing left beside the folder."""
    import signal

    old = tmp_path / "old"
    code, _, err = run(capsys, "simulate", "--scenario", "line", "--duration", "0.2", "--out",
                       old, "--no-plots")
    assert code in (0, 1), err
    outcomes = []
    for i, delay in enumerate(MOMENTS):
        out = tmp_path / f"r{i}"
        out.mkdir()
        for rel, data in _snapshot(old).items():
            (out / rel).write_bytes(data)
        (out / "my_notes.txt").write_text("mine")
        before = _snapshot(out)
        proc = subprocess.Popen([sys.executable, "-m", "sbtwr", "simulate", "--scenario",
                                 "circle", "--duration", "20", "--out", str(out), "--quiet"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path,
                                env={**os.environ, "PYTHONFAULTHANDLER": "1"},
                                preexec_fn=_sigint_default)
        try:  # Ctrl-C at the moment, unless the run has finished by then
            proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            pass
        sent = proc.poll() is None
        # committed already: the new marker is in place (the run then only prints and exits)
        committed = (out / export.MARKER).read_bytes() != before[export.MARKER]
        proc.send_signal(signal.SIGINT)
        try:
            _, stderr = proc.communicate(timeout=2.0)  # the brief allows 2 s (0.5 s idle)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGABRT)  # the faulthandler prints where it is
            _, stderr = proc.communicate()
            pytest.fail(f"Ctrl-C at {delay} s: still running 2 s later, in\n"
                        f"{stderr.decode(errors='replace')[-3000:]}")
        m = _marker(out)
        assert m["complete"] is True and (out / "my_notes.txt").read_text() == "mine"
        assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
        # 130 with one line, or death by SIGINT (-2, which a shell reports as 130 too: while
        # the command starts, before it writes anything, cli.main lets SIGINT end it at once)
        if proc.returncode in (130, -signal.SIGINT):
            said = [line for line in stderr.splitlines()  # the VM's warning aside
                    if not line.startswith(b"sbtwr: warning: no C compiler")]
            assert b"Traceback" not in stderr and len(said) <= 1, stderr
            assert proc.returncode == -signal.SIGINT or b"sbtwr: interrupted" in stderr
            if _snapshot(out) == before:
                outcomes.append("previous")
                continue
        else:  # finished: before the Ctrl-C, or after its commit (as the interpreter shuts
            # down it runs no Python that could raise KeyboardInterrupt): never before
            assert proc.returncode in (0, 1) and (not sent or committed), \
                (delay, proc.returncode, stderr)
            assert b"Traceback" not in stderr, stderr
        # the new results, complete: exactly the marker's files and the user's notes
        assert set(_snapshot(out)) == {*m["files"], export.MARKER, "my_notes.txt"}
        assert results.load(out).t[-1] == pytest.approx(20.0)
        outcomes.append("new")
    assert "previous" in outcomes, outcomes  # at least one interrupt landed inside the run

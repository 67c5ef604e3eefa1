"""(g) generated/ is pure, reproducible and complete, and every text file says it is generated.

One derivation per session (``derivation``, ~25 s): ``python -m derive`` (what ``make derive``
runs) into a temporary directory, with every C tool hidden from PATH (the cross and host
compilers, QEMU, clang, cppcheck, valgrind, make: ``.ci/path-without-tools``) and every file it
opens, directory it lists and process it starts recorded by an audit hook
(``trace_hook/sitecustomize.py``; reads and listings inside the Python installation are left out
there, opens for writing are recorded everywhere). From that one run: the output is
byte-identical to the committed generated/, no program other than Python itself was started,
nothing was opened for writing outside the output directory (bytecode caches aside), and every
file of the project the derivation read is hashed in MANIFEST.json.

The traced run's output and trace are kept in the build cache under ``derivation_key``: a
second ``make test`` with nothing changed that the derivation depends on checks the same
result without deriving again (``SBTWR_TEST_NO_CACHE=1`` derives anyway; a fresh machine, as
CI's, always derives).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import tree_parts
from sbtwr.core.artifacts import generated_dir
from sbtwr.core.cache import cache_dir, new_tmp_dir, publish, sha256

ROOT = Path(__file__).resolve().parent.parent
HOOK = Path(__file__).resolve().parent / "trace_hook"
PATH_WITHOUT_TOOLS = ROOT / ".ci" / "path-without-tools"
#: Hidden from the derivation besides every C tool (``--host-compilers``): the rest of a build.
BUILD_TOOLS = ("cpp*", "ld", "ld.*", "as", "make", "ninja")

pytestmark = pytest.mark.xdist_group("derive")  # one worker derives, once


@dataclass(frozen=True)
class Derivation:
    out: Path
    trace: list[dict]
    path: str  # the PATH it ran with


#: `make derive` takes ~25 s alone, a few times that on a loaded machine; past this it is stuck.
DERIVE_TIMEOUT_S = 900


def _trace(tmp: Path, argv: list[str], path: str | None = None) -> tuple[list[dict], str]:
    """Run ``argv`` from the project root under the audit hook: (records, stderr)."""
    log = tmp / "trace.jsonl"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHASHSEED", "PYTHONPATH")}
    env.update(PYTHONPATH=str(HOOK), SBTWR_TRACE=str(log),
               SBTWR_TRACE_SKIP=os.pathsep.join(map(str, _python_dirs())),
               **({"PATH": path} if path else {}))
    try:
        proc = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True,
                              check=False, timeout=DERIVE_TIMEOUT_S)
    except subprocess.TimeoutExpired as err:
        out = err.stdout.decode() if isinstance(err.stdout, bytes) else err.stdout or ""
        pytest.fail(f"{' '.join(argv[1:])} did not finish in {DERIVE_TIMEOUT_S} s; its stages "
                    f"so far:\n{out[-2000:]}", pytrace=False)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return [json.loads(line) for line in log.read_text().splitlines()], proc.stderr


@pytest.fixture(scope="module")
def derivation(tmp_path_factory) -> Derivation:
    base = tmp_path_factory.mktemp("derive")
    path = subprocess.run([str(PATH_WITHOUT_TOOLS), "--host-compilers", str(base / "bin"),
                           *BUILD_TOOLS],
                          capture_output=True, text=True, check=True).stdout.strip()
    out = base / "generated"
    entry = cache_dir() / "test-derivations" / derivation_key(ROOT)[:24]
    if (entry / "trace.json").is_file() and not os.environ.get("SBTWR_TEST_NO_CACHE"):
        shutil.copytree(entry / "generated", out)
        cached = json.loads((entry / "trace.json").read_text())
        return Derivation(out, _rebased(cached["trace"], cached["base"], str(base)), path)
    # PYTHONHASHSEED is unset: derive must pin it itself (it re-executes; the hook follows).
    records, _ = _trace(base, [sys.executable, "-m", "derive", "--out", str(out)], path)
    tmp = new_tmp_dir()
    shutil.copytree(out, tmp / "generated")
    (tmp / "trace.json").write_text(json.dumps({"base": str(base), "trace": records}))
    publish(tmp, entry)
    return Derivation(out, records, path)


def derivation_key(root: Path) -> str:
    """What the traced derivation's result depends on: every file (name and bytes) under the
    folders its inputs live in (MANIFEST.json's: derive/ and templates/; a file added there
    counts, read or not), this harness, where the project and the interpreter are (the trace
    records paths), the interpreter's and every installed distribution's version (the Python
    installation is all it reads besides, as the trace shows). A cached
    result is the one a run would give again: the derivation is deterministic (its output is
    compared byte for byte with the committed one, which was written by another run)."""
    inputs = json.loads((root / "generated" / "MANIFEST.json").read_text())["data"]["inputs"]
    tops = {"derive", "templates"} | {rel.split("/")[0] for rel in inputs}
    harness = [Path(__file__), PATH_WITHOUT_TOOLS, *sorted(HOOK.glob("*.py"))]
    dists = sorted(f"{d.metadata['Name']}=={d.version}" for d in importlib.metadata.distributions())
    # the trace names the project's folder and the interpreter: a clone elsewhere is another
    return sha256("test-derivation-v2", str(root), sys.executable, sys.version,
                  "\n".join(dists), *tree_parts(root, sorted(tops)),
                  *[part for p in harness for part in (p.name, p.read_bytes())])


def _rebased(records: list[dict], old: str, new: str) -> list[dict]:
    """A cached trace's records with the paths under the old run's folder moved to ``new``."""
    def move(value):
        if isinstance(value, list):
            return [move(v) for v in value]
        return new + value[len(old):] if isinstance(value, str) and value.startswith(old) \
            else value

    return [{k: move(v) for k, v in rec.items()} for rec in records]


def _tree(root: Path) -> dict[str, bytes]:
    # build/ directories are outputs (make -C generated/c/example), git-ignored
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*"))
            if p.is_file() and "build" not in p.relative_to(root).parts}


def _python_dirs() -> list[Path]:
    """Where the interpreter's own files are: the standard library and the site-packages."""
    dirs = {sysconfig.get_path(k) for k in ("stdlib", "platstdlib", "purelib", "platlib")}
    dirs |= {p for p in sys.path if p.endswith(".zip")}
    return [Path(d) for d in dirs if d]


def _within(path: Path, roots: list[Path]) -> bool:
    return any(path == r or path.is_relative_to(r) for r in roots)


def _bytecode(path: Path) -> bool:
    """Python's own bytecode cache (``p/__pycache__/m.cpython-311.pyc``, and the temporary
    ``.pyc.<n>`` it writes first)."""
    return path.parent.name == "__pycache__" and ".pyc" in path.name


def _source_of(path: Path) -> Path:
    """The source of a module's bytecode (``p/__pycache__/m.cpython-311.pyc`` -> ``p/m.py``)."""
    if _bytecode(path):
        return path.parent.parent / (path.name.split(".")[0] + ".py")
    return path


def _writes(rec: dict) -> bool:
    if rec["mode"] is not None:
        return any(c in rec["mode"] for c in "wax+")
    return bool(rec["flags"] & (os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC))


def undeclared_accesses(records: list[dict], inputs: set[str], outputs: list[Path]) -> list[str]:
    """What a traced run touched beyond its declared inputs (project files relative to ROOT),
    its outputs and the Python installation: files opened for writing anywhere but the outputs
    (bytecode caches aside), files read outside the Python installation, directories listed."""
    python = _python_dirs()
    input_roots = [ROOT / top for top in {rel.split("/")[0] for rel in inputs}]
    bad = []
    for rec in records:
        if rec["event"] not in ("open", "os.listdir", "os.scandir") or rec["path"] is None:
            continue
        path = Path(rec["path"])
        if _within(path, outputs) or path == HOOK:
            continue
        if rec["event"] != "open":
            if path != ROOT and not _within(path, input_roots + python):
                bad.append(f"lists {path}")
            continue
        writes = _writes(rec)
        if writes and not _bytecode(path):  # importing may refresh the bytecode cache
            bad.append(f"writes {path}")
        elif writes or _within(path, python):
            continue
        elif not path.is_relative_to(ROOT):
            bad.append(f"opens {path} (outside the project and the Python installation)")
        elif _source_of(path).relative_to(ROOT).as_posix() not in inputs:
            bad.append(f"reads {path.relative_to(ROOT)} (not in MANIFEST.json's inputs)")
    return sorted(set(bad))


def test_make_derive_reproduces_generated_byte_for_byte(derivation):
    """...with no compiler, emulator, cppcheck or valgrind on PATH."""
    assert subprocess.run(["sh", "-c", "command -v arm-none-eabi-gcc gcc cc clang cppcheck "
                           "qemu-system-arm valgrind"], env={"PATH": derivation.path},
                          capture_output=True, check=False).stdout == b""
    committed, fresh = _tree(generated_dir()), _tree(derivation.out)
    assert sorted(committed) == sorted(fresh)
    changed = [k for k in committed if committed[k] != fresh[k]]
    assert not changed, f"make derive would change: {changed}"


def test_derive_starts_no_program_but_python(derivation):
    """The only process event is derive re-executing itself with a fixed hash seed; nothing
    compiled is loaded (``ctypes.dlopen`` only of the Python installation's libraries)."""
    events = [r for r in derivation.trace if r["event"] not in ("open", "os.listdir",
                                                                  "os.scandir")]
    execs = [r for r in events if r["event"] == "os.exec"]
    assert [(r["path"], r["argv"][1:3], r["hashseed"]) for r in execs] == [
        (sys.executable, ["-m", "derive"], "0")], execs
    others = [r for r in events if r["event"] not in ("os.exec", "ctypes.dlopen")]
    assert not others, others
    for r in events:
        if r["event"] == "ctypes.dlopen" and r["args"] != "(None,)":
            assert any(str(d) in r["args"] for d in _python_dirs()), r


def test_manifest_hashes_every_file_derive_reads(derivation):
    manifest = json.loads((derivation.out / "MANIFEST.json").read_text())["data"]
    inputs = manifest["inputs"]
    bad = undeclared_accesses(derivation.trace, set(inputs),
                              [derivation.out, derivation.out.with_name("generated.tmp")])
    assert not bad, bad
    read = {_source_of(Path(r["path"])) for r in derivation.trace
            if r["event"] == "open" and r["path"] and Path(r["path"]).is_relative_to(ROOT)}
    assert {ROOT / "derive" / "pipeline.py", ROOT / "templates" / "c" / "_body.c.j2"} <= read
    for rel, digest in inputs.items():  # and the hashes are those of the files
        assert hashlib.sha256((ROOT / rel).read_bytes()).hexdigest() == digest, rel


def test_the_trace_sees_reads_writes_and_listings(tmp_path):
    """The check above can fail: a read of a project file outside the inputs, a write into the
    project, a write into the Python installation, a listing of another folder and a read
    outside are all reported; a read inside the Python installation is not even recorded."""
    site = Path(sysconfig.get_path("purelib"))
    code = ("import os; open('README.md').read(); open('derive/audit/paper.py').read(); "
            "os.listdir('runtime'); open('/etc/passwd').read(); open(os.__file__).read(); "
            f"open({str(tmp_path / 'ok.txt')!r}, 'w').write('x'); "
            "open('derive/audit/paper.py', 'a').close()\n"  # opened for writing, left unchanged
            f"try: open({str(site / 'sbtwr-no-such-dir' / 'x')!r}, 'w')\n"  # fails, yet audited
            "except OSError: pass")
    records, _ = _trace(tmp_path, [sys.executable, "-c", code])
    bad = undeclared_accesses(records, {"derive/audit/paper.py"}, [tmp_path])
    assert sorted(b.split()[0] for b in bad) == ["lists", "opens", "reads", "writes", "writes"]
    assert {b.split()[1] for b in bad} == {
        str(ROOT / "runtime"), "/etc/passwd", "README.md",
        str(ROOT / "derive" / "audit" / "paper.py"),
        str(site / "sbtwr-no-such-dir" / "x")}, bad
    assert not [r for r in records if r.get("path") == os.path.abspath(os.__file__)]


def test_text_files_have_headers():
    for path in generated_dir().rglob("*"):
        if not path.is_file() or path.suffix == ".casadi":
            continue
        head = path.read_text()[:400]
        if path.suffix == ".json":
            header = json.loads(path.read_text())["_generated"]
            assert header.startswith("Generated by `make derive`"), path
        else:
            assert "Generated by `make derive`" in head, path


def test_manifest_lists_every_output():
    data = json.loads((generated_dir() / "MANIFEST.json").read_text())["data"]
    files = {p.relative_to(generated_dir()).as_posix() for p in generated_dir().rglob("*")
             if p.is_file()} - {"MANIFEST.json"}
    assert set(data["outputs"]) == files


def test_if_stale_detects_changes(derivation):
    from sbtwr.derive.__main__ import is_fresh

    assert is_fresh(derivation.out)[0]
    victim = derivation.out / "equations.md"
    original = victim.read_bytes()
    victim.write_bytes(original + b"x")
    try:
        fresh, why = is_fresh(derivation.out)
        assert not fresh and "equations.md" in why
    finally:
        victim.write_bytes(original)


def test_the_derivation_key_sees_every_file_of_the_input_folders(tmp_path):
    """The cached derivation is used only while nothing it depends on changed: an edit, a new
    file (read or not) or a rename in derive/ or templates/ changes the key, and so does the
    same tree in another folder (a clone: the trace records paths); a file elsewhere (a test,
    the README, runtime/) and a bytecode cache do not."""
    root = tmp_path / "p"
    (root / "generated").mkdir(parents=True)
    (root / "generated" / "MANIFEST.json").write_text(json.dumps(
        {"data": {"inputs": {"derive/a.py": "0", "templates/c/t.j2": "0"}}}))
    for rel in ("derive/a.py", "templates/c/t.j2", "runtime/r.py", "README.md"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(rel)
    key = derivation_key(root)
    assert derivation_key(root) == key
    (root / "runtime" / "r.py").write_text("edited")
    (root / "README.md").write_text("edited")
    (root / "derive" / "__pycache__").mkdir()
    (root / "derive" / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"\0")
    assert derivation_key(root) == key
    keys = {key}
    for change in (lambda: (root / "derive" / "a.py").write_text("edited"),
                   lambda: (root / "templates" / "c" / "new.j2").write_text(""),
                   lambda: (root / "templates" / "c" / "new.j2").rename(
                       root / "templates" / "c" / "other.j2")):
        change()
        keys.add(derivation_key(root))
    assert len(keys) == 4
    shutil.copytree(root, tmp_path / "clone")  # the same files elsewhere: paths in the trace
    assert derivation_key(tmp_path / "clone") not in keys

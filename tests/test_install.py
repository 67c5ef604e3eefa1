"""`pip install <clone>` gives a working `sbtwr` that ships its data and nothing else.

The slow test installs the project (not editable) from a copy of the checkout's files (what a
clone holds: tracked and untracked-but-not-ignored files) into a fresh venv. The build runs in
pip's isolated build environment (setuptools from the index or pip's cache); the dependencies
are not installed again (``--no-deps``): the fresh venv sees the project venv's site-packages
through a ``.pth`` line, which makes them importable without processing that directory's
``.pth`` files, so the project's editable install stays invisible. From another directory,
``import sbtwr`` must come from the fresh venv, load a generated function and find its
generated/ there; the ``sbtwr`` command must simulate.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: Data folders shipped in the package (source folder -> folder inside site-packages/).
DATA = {"generated": "sbtwr/generated", "templates": "sbtwr/templates",
        "runtime/scenario/bundled": "sbtwr/scenario/bundled",
        "runtime/studies/designs": "sbtwr/studies/designs",
        "runtime/sim/csrc": "sbtwr/sim/csrc", "runtime/host_c/csrc": "sbtwr/host_c/csrc",
        "runtime/target": "sbtwr/target", "runtime/robot/robots": "sbtwr/robot/robots"}


def clone_files() -> list[str]:
    """The checkout's files as a clone would have them (tracked, or new and not ignored)."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return sorted(f for f in out.split("\0") if f and (ROOT / f).is_file())


def _setuptools() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_folder_of_the_package_is_listed_in_pyproject():
    """setuptools ships a folder only if it is listed in `packages` (data folders too)."""
    cfg = _setuptools()
    mapping = sorted(cfg["package-dir"].items(), key=lambda kv: -len(kv[1]))
    expected = set()
    for f in clone_files():
        folder = str(Path(f).parent)
        for package, source in mapping:
            if folder == source or folder.startswith(source + "/"):
                rest = folder[len(source):].strip("/")
                expected.add(package + ("." + rest.replace("/", ".") if rest else ""))
                break
    assert expected == set(cfg["packages"]), (
        f"missing: {sorted(expected - set(cfg['packages']))}, "
        f"not a folder: {sorted(set(cfg['packages']) - expected)}")


@pytest.mark.slow
def test_pip_install_from_a_clone_works_from_anywhere(tmp_path):
    src = tmp_path / "clone"
    for f in clone_files():
        (src / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, src / f)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path("
                                "'purelib'))"], capture_output=True, text=True,
                               check=True).stdout.strip())
    deps = {sysconfig.get_path("purelib"), sysconfig.get_path("platlib")}
    (site / "_sbtwr_test_deps.pth").write_text("".join(f"{d}\n" for d in sorted(deps)))
    before = set(os.listdir(site))
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install",
                           "--quiet", "--no-deps", str(src)], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]

    # nothing but sbtwr lands in site-packages
    added = set(os.listdir(site)) - before - {"__pycache__"}
    assert added == {"sbtwr", "sbtwr-0.1.0.dist-info"}, added
    installed = site / "sbtwr"
    assert (installed / "derive" / "__init__.py").is_file()
    # every data file, byte for byte
    files = clone_files()
    for folder, target in DATA.items():
        ours = [f for f in files if f.startswith(folder + "/")]
        assert ours, folder
        for f in ours:
            copy = site / target / f[len(folder) + 1:]
            assert copy.is_file() and copy.read_bytes() == (ROOT / f).read_bytes(), f

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SBTWR_GENERATED")}
    probe = ("import json, sbtwr, sbtwr.core.artifacts as a; f = a.function('smc'); "
             "print(json.dumps([sbtwr.__file__, str(a.generated_dir()), f.name(), f.n_in()]))")
    proc = subprocess.run([str(py), "-c", probe], cwd=elsewhere, env=env, capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    where, generated, name, n_in = json.loads(proc.stdout)
    assert Path(where) == installed / "__init__.py"
    assert Path(generated) == installed / "generated"
    assert name == "smc" and n_in > 0

    out = tmp_path / "results"
    proc = subprocess.run([str(venv / "bin" / "sbtwr"), "simulate", "--scenario", "circle",
                           "--duration", "2", "--out", str(out)], cwd=elsewhere, env=env,
                          capture_output=True, text=True, check=False)
    # 0: every target met; 1: completed but a target missed (2 s is too short for the circle's)
    assert proc.returncode in (0, 1) and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed" and metrics["duration_s"] == 2.0
    assert Path(metrics["source"]).is_relative_to(installed / "scenario" / "bundled")

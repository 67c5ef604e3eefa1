""".ci/system-packages (what `make test` and CI install) and .ci/path-without-tools (how CI
hides the C tools), run against stand-ins for id, sudo, dpkg-query, apt-cache and apt-get
that log their calls: they install only with rights, never ask, never fail `make test`."""

from __future__ import annotations

import os
import shlex
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / ".ci" / "system-packages"
HIDE = ROOT / ".ci" / "path-without-tools"
PACKAGES = ["gcc", "libc6-dev", "cmake", "gcc-arm-none-eabi", "libnewlib-arm-none-eabi",
            "qemu-system-arm", "clang", "libclang-rt-18-dev", "cppcheck", "valgrind",
            "chromium"]


def _stub(bin_dir: Path, name: str, body: str) -> None:
    path = bin_dir / name
    path.write_text(f"#!/bin/sh\necho \"{name} $*\" >> \"$STUB_LOG\"\n{body}\n")
    path.chmod(0o755)


def _run(tmp: Path, *, uid: int, sudo: str | None, installed: set[str], apt_ok: bool = True,
         os_id: str = "ubuntu", args: tuple[str, ...] = (), extra_env: dict | None = None
         ) -> tuple[subprocess.CompletedProcess, list[str]]:
    bin_dir = tmp / "bin"
    bin_dir.mkdir()
    log = tmp / "log"
    log.touch()
    _stub(bin_dir, "id", f"echo {uid}")
    if sudo is not None:  # "ok": passwordless; "password": -n fails
        _stub(bin_dir, "sudo", 'if [ "$1" = -n ] && [ "$2" = true ]; then exit '
              f'{0 if sudo == "ok" else 1}; fi; [ "$1" = -n ] && shift; exec "$@"')
    cases = "|".join(sorted(installed)) or "-"
    status = ('case "$*" in *Version*) version=yes;; esac; for a; do :; done; '
              f'case "$a" in {cases}) ;; *) exit 1;; esac; '
              '[ -n "$version" ] && echo "1:18.0-59~exp2" || echo installed')
    _stub(bin_dir, "dpkg-query", status)
    _stub(bin_dir, "apt-cache", "echo '  Candidate: 1:18.0-59~exp2'")
    _stub(bin_dir, "apt-get", "exit 0" if apt_ok else "exit 100")
    release = tmp / "os-release"
    release.write_text(f"ID={os_id}\n")
    env = {"PATH": f"{bin_dir}:/usr/bin:/bin", "STUB_LOG": str(log),
           "SBTWR_OS_RELEASE": str(release), **(extra_env or {})}
    proc = subprocess.run(["/bin/bash", str(SCRIPT), *args], env=env, capture_output=True,
                          text=True, check=False, stdin=subprocess.DEVNULL, timeout=60)
    return proc, log.read_text().splitlines()


def _apt(calls: list[str]) -> list[list[str]]:
    return [shlex.split(c) for c in calls if c.startswith("apt-get ")]


def test_as_root_it_installs_the_missing_packages_without_recommends(tmp_path):
    proc, calls = _run(tmp_path, uid=0, sudo=None, installed={"gcc", "libc6-dev", "cmake"})
    assert proc.returncode == 0, proc.stderr
    missing = PACKAGES[3:]
    assert proc.stdout.splitlines() == [f"system-packages: installing {' '.join(missing)} "
                                        "(apt-get, --no-install-recommends)"]
    update, install = _apt(calls)
    assert update[:2] == ["apt-get", "update"]
    assert "-y" in install and "--no-install-recommends" in install
    assert install[-len(missing):] == missing


def test_with_passwordless_sudo_it_installs_through_sudo(tmp_path):
    proc, calls = _run(tmp_path, uid=1000, sudo="ok", installed=set())
    assert proc.returncode == 0, proc.stderr
    assert "sudo -n true" in calls
    assert any(c.startswith("sudo -n env DEBIAN_FRONTEND=noninteractive apt-get install")
               for c in calls)
    assert _apt(calls)[-1][-len(PACKAGES):] == PACKAGES


@pytest.mark.parametrize("sudo", [None, "password"])
def test_without_rights_it_prints_one_line_and_succeeds(tmp_path, sudo):
    proc, calls = _run(tmp_path, uid=1000, sudo=sudo, installed={"gcc"})
    assert proc.returncode == 0 and not _apt(calls)
    (line,) = proc.stdout.splitlines()
    assert line.endswith("sudo apt-get update && sudo apt-get install -y "
                         f"--no-install-recommends {' '.join(PACKAGES[1:])}")


def test_strict_fails_without_rights(tmp_path):
    proc, calls = _run(tmp_path, uid=1000, sudo=None, installed=set(), args=("--strict",))
    assert proc.returncode == 1 and not _apt(calls)


def test_opting_out_never_installs(tmp_path):
    proc, calls = _run(tmp_path, uid=0, sudo=None, installed=set(),
                       extra_env={"SBTWR_INSTALL_SYSTEM_PACKAGES": "0"})
    assert proc.returncode == 0 and not _apt(calls) and len(proc.stdout.splitlines()) == 1


def test_a_failing_apt_does_not_fail_make_test(tmp_path):
    proc, calls = _run(tmp_path, uid=0, sudo=None, installed=set(), apt_ok=False)
    assert proc.returncode == 0 and _apt(calls)
    assert proc.stdout.splitlines()[-1].startswith("system-packages: apt-get failed")


def test_nothing_missing_means_silence(tmp_path):
    proc, calls = _run(tmp_path, uid=0, sudo=None, installed=set(PACKAGES))
    assert proc.returncode == 0 and proc.stdout == "" and not _apt(calls)


def test_not_debian_prints_one_line(tmp_path):
    proc, calls = _run(tmp_path, uid=0, sudo=None, installed=set(), os_id="fedora",
                       extra_env={"PATH": "/nonexistent"})
    assert proc.returncode == 0 and not _apt(calls)
    (line,) = proc.stdout.splitlines()
    assert "not Debian or Ubuntu" in line and "arm-none-eabi-gcc" in line


def test_command_and_list(tmp_path):
    proc, _ = _run(tmp_path, uid=1000, sudo=None, installed=set(PACKAGES[:-1]),
                   args=("--command",))
    assert proc.stdout.strip() == "sudo apt-get install -y --no-install-recommends chromium"
    listed = subprocess.run([str(SCRIPT), "--list"], capture_output=True, text=True,
                            check=True).stdout.split()
    assert listed[:7] == PACKAGES[:7] and listed[7].startswith("libclang-rt-")
    assert listed[8:] == PACKAGES[8:]


def test_path_without_tools_hides_them_and_keeps_the_rest(tmp_path):
    bin_a, bin_b = tmp_path / "a", tmp_path / "b"
    for d, names in ((bin_a, ["clang", "clang-14", "qemu-system-arm", "python3", "git"]),
                     (bin_b, ["cppcheck", "make"])):
        d.mkdir()
        for n in names:
            _stub(d, n, "exit 0")
    (bin_a / "cc").symlink_to(bin_a / "clang-14")  # hidden by what it resolves to
    (bin_a / "arm-none-eabi-gcc").symlink_to(bin_a / "git")  # hidden by its own name
    keep = tmp_path / "c"
    keep.mkdir()
    _stub(keep, "tool", "exit 0")
    env = {"PATH": f"{bin_a}:{keep}:{bin_b}:/usr/bin:/bin"}
    path = subprocess.run(["/bin/bash", str(HIDE), str(tmp_path / "h")], env=env,
                          capture_output=True, text=True, check=True).stdout.strip()
    dirs = path.split(":")
    assert dirs[1] == str(keep) and len(dirs) == 5
    assert {p.name for p in Path(dirs[0]).iterdir()} == {"python3", "git"}
    assert {p.name for p in Path(dirs[2]).iterdir()} == {"make"}
    assert os.access(Path(dirs[0]) / "git", os.X_OK)
    for tool in ("clang", "arm-none-eabi-gcc", "qemu-system-arm", "cppcheck"):  # /usr/bin's too
        assert not any((Path(d) / tool).exists() for d in dirs), tool


def test_path_without_tools_can_hide_the_host_compilers_too(tmp_path):
    bins = tmp_path / "a"
    bins.mkdir()
    for n in ("gcc-12", "x86_64-linux-gnu-gcc-12", "c99-gcc", "tcc", "python3", "make"):
        _stub(bins, n, "exit 0")
    (bins / "cc").symlink_to(bins / "x86_64-linux-gnu-gcc-12")
    env = {"PATH": f"{bins}:/usr/bin:/bin"}
    plain = subprocess.run(["/bin/bash", str(HIDE), str(tmp_path / "h1")], env=env,
                           capture_output=True, text=True, check=True).stdout.strip()
    assert plain.split(":")[0] == str(bins)  # nothing of it hidden without the option
    path = subprocess.run(["/bin/bash", str(HIDE), "--host-compilers", str(tmp_path / "h2")],
                          env=env, capture_output=True, text=True, check=True).stdout.strip()
    assert {p.name for p in Path(path.split(":")[0]).iterdir()} == {"python3", "make"}
    assert subprocess.run(["sh", "-c", "command -v gcc cc c99"], env={"PATH": path},
                          capture_output=True, check=False).stdout == b""

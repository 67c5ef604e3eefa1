"""Shared helpers of the C tests: where the generated C is, strict compiler flags, inputs."""

from __future__ import annotations

import functools
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import tools
from sbtwr.core import layout
from sbtwr.core.artifacts import generated_dir
from sbtwr.core.cache import cache_dir, new_tmp_dir, publish, sha256

STRICT = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion",
          "-Wdouble-promotion", "-Wshadow")
COMPILERS = ("gcc", "clang")
REALS = ("float", "double")


def cdir() -> Path:
    d = generated_dir() / "c"
    if not (d / "sbtwr_c.json").exists():
        pytest.fail(f"{d} holds no generated C library: run `make derive`")
    return d


def need(tool: str) -> str:
    """The path of ``tool``; skips the test without it (``tools.need``)."""
    return tools.need(tool)


def compile_c(cc: str, real: str, sources: list[Path], out: Path, *, include: Path,
              extra: tuple[str, ...] = (), link: bool = False) -> subprocess.CompletedProcess:
    flags = [*STRICT, *(("-DSBTWR_DOUBLE",) if real == "double" else ()), f"-I{include}"]
    cmd = [need(cc), *flags, *extra, *map(str, sources), "-o", str(out)]
    cmd += ["-lm"] if link else ["-c"]
    return subprocess.run(cmd, capture_output=True, text=True, check=False)


@functools.cache
def _version(cc: str) -> str:
    return subprocess.run([cc, "--version"], capture_output=True, text=True, check=True).stdout


def cached_object(cc: str, flags: list[str], source: Path, out: Path,
                  include: tuple[Path, ...] = ()) -> subprocess.CompletedProcess:
    """``cc -std=c99 <flags> -I<source's folder> -I<include>... -c source -o out``, the object
    taken from the build cache when one was compiled from the same compiler (``--version``),
    flags, source and headers of those folders (their texts hashed: compilers are
    deterministic, so the object is the one this compile would write). Returns the compile's
    result (a cached one: returncode 0, no output); a failed compile is not cached."""
    dirs = (source.parent, *include)
    cmd = [need(cc), "-std=c99", *flags, *(f"-I{d}" for d in dirs), "-c"]
    # the folders' names are not hashed (tests compile in fresh temporary folders), their
    # headers' names and texts are
    key = sha256("test-object-v1", _version(cmd[0]), "\0".join([*flags, str(len(dirs))]),
                 source.read_text(), *[f"{h.name}\0{h.read_text()}" for d in dirs
                                       for h in sorted(d.glob("*.h"))])
    entry = cache_dir() / "test-objects" / key[:24]
    if (entry / "out.o").is_file():
        shutil.copyfile(entry / "out.o", out)
        return subprocess.CompletedProcess(cmd, 0, "", "")
    tmp = new_tmp_dir()
    proc = subprocess.run([*cmd, str(source), "-o", str(tmp / "out.o")], capture_output=True,
                          text=True, check=False)
    if proc.returncode != 0:
        shutil.rmtree(tmp, ignore_errors=True)
        return proc
    shutil.copyfile(tmp / "out.o", out)
    publish(tmp, entry)
    return proc


def cached_program(cc: str, flags: list[str], sources: list[tuple[Path, tuple[Path, ...]]],
                   exe: Path, objects: tuple[Path, ...] = ()) -> None:
    """A test program: each (source, include folders) compiled with ``flags`` through
    ``cached_object``, linked with ``objects`` (and libm) into ``exe`` with the same flags (a
    sanitizer's or -pthread's runtime comes with them). Only the link runs on a warm cache."""
    built = []
    for source, include in sources:
        obj = exe.with_name(f"{exe.name}-{source.stem}.o")
        proc = cached_object(cc, flags, source, obj, include)
        assert proc.returncode == 0, proc.stderr
        built.append(obj)
    proc = subprocess.run([need(cc), *flags, *map(str, [*built, *objects]), "-lm", "-o",
                           str(exe)], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr


def random_inputs(rng: np.random.Generator, n: int, p0: np.ndarray, gains0: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """States over the operating envelope, references near the robot, parameters and gains
    perturbed (shared by the CasADi and the C controller tests)."""
    x = np.column_stack([
        rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-0.6, 0.6, n), rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n),
        rng.uniform(-1.5, 1.5, n)])
    ref = np.column_stack([
        x[:, 0] + rng.uniform(-1, 1, n), x[:, 1] + rng.uniform(-1, 1, n),
        x[:, 2] + rng.uniform(-1, 1, n), rng.uniform(-1, 1.5, n), rng.uniform(-1, 1, n),
        rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)])
    # the body's parameters perturbed; the rotor entries (p's last two, issue #11) stay the
    # robot's (the draw is that of the 11 body parameters alone, as before they joined p)
    nb = len(layout.parameters()) - 2
    p = np.tile(p0, (n, 1))
    p[:, :nb] *= rng.uniform(0.7, 1.3, (n, nb))
    g = gains0 * rng.uniform(0.5, 2.0, (n, gains0.size))
    return x, ref, p, g


def random_theta(rng: np.random.Generator, theta0: np.ndarray, n: int) -> np.ndarray:
    """Adapted parameters around theta0: each entry scaled by U(0.5, 1.5) and shifted by
    U(-0.1, 0.1) (the FBFN widths, about 1, stay positive)."""
    return (theta0 * rng.uniform(0.5, 1.5, (n, theta0.size))
            + rng.uniform(-0.1, 0.1, (n, theta0.size)))


def project_theta(theta: np.ndarray, gains: np.ndarray, bounds: list) -> np.ndarray:
    """theta (n_theta,) clipped into the box set_theta accepts (``theta_bounds`` of
    sbtwr_c.json: [first, last, [coeff, gain index | None], [coeff, gain index | None]])."""
    out = np.array(theta, dtype=float)

    def value(b: list) -> float:
        coeff, index = b
        return coeff * (1.0 if index is None else float(gains[index]))

    for first, last, lo, hi in bounds:
        out[first:last] = np.clip(out[first:last], value(lo), value(hi))
    return out

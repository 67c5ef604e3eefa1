"""Compile C on demand into host shared libraries, cached by content hash.

Used for CasADi-generated closed loops and the generated C controller. The cache key
covers the compiler's identity, the flags and every source's text, so a change to any of them
builds anew; an unchanged build is a file lookup.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path

from .cache import cache_dir, new_tmp_dir, publish, sha256
from .errors import ToolMissingError

DEFAULT_FLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared", "-std=c99")


class CompileError(RuntimeError):
    """The host C compiler failed or is missing; the message has the command and its output."""


class NoCompilerError(CompileError, ToolMissingError):
    """No host C compiler on PATH (a ``CompileError`` for the callers that fall back to
    CasADi's virtual machine, a ``ToolMissingError`` for the CLI)."""


def host_compiler() -> str:
    """``$CC`` if set, else ``cc``; raises ``ToolMissingError`` if it is not on PATH."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise NoCompilerError(f"no C compiler: {cc!r} is not on PATH (install gcc, or set CC)")
    return cc


@functools.cache
def tool_identity(exe: str) -> str:
    """The resolved path of ``exe`` (a name on PATH or a path) and the first line of its
    ``--version``: the part of a build cache's key that changes with the tool (the host
    compiler here, the cross compiler and QEMU in ``sbtwr.target.qemu``)."""
    path = shutil.which(exe) or exe
    out = subprocess.run([path, "--version"], capture_output=True, text=True, check=False)
    return f"{os.path.realpath(path)}\n{out.stdout.splitlines()[0] if out.stdout else ''}"


def build_shared(
    sources: Mapping[str, str],
    name: str,
    *,
    flags: Sequence[str] = DEFAULT_FLAGS,
    extra_flags: Sequence[str] = (),
    libs: Sequence[str] = ("-lm",),
) -> Path:
    """Compile ``sources`` (file name -> C text; headers included) into ``<name>.so``.

    Returns the path of the cached library. Files ending in .c are compiled; the others are
    written beside them so they can be included.
    """
    cc = host_compiler()
    all_flags = [*flags, *extra_flags]
    # the library's name is part of the key: the same sources built under two names are two
    # entries (the entry holds <name>.so)
    parts: list[str] = ["host-so-v1", name, tool_identity(cc), "\0".join(all_flags),
                        *libs]
    for fname in sorted(sources):
        parts += [fname, sources[fname]]
    key = sha256(*parts)
    entry = cache_dir() / "host" / key[:2] / key
    lib = entry / f"{name}.so"
    if lib.is_file():
        return lib
    tmp = new_tmp_dir()
    try:
        for fname, text in sources.items():
            (tmp / fname).write_text(text)
        c_files = [str(tmp / f) for f in sorted(sources) if f.endswith(".c")]
        cmd = [cc, *all_flags, "-I", str(tmp), *c_files, "-o", str(tmp / f"{name}.so"), *libs]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise CompileError(f"compiling {name} failed:\n$ {' '.join(cmd)}\n{proc.stderr}")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return publish(tmp, entry) / f"{name}.so"

"""Results directories: each run writes its directory fresh.

A directory sbtwr writes holds a marker file, ``MARKER``, listing the files the run wrote
(relative paths). The next run into the same directory first removes exactly those files (and
the folders they leave empty), so no stale plot or table survives, and keeps anything else. A
directory that exists, is not empty and has no marker is not ours: it is refused rather than
wiped.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..core.errors import InputError, describe
from .. import __version__

MARKER = ".sbtwr-results"


def _version() -> str:

    return __version__


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() or p.is_symlink()}


def _clean(root: Path, option: str) -> None:
    """Remove what the previous run listed in ``root``'s marker."""
    marker = root / MARKER
    try:
        listed = json.loads(marker.read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        raise InputError(describe(None, option, str(root), f"{marker} is not a marker sbtwr "
                                  "wrote; remove it or choose another directory")) from None
    base = root.resolve()
    for rel in listed:
        p = (root / str(rel))
        if base not in p.resolve().parents or not (p.is_file() or p.is_symlink()):
            continue  # never outside the directory; already gone
        p.unlink()
    for d in sorted((d for d in root.rglob("*") if d.is_dir()), key=lambda d: -len(d.parts)):
        if not any(d.iterdir()):
            d.rmdir()


def prepare(path: Path, option: str = "--out") -> set[str]:
    """Make ``path`` a fresh results directory; returns the files that stay (not ours).

    InputError (naming ``option``) if ``path`` is a file, or a non-empty directory that is
    not a results directory of sbtwr.
    """
    path = Path(path)
    try:
        exists, is_dir = path.exists(), path.is_dir()
    except (OSError, ValueError) as err:
        raise InputError(describe(None, option, str(path), f"not a usable path ({err})")
                         ) from None
    if exists and not is_dir:
        raise InputError(describe(None, option, str(path), "is a file, not a directory"))
    if path.is_dir():
        if (path / MARKER).exists():
            _clean(path, option)
        elif any(path.iterdir()):
            raise InputError(describe(None, option, str(path), (
                f"exists and is not a results directory of sbtwr (no {MARKER} file); "
                "choose a new or empty directory")))
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(describe(None, option, str(path), f"cannot be created: "
                                  f"{err.strerror}")) from None
    kept = _files(path) - {MARKER}
    _write_marker(path, [], complete=False)
    return kept


def _write_marker(path: Path, files: list[str], complete: bool) -> None:
    tmp = path / (MARKER + ".tmp")
    tmp.write_text(json.dumps({"tool": "sbtwr", "version": _version(), "complete": complete,
                               "files": sorted(files)}, indent=1) + "\n")
    os.replace(tmp, path / MARKER)


@contextmanager
def results_dir(path: Path, option: str = "--out") -> Iterator[Path]:
    """``with results_dir(out) as out: ...``: ``prepare`` before, and after (also when the
    body fails) a marker listing every file the body wrote."""
    path = Path(path)
    kept = prepare(path, option)
    try:
        yield path
    finally:
        if path.is_dir():
            written = sorted(_files(path) - kept - {MARKER, MARKER + ".tmp"})
            _write_marker(path, written, complete=True)


def register(path: Path, files: list[Path]) -> None:
    """Add ``files`` (inside ``path``, a results directory of sbtwr) to its marker, so the
    next run into ``path`` replaces them too (``sbtwr animate`` adding an animation)."""
    path = Path(path)
    marker = path / MARKER
    if not marker.is_file():
        return
    data = json.loads(marker.read_text())
    rel = {str(Path(f).resolve().relative_to(path.resolve())) for f in files}
    _write_marker(path, sorted(set(data.get("files", [])) | rel), bool(data.get("complete")))

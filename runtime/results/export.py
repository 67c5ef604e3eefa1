"""Results folders as transactions: the previous complete results or the new ones, never a mix.

A run writes into a temporary folder beside its target (``<parent>/.<name>.sbtwr-tmp-<pid>``)
and, only when it has finished, moves its files into place. The marker ``MARKER`` is the commit
record, written last: it lists the files sbtwr itself wrote (relative paths) and the command
that wrote them, and it is the only thing readers trust (``check_complete``). The commit:

1. the marker is rewritten ``"complete": false`` listing the old files and the new ones (so an
   interrupted commit leaves a folder no reader trusts and the next run knows what is ours);
2. the old run's files the new run did not write are removed (and folders they leave empty);
3. the new files are moved into place (``os.replace``: each file is old or new, never half);
4. the marker is written ``"complete": true`` listing exactly the new files.

Ctrl-C (SIGINT) during the commit is held until it ends (it takes milliseconds); a run that
fails or is interrupted before it removes its temporary folder and leaves the target as it was.
Anything else in the folder is never deleted; forms sbtwr writes for the user to fill in
(``write_form``: a calibration's ``measured.toml``) are never counted as its own and never
overwrite a form already there. A lock (``lock``) keeps a second writer out. A folder the demo
wrote (``"command": "demo"``) is replaced by another command only with ``force``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import __version__
from ..core.errors import InputError, describe
from . import lock as locks

MARKER = ".sbtwr-results"
TMP = ".sbtwr-tmp-"


def _version() -> str:

    return __version__


@dataclass
class _Txn:
    """An open transaction: the target, the temporary folder the run writes, its forms."""

    target: Path
    tmp: Path
    command: str
    forms: set[Path] = field(default_factory=set)  # absolute paths in ``tmp``, shared by parts


_open: list[_Txn] = []  # this process's open transactions, innermost last


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() or p.is_symlink()}


def read_marker(folder: Path) -> dict[str, Any] | None:
    """The marker of ``folder`` as a dict, or None if there is none; InputError if it is not
    one sbtwr wrote."""
    marker = Path(folder) / MARKER
    if not marker.exists():
        return None
    try:
        data = json.loads(marker.read_text())
        if not isinstance(data, dict) or not isinstance(data["files"], list):
            raise TypeError
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise InputError(describe(str(marker), None, None, "is not a marker sbtwr wrote; "
                                  "remove it or choose another directory")
                         ) from None
    return data


def check_complete(folder: Path) -> None:
    """InputError unless ``folder``'s marker (if it has one) records a finished run."""
    data = read_marker(folder)
    if data is not None and not data.get("complete"):
        raise InputError(describe(str(folder), None, None, (
            "holds incomplete results (a run into it was interrupted while saving); "
            "run it again")))


def _check_target(path: Path, option: str, command: str, force: bool) -> dict[str, Any] | None:
    try:
        exists, is_dir = path.exists(), path.is_dir()
    except (OSError, ValueError) as err:
        raise InputError(describe(None, option, str(path), f"not a usable path ({err})")
                         ) from None
    if exists and not is_dir:
        raise InputError(describe(None, option, str(path), "is a file, not a directory"))
    if not is_dir:
        return None
    data = read_marker(path)
    if data is None:
        if any(path.iterdir()):
            raise InputError(describe(None, option, str(path), (
                f"exists and is not a results directory of sbtwr (no {MARKER} file); "
                "choose a new or empty directory")))
        return None
    if data.get("command") == "demo" and command != "demo" and not force:
        raise InputError(describe(None, option, str(path), (
            "holds the results of `sbtwr demo`; pass --force to replace them or choose "
            "another directory")))
    return data


def _write_marker(folder: Path, files: list[str], complete: bool, command: str,
                  scratch: Path) -> None:
    tmp = scratch / (MARKER + ".tmp")
    tmp.write_text(json.dumps({"tool": "sbtwr", "version": _version(), "command": command,
                               "complete": complete, "files": sorted(files)}, indent=1) + "\n")
    os.replace(tmp, folder / MARKER)


@contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT received inside is raised (KeyboardInterrupt) when the block has ended."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = signal.signal(signal.SIGINT, lambda sig, frame: got.append(sig))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if got:
        raise KeyboardInterrupt


def _remove_listed(target: Path, rels: set[str]) -> None:
    """Remove the files ``rels`` of ``target`` (never outside it) and the folders they leave
    empty."""
    base = target.resolve()
    dirs: set[Path] = set()
    for rel in rels:
        p = target / rel
        if base not in p.resolve().parents or not (p.is_file() or p.is_symlink()):
            continue  # never outside the directory; already gone
        p.unlink()
        dirs.update(d for d in p.parents if base in d.resolve().parents)
    for d in sorted(dirs, key=lambda d: -len(d.parts)):
        if d.is_dir() and not any(d.iterdir()):
            d.rmdir()


def _commit(txn: _Txn, old: dict[str, Any] | None, nested: bool) -> None:
    """Steps 1-4 of the module docstring."""
    target, tmp = txn.target, txn.tmp
    forms = {str(f.relative_to(tmp)) for f in txn.forms if tmp in f.parents}
    new = sorted(_files(tmp) - forms - {MARKER, MARKER + ".tmp"})
    previous = {str(f) for f in old["files"]} if old else set()
    target.mkdir(parents=True, exist_ok=True)
    if nested:  # inside the outer transaction's own folder: nothing is in place yet
        _write_marker(tmp, new, True, txn.command, tmp)
        return
    with _signals_held():
        _write_marker(target, sorted(previous | set(new)), False, txn.command, tmp)
        _remove_listed(target, previous - set(new))
        for rel in new:
            dest = target / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp / rel, dest)
        for rel in forms:
            dest = target / rel
            if not dest.exists():
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(tmp / rel, dest)
        _write_marker(target, new, True, txn.command, tmp)


def _sweep(target: Path) -> None:
    """Remove temporary folders of runs into ``target`` that were killed (their pid gone)."""
    parent = Path(os.path.abspath(target)).parent
    if not parent.is_dir():
        return
    for d in parent.glob(f".{target.name}{TMP}*"):
        pid = d.name.rsplit("-", 1)[-1]
        if d.is_dir() and pid.isdigit() and not locks.alive(int(pid)):
            shutil.rmtree(d, ignore_errors=True)


def _outer(path: Path) -> _Txn | None:
    """The outermost open transaction of this process whose temporary folder holds
    ``path`` (the one that commits it)."""
    p = Path(os.path.abspath(path))
    for txn in _open:
        if txn.tmp == p or txn.tmp in p.parents:
            return txn
    return None


@contextmanager
def results_dir(path: Path, option: str = "--out", command: str | None = None,
                force: bool = False) -> Iterator[Path]:
    """``with results_dir(out) as tmp: <write into tmp>``: a transaction (module docstring).

    Parameters
    ----------
    path : Path
        The results folder (created if missing).
    option : str
        The option that named it, for messages.
    command : str, optional
        The command writing it (recorded in the marker; default that of an enclosing
        transaction, else ``"python"``).
    force : bool
        Replace a folder the demo wrote.

    Yields the folder to write into: a temporary folder, or, inside another transaction of this
    process (the demo's per-run folders), the sub-folder of its temporary folder.
    """
    path = Path(path)
    outer = _outer(path)
    if outer is not None:  # a part of an enclosing run: committed with it
        txn = _Txn(path, path, command or outer.command, outer.forms)
        _check_target(path, option, txn.command, True)
        path.mkdir(parents=True, exist_ok=True)
        yield path
        _commit(txn, None, nested=True)
        return
    command = command or "python"
    _check_target(path, option, command, force)
    tmp = Path(os.path.abspath(path)).parent / f".{path.name}{TMP}{os.getpid()}"
    txn = _Txn(Path(os.path.abspath(path)), tmp, command)
    held: Path | None = None
    try:
        with _signals_held():  # Ctrl-C while locking is raised once the lock is known
            held = locks.acquire(path, option, command)
        old = _check_target(path, option, command, force)  # again, now that it is ours
        _sweep(path)
        shutil.rmtree(tmp, ignore_errors=True)
        try:
            tmp.mkdir(parents=True)
        except OSError as err:
            raise InputError(describe(None, option, str(path), f"cannot be created: "
                                      f"{err.strerror}")) from None
        _open.append(txn)
        try:
            yield tmp
        finally:
            _open.remove(txn)
        _commit(txn, old, nested=False)
    finally:
        # whole, Ctrl-C or not (it is raised after): a Ctrl-C landing here once left the lock
        # behind (found by the SIGINT test, 1 run in 10)
        with _signals_held():
            shutil.rmtree(tmp, ignore_errors=True)
            if held is not None:
                locks.release(held)


def write_form(folder: Path, name: str, text: str) -> Path:
    """Write a form for the user to fill in (``measured.toml``) as ``folder/name``: never
    listed as sbtwr's own (the next run does not remove it) and never over a form already in
    the target. Inside ``results_dir`` pass the folder it yielded (the form is moved into
    place at the commit). Returns where the user finds the form (in the target folder)."""
    dest = Path(os.path.abspath(Path(folder) / name))
    txn = _outer(dest)
    final = dest if txn is None else txn.target / dest.relative_to(txn.tmp)
    if final.exists():
        return final  # the user's form (perhaps filled in) stays
    if txn is not None:
        txn.forms.add(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(text)
    return final


def register(path: Path, files: list[Path]) -> None:
    """Add ``files`` (inside ``path``, a complete results folder of sbtwr) to its marker, so
    the next run into ``path`` replaces them too (``sbtwr animate`` adding an animation).
    Takes the folder's lock for the update."""
    path = Path(path)
    data = read_marker(path)
    if data is None:
        return
    with _signals_held():  # milliseconds; Ctrl-C after it, so the lock never stays
        held = locks.acquire(path, "results", str(data.get("command", "python")))
        try:
            rel = {str(Path(f).resolve().relative_to(path.resolve())) for f in files}
            _write_marker(path, sorted(set(map(str, data["files"])) | rel),
                          bool(data.get("complete")), str(data.get("command", "python")), path)
        finally:
            locks.release(held)

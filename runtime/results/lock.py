"""One writer per results folder: a lock file beside the folder, holding the writer's pid.

``<parent>/.<name>.sbtwr-lock`` is created exclusively (``O_EXCL``) by the run that writes
``<parent>/<name>``; a second run is refused in one line naming the first run's pid, a run into
a folder inside (or around) a locked one too. A lock whose pid is gone (the run was killed) is
stale and taken over.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ..core.errors import InputError, describe

SUFFIX = ".sbtwr-lock"


def lock_path(folder: Path) -> Path:
    """The lock file of ``folder``: ``<parent>/.<name>.sbtwr-lock``."""
    folder = Path(os.path.abspath(folder))
    return folder.parent / f".{folder.name}{SUFFIX}"


def alive(pid: int) -> bool:
    """A process with this pid exists (``kill(pid, 0)``; one of another user counts)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def holder(lock: Path) -> int | None:
    """The pid of the live run holding ``lock``, or None (no lock, unreadable, or stale)."""
    try:
        pid = int(json.loads(lock.read_text())["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return pid if pid != os.getpid() and alive(pid) else None


def _locks_around(folder: Path) -> list[tuple[Path, Path]]:
    """(folder, its lock) of every ancestor of ``folder`` and every folder locked inside it."""
    folder = Path(os.path.abspath(folder))
    out = [(a, lock_path(a)) for a in folder.parents if a.parent != a]
    if folder.is_dir():
        for lock in folder.rglob(f".*{SUFFIX}"):
            out.append((lock.parent / lock.name[1:-len(SUFFIX)], lock))
    return out


def acquire(folder: Path, option: str, command: str) -> Path:
    """Lock ``folder`` for this process; returns the lock file.

    InputError (naming ``option``) if another live run holds ``folder``, a folder around it
    or a folder inside it. A stale lock is taken over."""
    for other, lock in _locks_around(folder):
        pid = holder(lock)
        if pid is not None:
            raise InputError(describe(None, option, str(folder), (
                f"is {'inside' if other in Path(os.path.abspath(folder)).parents else 'around'}"
                f" {other}, which another sbtwr run (pid {pid}) is writing; wait for it or "
                "choose another directory")))
    lock = lock_path(folder)
    body = json.dumps({"pid": os.getpid(), "command": command}) + "\n"
    for _ in range(3):
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            pid = holder(lock)
            if pid is not None:
                raise InputError(describe(None, option, str(folder), (
                    f"another sbtwr run (pid {pid}) is writing it; wait for it or choose "
                    "another directory"))) from None
            lock.unlink(missing_ok=True)  # stale: its run is gone
            continue
        except OSError as err:
            raise InputError(describe(None, option, str(folder), (
                f"cannot be locked: {err.strerror} ({lock})"))) from None
        with os.fdopen(fd, "w") as fh:
            fh.write(body)
        return lock
    raise InputError(describe(None, option, str(folder), "its lock keeps changing hands; "
                              "another sbtwr run is starting in it"))


def release(lock: Path) -> None:
    """Remove ``lock`` if this process holds it."""
    try:
        if int(json.loads(lock.read_text())["pid"]) == os.getpid():
            lock.unlink()
    except (OSError, ValueError, KeyError, TypeError):
        pass

"""Records what a Python process opens, lists and starts (tests/test_generated.py traces
`make derive` with it): put this directory on PYTHONPATH and set SBTWR_TRACE to a file; every
process started that way appends one JSON object a line (audit events, PEP 578).

SBTWR_TRACE_SKIP (directories joined by os.pathsep, e.g. the Python installation) leaves out
reads and listings under those directories; opens for writing are recorded wherever they are.
Records are kept in memory and written once, at exit or just before the process replaces itself
(``os.exec*``), so the hook costs a list append per recorded event.
"""

import atexit
import json
import os
import sys

_LOG = os.environ.get("SBTWR_TRACE")
_SKIP = tuple(d.rstrip(os.sep) + os.sep
              for d in os.environ.get("SBTWR_TRACE_SKIP", "").split(os.pathsep) if d)
_PROCESS_EVENTS = frozenset(("subprocess.Popen", "os.system", "os.exec", "os.posix_spawn",
                             "os.spawn", "os.fork", "os.forkpty", "pty.spawn", "ctypes.dlopen"))
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC
_records: list[dict] = []


def _path(arg: object) -> str | None:
    if isinstance(arg, int) or arg is None:
        return None
    return os.path.abspath(os.fsdecode(arg))


def _writes(mode: str | None, flags: int) -> bool:
    return any(c in mode for c in "wax+") if mode is not None else bool(flags & _WRITE_FLAGS)


def _dump() -> None:
    data = memoryview("".join(json.dumps(r) + "\n" for r in _records).encode())
    _records.clear()
    while data:
        data = data[os.write(_fd, data):]


def _hook(event: str, args: tuple) -> None:
    if event == "open":
        path, mode, flags = _path(args[0]), args[1], args[2]
        if path is not None and path.startswith(_SKIP) and not _writes(mode, flags):
            return
        _records.append({"event": event, "path": path, "mode": mode, "flags": flags})
    elif event in ("os.listdir", "os.scandir"):
        path = _path(args[0] if args[0] is not None else ".")
        if path is not None and (path + os.sep).startswith(_SKIP):
            return
        _records.append({"event": event, "path": path})
    elif event == "os.exec":  # (path, argv, env): the process is replaced, atexit never runs
        _records.append({"event": event, "path": _path(args[0]),
                         "argv": [str(a) for a in args[1]],
                         "hashseed": (args[2] or {}).get("PYTHONHASHSEED")})
        _dump()
    elif event in _PROCESS_EVENTS:
        _records.append({"event": event, "args": repr(args)[:2000]})


if _LOG:
    # opened before the hook is installed (so not recorded); not inherited across exec
    _fd = os.open(_LOG, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    atexit.register(_dump)
    sys.addaudithook(_hook)

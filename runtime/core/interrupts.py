"""Ctrl-C (SIGINT) in the ``sbtwr`` command: a KeyboardInterrupt that is delivered again until
the command has taken it.

Python raises KeyboardInterrupt at the next bytecode after SIGINT arrives, wherever that is. In
a call into CasADi, SWIG's overload resolution calls back into Python (an argument's ``shape``
property) and clears any exception raised there, so a Ctrl-C landing in that window is lost and
the command runs on to its end. That was tests/test_results_folders.py's rare failure: lost in
2 of 165 interrupted runs, one traced inside ``casadi.logic_and`` while the loop's step
function was being built (runtime/sim/step.py, ``status``). A raise that can be swallowed is
not enough, so the command's handler raises, and a watcher thread also interrupts the main
thread again every ``RESEND_S`` until the command says it has taken the interrupt (``taken``,
in ``cli._dispatch``). Blocks that hold SIGINT with their own handler (the commit of a results
folder, the loop's chunks) record the repeats as they record the first and raise once they end.
A process forked from the command (a study's workers) gets Python's plain behaviour.
"""

from __future__ import annotations

import _thread
import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Any

#: How often [s] an interrupt not yet taken is delivered again.
RESEND_S = 0.25

_lock = threading.Lock()
_taken = threading.Event()
_state: dict[str, Any] = {"owner": None, "watcher": None}


def handler(sig: int, frame: FrameType | None) -> None:
    """The command's SIGINT handler: KeyboardInterrupt, repeated until ``taken``."""
    if os.getpid() == _state["owner"]:
        if _taken.is_set():
            return
        if _state["watcher"] is None:
            _state["watcher"] = threading.Thread(target=_watch, name="sbtwr-interrupt",
                                                 daemon=True)
            _state["watcher"].start()
    raise KeyboardInterrupt


def _watch() -> None:
    while not _taken.wait(RESEND_S):
        with _lock:
            if _taken.is_set():
                return
            _thread.interrupt_main(signal.SIGINT)  # the flag is set when this returns


def is_default(h: Any) -> bool:
    """Whether SIGINT handler ``h`` raises KeyboardInterrupt: Python's own or the command's."""
    return h is signal.default_int_handler or h is handler


def taken() -> None:
    """The command has caught the KeyboardInterrupt: no more repeats."""
    with _lock:
        _taken.set()


@contextlib.contextmanager
def installed() -> Iterator[None]:
    """The command's handler inside, where Python's own was installed (the main thread, a
    caller without its own SIGINT handling); Python's own again after."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    _taken.clear()
    _state.update(owner=os.getpid(), watcher=None)
    signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        taken()  # a repeat still pending runs the handler, which now returns
        signal.signal(signal.SIGINT, signal.default_int_handler)
        _state["owner"] = None

"""Ctrl-C that a library swallows is delivered again (runtime/core/interrupts.py)."""

from __future__ import annotations

import signal
import time

import casadi as ca
import pytest
from sbtwr.core import interrupts
from sbtwr.results import export


@pytest.fixture(autouse=True)
def _sigint_as_from_a_shell():
    """Python's own SIGINT handler, as a command started from a shell has it (pytest started
    in the background, or under nohup, inherits SIGINT ignored, and keeps it so)."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


class _Swallowed:
    """An argument whose ``shape`` CasADi's SWIG layer reads while it picks an overload: the
    KeyboardInterrupt raised there (a SIGINT landing in that window) never reaches the caller."""

    @property
    def shape(self):
        interrupts.handler(signal.SIGINT, None)


def _python_work(seconds: float) -> float:
    """Run Python bytecode for up to ``seconds``; the time it ran when interrupted."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        sum(range(1000))
    return time.monotonic() - t0


def test_casadi_swallows_a_keyboardinterrupt_raised_in_its_callback():
    """Why the module exists: the plain raise is lost (CasADi returns NotImplemented)."""
    def raising(self):
        raise KeyboardInterrupt

    sneaky = type("Sneaky", (), {"shape": property(raising)})()
    assert ca.logic_and(ca.SX.sym("x"), sneaky) is NotImplemented


def test_an_interrupt_swallowed_by_casadi_comes_again():
    with interrupts.installed():
        assert signal.getsignal(signal.SIGINT) is interrupts.handler
        ca.logic_and(ca.SX.sym("x"), _Swallowed())  # the first KeyboardInterrupt is lost
        with pytest.raises(KeyboardInterrupt):
            _python_work(5.0)
        interrupts.taken()
        assert _python_work(3 * interrupts.RESEND_S) >= 3 * interrupts.RESEND_S  # no more
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_repeats_inside_a_held_block_are_raised_once_it_ends():
    """The commit of a results folder holds Ctrl-C: the repeats wait for its end."""
    with interrupts.installed():
        ca.logic_and(ca.SX.sym("x"), _Swallowed())
        ended = False
        with pytest.raises(KeyboardInterrupt):
            with export._signals_held():
                _python_work(4 * interrupts.RESEND_S)  # repeats arrive in here, recorded
                ended = True
        assert ended
        interrupts.taken()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_caller_with_its_own_handler_keeps_it():
    old = signal.signal(signal.SIGINT, lambda sig, frame: None)
    try:
        with interrupts.installed():
            assert signal.getsignal(signal.SIGINT) is not interrupts.handler
    finally:
        signal.signal(signal.SIGINT, old)

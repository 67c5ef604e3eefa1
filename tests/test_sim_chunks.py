"""A compiled run goes in chunks, Ctrl-C checked between them (issue #19); the loop's state is
carried from chunk to chunk by ``csrc/loop.c``, so the results are bit for bit those of one
call whatever the chunks, a run that stops (a fall) included, and in CasADi's VM too."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time

import numpy as np
import pytest
from sbtwr.core import layout
from sbtwr.run import run_scenario
from sbtwr.scenario import scenarios
from sbtwr.sim import loop

#: (scenario, changes): measured and adaptive (the slow log: estimator state, theta); one that
#: falls inside a chunk.
RUNS = {
    "measured": ("circle_sensors", {"duration": 0.6, "controller.kind": "fbfn"}),
    "falls": ("line", {"duration": 2.0, "initial.state": [0.0, 0.0, 0.0, 0.9]
                       + [0.0] * (len(layout.state()) - 4)}),
}


def _series(name: str, theta_every: int = 7) -> dict[str, np.ndarray]:
    scenario, changes = RUNS[name]
    sim = run_scenario(scenarios.load(scenario, changes), theta_every=theta_every).sim
    out = {k: v for k, v in vars(sim).items() if isinstance(v, np.ndarray)}
    out["status"] = np.array([sim.status])
    return out


@pytest.mark.tools("cc")
@pytest.mark.parametrize("name", RUNS)
def test_chunks_change_no_result(name, monkeypatch):
    monkeypatch.setattr(loop, "FIRST_CHUNK", 10**9)  # the whole run in one call
    one = _series(name)
    monkeypatch.setattr(loop, "FIRST_CHUNK", 5)  # 7 periods (theta_every), then ...
    monkeypatch.setattr(loop, "CHUNK_SECONDS", 0.0)  # ... 7 a chunk: dozens of chunks
    chunked = _series(name)
    assert one.keys() == chunked.keys() and one["t"].size > 50
    for k in one:
        assert np.array_equal(one[k], chunked[k]), k
    if name == "falls":
        assert one["status"][0] != "completed" and one["t"][-1] < 1.0


def test_the_next_chunk_follows_the_loops_speed():
    assert loop._next_chunk(1000, loop.CHUNK_SECONDS, 10) == 1000  # the target: kept
    assert loop._next_chunk(1000, loop.CHUNK_SECONDS * 4, 10) == 250  # 4x slower
    assert loop._next_chunk(1000, 0.0, 10) == 8000  # at most 8 times the last
    assert loop._next_chunk(1000, 100.0, 10) == 10  # at least slow_every, a multiple of it
    assert loop._next_chunk(1000, loop.CHUNK_SECONDS / 2.5, 7) % 7 == 0


@pytest.mark.parametrize("vm", [pytest.param(False, marks=pytest.mark.tools("cc")), True])
def test_ctrl_c_inside_the_loop_comes_out_between_chunks(vm, monkeypatch):
    """SIGINT while the loop runs (compiled, or in CasADi's VM, which swallowed it): a
    KeyboardInterrupt out of the runner's check, long before the run's end, and Python's
    handler back afterwards."""
    if vm:
        monkeypatch.setenv("CC", "no-such-cc")
        monkeypatch.setattr(loop, "_warned_vm", True)
    started = threading.Event()
    real = loop.interruptible

    @contextlib.contextmanager
    def spy():
        with real() as check:
            started.set()
            yield check

    def ctrl_c():
        if started.wait(120):
            time.sleep(0.02)
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(loop, "interruptible", spy)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in `sbtwr`
    loop.compiled_runner.cache_clear()
    threading.Thread(target=ctrl_c, daemon=True).start()
    try:
        with pytest.raises(KeyboardInterrupt) as info:
            run_scenario(scenarios.load("circle_sensors", {"duration": 200.0}))
        assert info.traceback[-1].name == "check"
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, old)
        loop.compiled_runner.cache_clear()

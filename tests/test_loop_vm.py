"""The closed loop in CasADi's VM (``Runner._vm``, no C compiler) evaluates its step through a
``Function.buffer`` bound once to arrays: bit for bit what calling the step each period gives
(the reference loop below), a run that stops (a fall) included, and about 20 times faster
(the calls' conversions were 95 % of a VM run; the bench times it, not this test)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from sbtwr.core import layout
from sbtwr.run import run_scenario
from sbtwr.scenario import scenarios
from sbtwr.sim import loop

#: (scenario, changes): the measured loop with the adaptive controller (sensors, EKF, motors,
#: the slow log); the paper's loop with a plant event; one that falls.
RUNS = {
    "measured": ("hobby_figure8_sensors", {"duration": 0.5, "controller.kind": "fbfn"}),
    "event": ("circle_payload", {"duration": 1.0}),
    "falls": ("line", {"duration": 2.0, "initial.state": [0.0, 0.0, 0.0, 0.9]
                       + [0.0] * (len(layout.state()) - 4)}),
}


def _calls(step, z0, ref, pp, pc, g, sens, consts, slow_every, LOG, SLOW) -> int:
    """The VM loop as plain calls of the step, one a period (what ``_vm`` replaced)."""
    z = z0
    for k in range(ref.shape[0]):
        zn, log, slow = step(z, ref[k], pp[k] if pp.ndim == 2 else pp,
                             pc[k] if pc.ndim == 2 else pc, g, sens[k], consts)
        z = np.asarray(zn).ravel()
        LOG[k] = np.asarray(log).ravel()
        if SLOW.shape[1] and (k + 1) % slow_every == 0:
            SLOW[(k + 1) // slow_every - 1] = np.asarray(slow).ravel()
        if LOG[k, -1] < 0.5:
            return k + 1
    return ref.shape[0]


@pytest.mark.parametrize("name", RUNS)
def test_the_buffered_vm_loop_equals_calling_the_step(name, monkeypatch):
    scenario, changes = RUNS[name]
    sc = scenarios.load(scenario, changes)
    sc = replace(sc, sim=replace(sc.sim, compiled=False))
    seen = []
    buffered = loop.Runner._vm

    def both(self, z0, ref, pp, pc, g, sens, consts, slow_every, LOG, SLOW, check):
        got = buffered(self, z0, ref, pp, pc, g, sens, consts, slow_every, LOG, SLOW, check)
        log, slow = np.full_like(LOG, np.nan), np.full_like(SLOW, np.nan)
        want = _calls(self.step, z0, ref, pp, pc, g, sens, consts, slow_every, log, slow)
        seen.append((got, want, ref.shape[0]))
        assert np.array_equal(LOG[:got], log[:want])
        rows = got // slow_every
        assert np.array_equal(SLOW[:rows], slow[:rows])
        return got

    monkeypatch.setattr(loop.Runner, "_vm", both)
    res = run_scenario(sc)
    (got, want, n), = seen
    assert got == want
    assert (got < n) == (name == "falls") and (res.status == "completed") == (name != "falls")

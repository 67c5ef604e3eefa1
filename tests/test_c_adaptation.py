"""Float adaptation that adapts (issue #13, defect 2): the FBFN controller's C keeps theta as
(hi, lo) pairs and adds each Euler increment with a compensated sum (``c_lower.c_nodes``).

* Why: in a double run of the payload scenario nearly every non-zero per-step increment of
  theta is below half an ulp of float, so a plain float sum drops it (the reported defect:
  in 20 s float changed 1 of 100 posture centres and none of the widths).
* The closed loop: float and double software-in-the-loop runs (C controller on the C plant) of
  the 40 s payload scenario end within 1 mm of each other, and in float every adapted group
  (posture and yaw weights, centres, widths) moves with the double run: its accumulated change
  hi + lo - theta0 equals the double's to a small fraction of that change. hi alone cannot show
  every change (many are below float's resolution of the value itself); the float state's lo
  is read by replaying the float run's inputs through the C controller (ctypes), which must
  reproduce the run's torques exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.host_c import controllers as cctl
from sbtwr.host_c.sil import SilLoop
from sbtwr.run import gains_for
from sbtwr.scenario import scenarios

pytestmark = pytest.mark.tools("cc")  # the C controller in the loop, compiled on the host


@pytest.fixture(scope="module")
def setup():
    sc = scenarios.load("circle_payload")
    ctl = controllers.load("fbfn")
    n = round(40.0 / sc.sim.dt)
    ref = sc.reference_samples()[: n + 1]
    pp = sc.plant_schedule()
    pp = pp[:n] if pp.ndim == 2 else pp
    args = (sc.x0, ref, pp, sc.controller_params.vector(), gains_for(sc, "fbfn"),
            controllers.initial_theta(ctl))
    groups = {g: ctl.theta_index(g) for g in ("W_p", "c_p", "omega_p", "W_y", "c_y", "omega_y")}
    assert sum(len(ix) for ix in groups.values()) == ctl.n_theta
    return sc, args, groups


def test_plain_float_would_lose_most_increments(setup):
    sc, args, groups = setup
    n = 20000
    short = (args[0], args[1][: n + 1], args[2][:n] if args[2].ndim == 2 else args[2],
             *args[3:])
    r = SilLoop("fbfn", sc.sim, real="double").run(*short, theta_every=1)
    th = np.vstack([args[5], r.theta])
    inc = np.diff(th, axis=0)
    nonzero = inc != 0
    before = th[:-1].astype(np.float32)
    lost = ((before + inc.astype(np.float32)) == before) & nonzero
    share = lost.sum() / nonzero.sum()
    print(f"20 s: {nonzero.sum()} non-zero increments, {share:.1%} below float resolution")
    assert share > 0.8
    for name, ix in groups.items():
        if name.startswith(("c_", "omega_")):
            assert lost[:, ix].sum() / nonzero[:, ix].sum() > 0.9, name


def test_float_and_double_closed_loops_agree_and_every_group_adapts(setup):
    sc, args, groups = setup
    _, ref, _, pc, gains, theta0 = args
    runs = {real: SilLoop("fbfn", sc.sim, real=real).run(*args, theta_every=1000)
            for real in ("float", "double")}
    for r in runs.values():
        assert not r.fell and r.x.shape[0] == ref.shape[0]
    f, d = runs["float"], runs["double"]
    gap = np.hypot(f.x[:, 0] - d.x[:, 0], f.x[:, 1] - d.x[:, 1])
    print(f"float vs double position: end {gap[-1]:.2e} m, largest {gap.max():.2e} m")
    assert gap[-1] < 1e-3 and gap.max() < 1e-3

    # the float controller's (hi, lo) state, replayed along the float run
    c = cctl.library("float").controller("fbfn")
    st = c.new_state()
    assert c.init(st, pc, gains) == 0 and c.set_theta(st, theta0) == 0
    u = np.zeros((ref.shape[0] - 1, 2))
    for k in range(ref.shape[0] - 1):
        status, u[k], _ = c.step(st, f.x[k], ref[k])
        assert status == 0
    assert np.array_equal(u, f.u)  # the replay is the run
    active = int(st.struct.active)
    hi = np.array(st.struct.theta[active][:], dtype=float)
    lo = np.array(st.struct.theta_lo[active][:], dtype=float)
    assert np.array_equal(hi, f.theta[-1])
    change_f = (hi + lo) - theta0.astype(np.float32).astype(float)
    change_d = d.theta[-1] - theta0
    for name, ix in groups.items():
        scale = np.abs(change_d[ix]).max()
        err = np.abs(change_f[ix] - change_d[ix]).max() / scale
        moved = np.count_nonzero(change_f[ix])
        print(f"{name}: double change up to {scale:.2e}; float moved {moved}/{ix.size}, "
              f"error {err:.1e} of the change")
        assert moved == ix.size, name
        assert err < 1e-2, name

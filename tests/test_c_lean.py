"""The step without diagnostics (diag_out NULL, the firmware call): ``c_lower.without_output``
removes what only the diagnostics need from the lowered statements and keeps the rest as text,
so u (and theta) must be bit-identical to the step with diag_out, and so must the status
wherever the diagnostics the evaluation computes anyway are finite."""

from __future__ import annotations

import c_support
import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.host_c import controllers as cctl
from sbtwr.robot.params import table_i

pytestmark = pytest.mark.tools("cc")  # the generated C, compiled on the host


def _lean_controllers() -> list[str]:
    text = (c_support.cdir() / "sbtwr_controller.c").read_text()
    specs = cctl.manifest()["controllers"]
    return [n for n, s in specs.items() if f"static _Bool {s['prefix']}_eval_lean(" in text]


def test_the_short_step_has_a_lean_evaluation_and_the_long_one_not():
    # CConfig.lean_max_ops: SMC (about 200 operations) gets one, FBFN (about 3,500) does not.
    assert _lean_controllers() == ["smc"]


@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize("name", ("smc", "fbfn"))
def test_null_diag_gives_the_same_torque_bit_for_bit(name, real):
    ctl = controllers.load(name)
    c = cctl.library(real).controller(name)
    rng = np.random.default_rng(2026)
    x, ref, p, g = c_support.random_inputs(rng, 200, table_i().vector(), ctl.gains())
    x[:50, 2] = rng.uniform(-1e4, 1e4, 50)  # headings of the cost benchmark
    ref[:50, 2] = x[:50, 2] + rng.uniform(-1, 1, 50)
    full, lean = c.new_state(), c.new_state()
    n_ok = 0
    for k in range(len(x)):
        assert c.init(full, p[k], g[k]) == 0 and c.init(lean, p[k], g[k]) == 0
        s_full, u_full, diag = c.step(full, x[k], ref[k])
        s_lean, u_lean, _ = c.step(lean, x[k], ref[k], with_diag=False)
        assert s_lean == s_full, (k, s_full, s_lean, diag)
        assert u_lean.tobytes() == u_full.tobytes(), k
        n_ok += s_full == 0
        if ctl.adaptive:
            assert np.array_equal(full.theta, lean.theta)
    assert n_ok >= 150

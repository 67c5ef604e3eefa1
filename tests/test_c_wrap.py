"""Headings are wrapped before the trigonometry (issue #13, defect 3;
``derive.control.laws.wrap_angle``): the laws are 2 pi-periodic in theta and theta_r, so
adding whole turns to both changes nothing beyond rounding, in the CasADi functions and in the
generated C, up to |theta| = 1e4 rad (the range of the cost benchmark). The cost side
(constant instructions per step whatever the heading) is a `make bench` figure
(``bench/embedded.py``, ``cost_distribution``).
"""

from __future__ import annotations

import re

import c_support
import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.host_c import controllers as cctl
from sbtwr.robot.params import table_i

TURNS = (1, -3, 40, -1591)  # 1591 turns: theta about 1e4 rad


@pytest.mark.tools("cc")
@pytest.mark.parametrize("name", ("smc", "fbfn"))
def test_whole_turns_of_theta_and_theta_r_change_nothing(name):
    ctl = controllers.load(name)
    c = cctl.library("double").controller(name)
    rng = np.random.default_rng(13)
    x, ref, p, g = c_support.random_inputs(rng, 50, table_i().vector(), ctl.gains())
    th = controllers.initial_theta(ctl) if ctl.adaptive else None
    for k in range(len(x)):
        base = ctl.step(x[k], ref[k], p[k], g[k], th)
        status, u0, _, diag0 = c.evaluate(x[k], ref[k], p[k], g[k], th)
        assert status == 0
        for turns in TURNS:
            x2, r2 = x[k].copy(), ref[k].copy()
            x2[2] += 2 * np.pi * turns
            r2[2] += 2 * np.pi * (turns + k % 3 - 1)  # theta_r may be a turn ahead or behind
            shift = 2e-12 * (1 + abs(turns))  # the rounding of 2 pi * turns (rad)
            moved = ctl.step(x2, r2, p[k], g[k], th)
            for a, b in zip(base, moved, strict=True):
                np.testing.assert_allclose(b, a, rtol=1e-9, atol=shift * 1e3)
            status, u1, _, diag1 = c.evaluate(x2, r2, p[k], g[k], th)
            assert status == 0
            np.testing.assert_allclose(u1, u0, rtol=1e-9, atol=shift * 1e3)
            np.testing.assert_allclose(diag1, diag0, rtol=1e-9, atol=shift * 1e3)


def test_the_trigonometry_sees_only_wrapped_headings():
    text = (c_support.cdir() / "sbtwr_controller.c").read_text()
    evals = len(re.findall(r"^static _Bool sbtwr_\w+_eval(_lean)?\($", text, re.M))
    assert evals >= 2  # smc and fbfn, and the evaluations without diagnostics
    assert text.count("const sbtwr_real theta_w = ") == evals
    assert text.count("const sbtwr_real theta_r_w = ") == evals
    for raw in ("x[2]", "x_2", "ref[2]", "ref_2"):
        assert f"SBTWR_SIN({raw})" not in text and f"SBTWR_COS({raw})" not in text
    assert "SBTWR_SIN(theta_w)" in text and "SBTWR_COS(theta_w)" in text

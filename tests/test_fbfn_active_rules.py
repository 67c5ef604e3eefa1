"""The FBFN step on its active rules (issue #21): the threshold, the C's blocks, the bound.

The truncated C (-DSBTWR_ACTIVE_RULES) against the full one (the default, the paper's), both in
double, so that the difference is the truncation alone: what a skipped rule neglects must stay
within the bound ``derive.control.truncation`` states (output: exp(-T) sum_i |W_i| per
network; W_i: exp(-T) lambda_W |a|; c_ij: lambda_C |a W_i| 2 sqrt(omega_i) sqrt(T) exp(-T);
omega_i: lambda_omega |a W_i| T exp(-T) / omega_i), and a rule that is active at every state
(theta0's widths near the upright rest) must give the full step's bits.
"""

from __future__ import annotations

import math
import re

import c_support
import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.derive.control import truncation
from sbtwr.derive.model import symbols
from sbtwr.host_c import controllers as cctl
from sbtwr.robot.params import table_i

pytestmark = pytest.mark.tools("cc")

ACTIVE = ("-DSBTWR_ACTIVE_RULES",)


def test_threshold_keeps_every_relative_bound_and_is_the_least_such():
    t = truncation.relative_threshold()
    assert max(truncation.relative_bounds(t)) <= truncation.RELATIVE
    assert max(truncation.relative_bounds(t - 1e-6)) > truncation.RELATIVE
    # at the default W_max the output bound decides: exp(-T) n W_max = ABSOLUTE
    p = truncation.payload(25)
    assert math.exp(-p["T_default_gains"]) * 25 * 1000.0 == pytest.approx(truncation.ABSOLUTE)


def _rule_of(name: str) -> tuple[str, int]:
    m = re.fullmatch(r"(?:W|c|omega)_([py])\[(\d+)(?:,\w+)?\]", name)
    assert m, name
    return m.group(1), int(m.group(2))


def test_every_rule_has_a_block_that_keeps_exactly_its_parameters():
    """In the generated C each of the 50 rules is one block, and a skipped rule copies its own
    theta and theta_lo entries (W_i, c_i, omega_i) and nothing else: every entry once."""
    text = (cctl.c_dir() / "sbtwr_controller.c").read_text()
    names = controllers.load("fbfn").theta_names
    blocks = re.findall(r"} else \{ /\* skipped.*?\n(.*?)\n    }", text, re.S)
    assert len(blocks) == 50 == text.count("if (SBTWR_RULE_ACTIVE(")
    seen: list[int] = []
    for b in blocks:
        ks = [int(k) for k in re.findall(r"theta_next\[(\d+)\] = theta\[\1\];", b)]
        lo = [int(k) for k in re.findall(r"theta_next_lo\[(\d+)\] = theta_lo\[\1\];", b)]
        assert ks == lo and len({_rule_of(names[k]) for k in ks}) == 1
        rule = _rule_of(names[ks[0]])
        assert sorted(ks) == [k for k, n in enumerate(names) if _rule_of(n) == rule]
        seen += ks
    assert sorted(seen) == list(range(len(names)))


@pytest.mark.parametrize("cc", c_support.COMPILERS)
@pytest.mark.parametrize("real", c_support.REALS)
def test_truncated_build_is_clean_with_strict_warnings(tmp_path, cc, real):
    d = cctl.c_dir()
    proc = c_support.compile_c(cc, real, [d / "sbtwr_controller.c"], tmp_path / "a.o",
                               include=d, extra=ACTIVE)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr


@pytest.fixture(scope="module")
def builds():
    return {"full": cctl.library("double"),
            "active": cctl.CLibrary("double", extra_flags=ACTIVE)}


def _step(lib, x, ref, g, theta):
    """init, set_theta, one step: u, diag and the new theta as its (hi, lo) pair."""
    c = lib.controller("fbfn")
    st = c.new_state()
    assert c.init(st, table_i().vector(), g) == 0 and c.set_theta(st, theta) == 0
    status, u, diag = c.step(st, x, ref)
    assert status == 0, lib.status_name(status)
    half = int(st.struct.active)
    return u, diag, st.theta, np.array(st.struct.theta_lo[half][:], dtype=float)


def test_all_rules_active_near_rest_gives_the_full_steps_bits(builds):
    ctl = controllers.load("fbfn")
    rng = np.random.default_rng(5)
    th0 = controllers.initial_theta(ctl)
    for _ in range(20):
        x, ref = rng.uniform(-0.02, 0.02, 7), rng.uniform(-0.02, 0.02, 7)
        full = _step(builds["full"], x, ref, ctl.gains(), th0)
        act = _step(builds["active"], x, ref, ctl.gains(), th0)
        for a, b in zip(full, act, strict=True):
            assert np.array_equal(a, b)


def _bounds(ctl, g, theta, diag, t):
    """The stated bounds on |full - truncated|: u (2,) and theta_next of the posture
    network's entries (its adaptation signal a_p = T_s Delta_p S1 is in diag)."""
    gn = dict(zip(ctl.gain_names, g, strict=True))
    e = math.exp(-t)
    out_p = e * np.abs(theta[ctl.theta_index("W_p")]).sum()
    out_y = e * np.abs(theta[ctl.theta_index("W_y")]).sum()
    a = abs(gn["dt"] * diag[ctl.diag_names.index("Delta_p")] * diag[ctl.diag_names.index("S1")])
    W, w = theta[ctl.theta_index("W_p")], theta[ctl.theta_index("omega_p")]
    d = ctl.theta_index("c_p").size // W.size
    bound = np.full(theta.size, np.inf)
    bound[ctl.theta_index("W_p")] = gn["lambda_Wp"] * a * e
    bound[ctl.theta_index("c_p")] = np.repeat(gn["lambda_Cp"] * a * np.abs(W) * 2
                                              * np.sqrt(w) * math.sqrt(t) * e, d)
    bound[ctl.theta_index("omega_p")] = gn["lambda_wp"] * a * np.abs(W) * t * e / w
    return 0.5 * (out_p + out_y), bound


def test_truncated_step_within_the_stated_bound_of_the_full_one(builds):
    """Narrow rules (every width at width_max: most rules skipped) at random states and
    adapted parameters: the truncation moves u and the posture network's parameters by no more
    than the bound (plus 1e-12 relative rounding), and it does skip rules."""
    ctl = controllers.load("fbfn")
    spec = builds["full"].controller("fbfn").spec
    rng = np.random.default_rng(11)
    th0 = controllers.initial_theta(ctl)
    n = 100
    x, ref, _, _ = c_support.random_inputs(rng, n, table_i().vector(), ctl.gains())
    thetas = c_support.random_theta(rng, th0, n)
    moved = 0
    for k in range(n):
        gk = ctl.gains()
        gk[ctl.gain_names.index("lambda_Wp")] *= 1e4  # adaptation visible above rounding
        theta = thetas[k].copy()
        for net in ("p", "y"):
            theta[ctl.theta_index(f"omega_{net}")] = gk[ctl.gain_names.index("width_max")]
        theta = c_support.project_theta(theta, gk, spec["theta_bounds"])
        uf, df, thf, lof = _step(builds["full"], x[k], ref[k], gk, theta)
        ua, _, tha, loa = _step(builds["active"], x[k], ref[k], gk, theta)
        t = float(truncation.threshold(25).xreplace(
            {symbols.W_max: gk[ctl.gain_names.index("W_max")]}))
        bu, bth = _bounds(ctl, gk, theta, df, t)
        assert np.all(np.abs(ua - uf) <= bu + 1e-12 * np.abs(uf)), (k, ua - uf, bu)
        # the compensated value hi + lo: most neglected increments are below ulp(hi)
        assert np.all(np.abs((tha - thf) + (loa - lof)) <= bth + 1e-12 * np.abs(thf)), k
        moved += int(np.sum((tha != thf) | (loa != lof)))
    assert moved > 0  # rules were skipped whose full update changed their parameters

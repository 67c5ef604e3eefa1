"""The audit engine and the audit of the printed model."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp
from sbtwr.core.artifacts import generated_dir
from sbtwr.derive.audit.dimensions import DimensionError, dimension
from sbtwr.derive.audit.engine import Probe, classify, is_zero_symbolic
from sbtwr.derive.audit.model import POOL, audit_model
from sbtwr.derive.model import symbols as s

a, b, c = s.alpha, s.Mb, s.cz


@pytest.fixture(scope="module")
def records(model):
    return audit_model(model)


@pytest.fixture(scope="module")
def probe():
    return Probe({})


@pytest.mark.parametrize(
    ("printed", "derived", "verdict"),
    [
        (b * c * sp.sin(a), b * c * sp.sin(a), "matches"),
        (sp.sin(2 * a) / 2, sp.sin(a) * sp.cos(a), "matches"),
        (-b * c * sp.sin(a), b * c * sp.sin(a), "sign error"),
        (b * (s.Ixx - s.Izz) + c, b * (s.Izz - s.Ixx) + c, "sign error"),
        (b * s.R * sp.sin(a), b * c * sp.sin(a), "wrong symbol"),
        (s.Mb * c * s.omega, s.Mb * c * s.omega**2, "missing factor"),
        (s.Ixx + s.Iyy * s.Mb, s.Izz**3 + sp.cos(a), "garbled"),
    ],
)
def test_engine_on_known_cases(probe, printed, derived, verdict):
    assert classify(printed, derived, POOL, probe).verdict == verdict


def test_symbolic_zero_test_is_exact():
    assert is_zero_symbolic(sp.sin(3 * a) - 3 * sp.sin(a) + 4 * sp.sin(a) ** 3)
    assert is_zero_symbolic(1 / (1 - sp.cos(a) ** 2) - 1 / sp.sin(a) ** 2)
    assert not is_zero_symbolic(sp.sin(a) ** 2 + sp.cos(a) ** 2 - 1 + 1e-30 * a)



def test_symbolic_zero_test_with_other_functions_is_exact(monkeypatch):
    """|N|, sign ...: an identity in them as opaque values is proved without simplify, a
    non-identity by an exact non-zero value at a point; only what neither decides reaches
    simplify, which decides it."""
    from sbtwr.derive.audit import engine

    N, R = sp.Symbol("N"), sp.Symbol("R", real=True)
    calls, simplify = [], sp.simplify
    monkeypatch.setattr(engine.sp, "simplify", lambda e: calls.append(e) or simplify(e))
    assert is_zero_symbolic(sp.Abs(N) * sp.sin(a) ** 2 + sp.Abs(N) * sp.cos(a) ** 2
                            - sp.Abs(N))
    assert not is_zero_symbolic(sp.Abs(N) * sp.sin(a) ** 2 - sp.Abs(N) * sp.cos(a) ** 2)
    assert calls == []
    # zero at every point tried (N > 0) but not an identity: simplify says so
    assert not is_zero_symbolic(sp.Abs(N) - N)
    # an identity only through sign(R) |R| = R, not for opaque values: simplify proves it
    assert is_zero_symbolic(sp.sign(R) * sp.Abs(R) - R)
    assert calls == [sp.Abs(N) - N, sp.sign(R) * sp.Abs(R) - R]

def test_dimensions():
    assert dimension(s.Mb * s.g * s.cz) == (1, 2, -2)
    with pytest.raises(DimensionError):
        dimension(s.Mb + s.R)
    with pytest.raises(DimensionError):
        dimension(sp.sin(s.R))


def test_matches_hold_numerically_and_others_differ(records):
    """(e) every 'matches' holds to 1e-12 at the sample states; every other verdict differs."""
    for r in records:
        pv, dv = np.array(r.printed_values), np.array(r.derived_values)
        scale = 1 + np.abs(dv)
        if r.verdict == "matches":
            assert np.all(np.abs(pv - dv) <= 1e-12 * scale), r.quantity
            assert r.symbolic_difference_zero
        else:
            assert np.any(np.abs(pv - dv) > 1e-9 * scale), r.quantity
            assert not r.symbolic_difference_zero


def test_corrected_expressions_equal_the_derivation(model, records):
    """Every corrected expression, evaluated like the print, gives the derived values."""
    from sbtwr.derive.audit.engine import numeric_at_samples
    from sbtwr.derive.model.forms import grouping_values

    groupings = grouping_values(model)
    for r in records:
        if r.verdict == "matches":
            continue
        corrected = sp.sympify(r.corrected, locals={str(k): k for k in POOL})
        vals = numeric_at_samples(corrected, groupings, {})
        np.testing.assert_allclose(vals, r.derived_values, rtol=1e-10, atol=1e-12)


def test_audit_finds_each_known_error(records):
    """The errors found by hand in the print are each reported with the right kind."""
    got = {r.quantity: r.verdict for r in records}
    assert got["g2 (2,1)"] == got["g2 (2,2)"] == "sign error"  # positive torque must push forward
    assert got["g2 (3,2)"] == "sign error"  # differential torque must turn the robot
    assert got["G_alpha"] == "sign error"  # I_xx - I_zz flipped in the cos^2 term
    assert got["K_alpha"] == "wrong symbol"  # I_yy for I_zz
    assert got["f22 term 1"] == "missing factor"  # theta_dot for theta_dot^2
    assert got["f21 term 1"] == "garbled"
    assert got["f23 term 1"] == "garbled"
    assert got["f23 term 2"] == "garbled"
    for q in ("f21 term 2", "f21 term 3", "f22 term 2", "f22 term 3", "g2 (1,1)", "g2 (1,2)",
              "g2 (3,1)", "D_alpha", "H_bar"):
        assert got[q] == "matches", q


def test_model_check_json_matches_the_audit(records):
    data = json.loads((generated_dir() / "model_check.json").read_text())
    assert data["_generated"].startswith("Generated by `make derive`")
    rows = {(r["equation"], r["quantity"]): r for r in data["data"]["records"]}
    for r in records:
        row = rows[(r.equation, r.quantity)]
        assert row["verdict"] == r.verdict
        for key in ("equation", "quantity", "verdict", "printed", "derived"):
            assert key in row

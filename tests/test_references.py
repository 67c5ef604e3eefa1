"""References: rates consistent with the pose by finite differences, and bad specs named."""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr.scenario.references import ReferenceSpecError, make_reference

SPECS = [
    {"shape": "line", "speed": 0.5, "heading": 0.4, "ramp": 3.0},
    {"shape": "circle", "radius": 2.0, "speed": 0.5, "ramp": 3.0},
    {"shape": "circle", "radius": 1.5, "speed": 0.7, "direction": -1, "heading": 1.0},
    {"shape": "figure8", "size": 3.0, "period": 40.0, "ramp": 3.0},
]


@pytest.mark.parametrize("spec", SPECS)
def test_rates_match_finite_differences(spec):
    ref = make_reference(spec)
    h = 1e-5
    t = np.linspace(0.0, 30.0, 301)
    r, rp, rm = ref.sample(t), ref.sample(t + h), ref.sample(t - h)
    d = (rp - rm) / (2 * h)
    # pose follows (8): x_r_dot = v_r cos(theta_r), y_r_dot = v_r sin(theta_r), theta_dot = omega
    np.testing.assert_allclose(d[:, 0], r[:, 3] * np.cos(r[:, 2]), atol=1e-7)
    np.testing.assert_allclose(d[:, 1], r[:, 3] * np.sin(r[:, 2]), atol=1e-7)
    np.testing.assert_allclose(d[:, 2], r[:, 4], atol=1e-6)
    np.testing.assert_allclose(d[:, 3], r[:, 5], atol=1e-6)
    np.testing.assert_allclose(d[:, 4], r[:, 6], atol=1e-6)


def test_starts_from_rest_and_cruises():
    ref = make_reference({"shape": "circle", "radius": 2.0, "speed": 0.5, "ramp": 3.0})
    r0, r5 = ref.sample(0.0), ref.sample(5.0)
    assert r0[3] == 0.0 and r0[4] == 0.0
    assert r5[3] == pytest.approx(0.5) and r5[4] == pytest.approx(0.25)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ({"shape": "spiral"}, "shape = 'spiral'"),
        ({"shape": "circle", "speed": 0.5}, "missing 'radius'"),
        ({"shape": "circle", "radius": -1.0, "speed": 0.5}, "radius = -1.0 must be positive"),
        ({"shape": "line", "speed": float("nan")}, "speed = nan"),
        ({"shape": "line", "speed": 0.5, "colour": 1}, "unknown key"),
        ({"shape": "line", "speed": 0.5, "start": [0.0]}, "start = [0.0]"),
    ],
)
def test_bad_specs(spec, needle):
    with pytest.raises(ReferenceSpecError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        make_reference(spec)

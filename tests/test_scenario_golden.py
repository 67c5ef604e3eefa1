"""Every bundled scenario's metrics equal the golden file (``tests/scenario_golden.py``).

The compiled closed loop reproduces them bit for bit; CasADi's virtual machine (the loop without
a C compiler) within 1e-12 relative. A refactor of the loop that moves any of them is a change
of results and must regenerate the file on purpose.
"""

from __future__ import annotations

import json
import math

import pytest
from sbtwr.scenario.scenarios import available
from scenario_golden import GOLDEN, VARIANTS, key, metrics

GOLD = json.loads(GOLDEN.read_text())


def test_golden_covers_every_bundled_scenario():
    assert set(GOLD) == {key(s, v) for s in available() for v in VARIANTS}


@pytest.mark.tools("cc")
@pytest.mark.parametrize("scenario", sorted(available()))
def test_compiled_loop_reproduces_golden_bit_for_bit(scenario):
    for variant in VARIANTS:
        assert metrics(scenario, variant) == GOLD[key(scenario, variant)], (scenario, variant)


@pytest.mark.parametrize("scenario,variant", [("circle", ""), ("hobby_figure8_sensors", ""),
                                              ("figure8", "fbfn")])
def test_casadi_vm_within_1e_12(scenario, variant):
    got, want = metrics(scenario, variant, compiled=False), GOLD[key(scenario, variant)]
    assert set(got) == set(want)
    for name, value in want.items():
        if isinstance(value, float):
            assert math.isclose(got[name], value, rel_tol=1e-12, abs_tol=1e-15), name
        else:
            assert got[name] == value, name

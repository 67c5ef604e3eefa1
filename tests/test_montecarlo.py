"""Monte Carlo: valid seeded draws, worker-count independence (the Dask path: test_dask.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sbtwr.core.errors import InputError
from sbtwr.robot import params
from sbtwr.studies import montecarlo, study

ROOT = Path(__file__).resolve().parent.parent


def test_draws_are_valid_seeded_and_within_spread():
    a, b = montecarlo.draw(300, seed=7), montecarlo.draw(300, seed=7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, montecarlo.draw(300, seed=8))
    base = params.table_i().vector()
    fixed = [params.names().index(k) for k in montecarlo.EXCLUDED]
    free = [i for i in range(base.size) if i not in fixed and base[i] != 0.0]
    assert np.all(a[:, fixed] == base[fixed])
    assert np.all(a[:, base == 0.0] == 0.0)  # Table I has no rotors: none drawn
    others = a[:, free] / base[free]
    assert others.min() >= 0.7 - 1e-12 and others.max() <= 1.3 + 1e-12
    assert others.min() < 0.72 and others.max() > 1.28  # the whole range is used
    for row in a:
        params.validate(dict(zip(params.names(), row, strict=True)))  # every draw is physical


def test_results_do_not_depend_on_the_number_of_workers():
    kw = {"n": 4, "seed": 3, "duration": 3.0, "variants": ("smc", "fbfn")}
    one = montecarlo.run(workers=1, **kw)
    two = montecarlo.run(workers=2, **kw)
    assert [r["index"] for r in one] == [r["index"] for r in two] == [0, 1, 2, 3] * 2
    for r1, r2 in zip(one, two, strict=True):
        assert r1["rms_position_error_m"] == r2["rms_position_error_m"]
        assert r1["plant"] == r2["plant"]
    summ = montecarlo.summary(two)
    assert [s_["variant"] for s_ in summ] == ["smc", "fbfn"]
    assert all(0.0 <= s_["success_rate"] <= 1.0 for s_ in summ)


def test_success_criterion():
    res = montecarlo.run(n=2, seed=0, duration=2.0, workers=1, variants=("smc",),
                         success_error=0.05)
    # after 2 s the robot is still ~0.3 m off: not a success, though it did not fall
    assert all(not r["fell"] and not r["success"] for r in res)


def test_a_variant_told_the_drawn_plant_differs_from_the_nominal_one():
    res = montecarlo.run(n=1, seed=2, duration=1.0, workers=1,
                         variants=("smc", "smc:model=plant"))
    assert [r["variant"] for r in res] == ["smc", "smc:model=plant"]
    assert res[0]["plant"] == res[1]["plant"]
    assert res[0]["control_effort_n2m2s"] != res[1]["control_effort_n2m2s"]


def test_cli_writes_summary_and_plot(tmp_path):
    out = tmp_path / "mc"
    proc = subprocess.run([sys.executable, "-m", "runtime", "montecarlo", "--n", "3",
                           "--duration", "2", "--workers", "2", "--out", str(out),
                           "--variants", "smc", "fbfn:nominal_weight=1"], cwd=ROOT,
                          capture_output=True, text=True, check=True)
    assert "success [%]" in proc.stdout and "nominal_weight=1" in proc.stdout
    phi = study.layer_value("default")  # the generated default boundary layer
    for f in ("summary.md", "summary.json", "montecarlo.json",
              f"montecarlo_circle_phi{phi:g}.png"):
        assert (out / f).is_file()


def test_bad_arguments_are_named():
    with pytest.raises(InputError, match=r"variants\[0\] = 'pid': unknown controller 'pid'"):
        montecarlo.run(n=1, variants=("pid",))
    with pytest.raises(InputError, match=r"variants\[0\] = 'smc_nominal'"):
        montecarlo.run(n=1, variants=("smc_nominal",))
    with pytest.raises(InputError, match=r"^n = 0: must be an integer >= 1"):
        montecarlo.run(n=0)
    with pytest.raises(InputError, match=r"^spread = 1.5: must be a number >= 0 and < 1"):
        montecarlo.run(spread=1.5)
    with pytest.raises(InputError, match=r"spread = 1\.5"):
        montecarlo.draw(3, 0, spread=1.5)

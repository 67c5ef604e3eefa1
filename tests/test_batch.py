"""Batched study runs: the same numbers as the per-run path, in task order; the compiled
feasibility solve equals CasADi's virtual machine."""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr.robot import files, params
from sbtwr.run import run_scenario
from sbtwr.scenario import feasibility, scenarios
from sbtwr.studies import batch, montecarlo
from sbtwr.studies import robot_montecarlo as robot_mc


def test_batches_keep_order_and_cover_every_task():
    tasks = list(range(23))
    for workers in (1, 2, 5, 40):
        parts = batch.batches(tasks, workers)
        assert [t for p in parts for t in p] == tasks
        assert all(parts) and len(parts) <= max(1, workers * batch.BATCHES_PER_WORKER)
        sizes = [len(p) for p in parts]
        assert max(sizes) - min(sizes) <= 1


def test_a_batch_gives_the_metrics_of_the_per_run_path():
    plants = montecarlo.draw(2, seed=4)
    changes = (("duration", 1.5),)
    tasks = [montecarlo.Task(i, tuple(map(float, p)), v, "circle", changes, 0.05)
             for v in ("smc", "fbfn") for i, p in enumerate(plants)]
    got = montecarlo.run_tasks(tasks)
    for task, r in zip(tasks, got, strict=True):
        sc = scenarios.load("circle", dict(changes))  # the per-run path, from scratch
        plant = params.validate(dict(zip(params.names(), task.plant, strict=True)))
        res = run_scenario(sc.with_changes(plant=plant, plant_events=()), task.variant)
        assert r["index"] == task.index and r["variant"] == res.variant
        assert {k: r[k] for k in res.metrics} == res.metrics  # bit for bit, every metric
    assert got[0]["rms_position_error_m"] != got[1]["rms_position_error_m"]  # the draws differ


@pytest.mark.tools("cc")  # the measured loop, compiled (CasADi's VM: minutes)
def test_a_whole_robot_batch_gives_the_metrics_of_the_per_run_path():
    """``robot_montecarlo.run_tasks`` (the batch's ``Shared``: files read and the reference
    sampled once, read-only) against each draw loaded and run from scratch."""
    study = robot_mc.load("robot", n=2, duration=1.5)
    tasks = [t for t in robot_mc.tasks(study) if t.scenario == study.scenarios[0]]
    got = robot_mc.run_tasks(tasks)
    for task, r in zip(tasks, got, strict=True):
        sc = scenarios.load(task.scenario, dict(task.changes), origin="draw")
        m = run_scenario(sc, task.variant).metrics
        assert {k: r[k] for k in r if k in m} == {k: m[k] for k in r if k in m}  # bit for bit
        assert r["final_position_error_m"] == m["final_position_error_m"]
    assert got[0]["final_position_error_m"] != got[1]["final_position_error_m"]


def test_shared_keeps_one_reference_per_reference():
    shared = batch.Shared()
    a = shared.scenario("circle", {"duration": 2.0, "plant.scale": {"Mb": 1.2}}, "draw")
    b = shared.scenario("circle", {"duration": 2.0, "plant.scale": {"Mb": 0.8}}, "draw")
    c = shared.scenario("circle", {"duration": 3.0}, "draw")
    assert a.plant.vector().tolist() != b.plant.vector().tolist()
    assert a.plant.vector().tolist() == scenarios.load(
        "circle", {"duration": 2.0, "plant.scale": {"Mb": 1.2}}).plant.vector().tolist()
    ra = shared.reference(a)
    assert shared.reference(b) is ra and not ra.flags.writeable
    np.testing.assert_array_equal(ra, a.reference_samples())
    assert shared.reference(c).shape[0] == 3001 != ra.shape[0]


def test_a_robot_file_rewritten_is_read_again(tmp_path):
    """The parsed robot files are kept by their text: a rewrite of the same size (within the
    file clock's resolution) is seen, and a caller's change never reaches the next reader."""
    f = tmp_path / "r.toml"
    f.write_text("[a]\nx = 1\n")
    _, doc = files.read(f)
    doc["a"]["x"] = 5
    assert files.read(f)[1] == {"a": {"x": 1}}
    f.write_text("[a]\nx = 2\n")
    assert files.read(f)[1] == {"a": {"x": 2}}


def test_map_batches_in_this_process_and_in_workers_agree():
    kw = {"desc": "test"}
    one = batch.map_batches(_squares, list(range(7)), workers=1, **kw)
    two = batch.map_batches(_squares, list(range(7)), workers=2, **kw)
    assert one == two == [k * k for k in range(7)]


def _squares(part: list[int]) -> list[int]:
    return [k * k for k in part]


@pytest.mark.tools("cc")
@pytest.mark.parametrize("name", ["figure8", "circle"])
def test_compiled_feasibility_equals_the_virtual_machine(name):
    """Compiled, on the rows that change by more than rounding (``SAME``): the values of
    solving every row in CasADi's virtual machine (figure8: every row changes; the circle's
    rates are constant but for rounding after the ramp)."""
    sc = scenarios.load(name, {"duration": 6.0})
    ref = sc.reference_samples()
    p = sc.plant.vector()
    got = feasibility.requirements(ref, p)
    cols = [ref[:, feasibility.ref_columns()[k]]
            for k in ("vdot_r", "v_r", "omega_r", "omegadot_r")]
    alpha, res, tau = feasibility._solver(ref.shape[0])(*cols, p)
    assert feasibility._compiled(feasibility._CHUNK) is not None
    tol = {"rtol": 0.0, "atol": 0.0 if name == "figure8" else 1e-12}
    np.testing.assert_allclose(got[0], np.asarray(alpha).ravel(), **tol)
    np.testing.assert_allclose(got[1], np.asarray(res).ravel(), **tol)
    np.testing.assert_allclose(got[2], np.asarray(tau).T, **tol)
    solved = np.unique(feasibility._anchors(np.stack(cols))).size
    assert solved < ref.shape[0] if name == "circle" else solved == ref.shape[0]


def test_a_read_only_reference_keeps_its_rows_and_a_writable_one_does_not():
    sc = scenarios.load("circle", {"duration": 3.0})
    ref = sc.reference_samples()
    p = sc.plant.vector()
    expected = feasibility.requirements(ref.copy(), p)
    ref.flags.writeable = False
    feasibility.requirements(ref, p)
    assert feasibility._last[0] is ref  # kept for the next draw of a batch
    for got, want in zip(feasibility.requirements(ref, 1.1 * p), feasibility.requirements(
            ref.copy(), 1.1 * p), strict=True):
        np.testing.assert_array_equal(got, want)
    writable = ref.copy()
    feasibility.requirements(writable, p)
    assert feasibility._last[0] is ref  # a writable array is never kept (it could change)
    for got, want in zip(feasibility.requirements(ref, p), expected, strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("robot", ["hobby_circle_sensors", "circle"])
def test_the_newton_steps_of_the_steady_tilt_have_converged(robot):
    """``feasibility._NEWTON`` steps give what twice as many give, on every row that has a
    solution, over accelerations whose tilt reaches the solver's clamp (and the same rows have
    none): fewer steps (a cheaper check per drawn plant) change no answer."""
    p = scenarios.load(robot).plant.vector()
    n = 2000
    rows = [np.linspace(-12.0, 12.0, n), np.tile([0.0, 1.0, 2.0, 0.5], n // 4),
            np.tile([0.0, 0.5, 1.0, 2.0, -1.5], n // 5), np.tile([0.0, 3.0], n // 2)]
    few = [np.asarray(o) for o in feasibility._solver(n)(*rows, p)]
    many = [np.asarray(o) for o in feasibility._solver(n, 2 * feasibility._NEWTON)(*rows, p)]
    solved = np.abs(many[1].ravel()) <= 1e-6 * (1 + np.abs(rows[0]))
    assert 0.5 * n < solved.sum() < n and np.abs(many[0].ravel()[solved]).max() > 1.4
    assert np.array_equal(solved, np.abs(few[1].ravel()) <= 1e-6 * (1 + np.abs(rows[0])))
    np.testing.assert_allclose(few[0].ravel()[solved], many[0].ravel()[solved], rtol=0,
                               atol=1e-14)
    np.testing.assert_allclose(few[2][:, solved], many[2][:, solved], rtol=1e-13, atol=1e-12)

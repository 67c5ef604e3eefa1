"""The Dask path of both Monte Carlo studies (parameter draws, runtime/studies/montecarlo.py;
the whole robot, runtime/studies/robot_montecarlo.py) gives what local worker processes give,
on one LocalCluster of two worker processes shared by this module's tests (a cluster's start
is ~4 s of CPU)."""

from __future__ import annotations

import pytest
from sbtwr.studies import montecarlo
from sbtwr.studies import robot_montecarlo as robot_mc
from test_robot_mc import _study

# the cluster's own shutdown (its processes, sockets and event loop) may warn; the tests'
# assertions are on the results
pytestmark = [pytest.mark.filterwarnings("ignore::DeprecationWarning"),
              pytest.mark.filterwarnings("ignore::ResourceWarning"),
              pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning"),
              pytest.mark.xdist_group("dask")]  # one worker starts the cluster, once


@pytest.fixture(scope="module")
def scheduler():
    """The address of a local Dask cluster: two worker processes, one thread each."""
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


def test_dask_local_cluster_gives_the_same_results(scheduler):
    kw = {"n": 3, "seed": 5, "duration": 2.0, "variants": ("smc",)}
    local = montecarlo.run(workers=1, **kw)
    remote = montecarlo.run(scheduler=scheduler, **kw)
    assert [r["rms_position_error_m"] for r in remote] == [r["rms_position_error_m"]
                                                           for r in local]


@pytest.mark.tools("cc")  # the whole robot's compiled loop, built on the host
def test_local_processes_equal_a_dask_cluster(tmp_path, scheduler):
    st = _study(tmp_path)
    local = robot_mc.run(st, workers=1)
    remote = robot_mc.run(st, scheduler=scheduler)
    assert [r["index"] for r in remote] == [0, 1, 2]
    assert [r["final_position_error_m"] for r in remote] == [
        r["final_position_error_m"] for r in local]

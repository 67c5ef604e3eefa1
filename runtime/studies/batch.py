"""Many runs per worker: a study's tasks in batches, each batch one call in one process.

A study is many closed-loop runs of one compiled loop that differ only in data (a plant, a
seed, sensor errors). Sent one by one to a pool, every run pays its own pickling, its own
scenario load and reference sampling, and the pool's round trip; sent in batches, a worker
loads what the batch shares once (``group``) and keeps the compiled loop it built for the
first run (``sim.loop.compiled_runner`` is cached per process) for every other one. Results
come back in task order whatever the number of workers or the order batches finish in, so a
study's numbers do not depend on how it was spread.

``map_batches`` runs a batch function over batches locally (processes; 1 worker: this
process) or on a Dask cluster (``dask.distributed``): the same call either way. ``Shared`` is
what the runs of one batch share: each scenario's document read once, each reference sampled
once.
"""

from __future__ import annotations

import itertools
import json
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

import numpy as np

from ..core import progress
from ..scenario import scenarios

T = TypeVar("T")
R = TypeVar("R")

#: Batches per worker: enough that the last batches balance the load, few enough that the
#: per-batch cost (a process round trip, a scenario load) stays small against the runs.
BATCHES_PER_WORKER = 4


def batches(tasks: Sequence[T], workers: int,
            per_worker: int = BATCHES_PER_WORKER) -> list[list[T]]:
    """``tasks`` cut into contiguous batches of nearly equal size (order kept): about
    ``per_worker`` a worker, at least one task each."""
    n = len(tasks)
    count = max(1, min(n, workers * per_worker))
    edges = [round(k * n / count) for k in range(count + 1)]
    return [list(tasks[a:b]) for a, b in itertools.pairwise(edges) if b > a]


class Shared:
    """What the runs of one batch share, kept for the batch's life (one ``run_tasks`` call).

    ``scenario`` loads a scenario's files once and gives each run its document with the
    run's changes (``Scenario.updated``: the same check, the same ``Scenario`` as
    ``scenarios.load(name, changes)``, without parsing the TOML files again); ``reference``
    samples a reference once for every run whose reference is the same (a drawn plant or a
    sensor seed does not change it) and returns it read-only, so the feasibility check keeps
    its solved rows for the next draw (``scenario.feasibility._rows``).
    """

    def __init__(self) -> None:
        self._bases: dict[str, scenarios.Scenario] = {}
        self._refs: dict[tuple[Any, ...], np.ndarray] = {}

    def scenario(self, name: str, changes: Mapping[str, Any], origin: str
                 ) -> scenarios.Scenario:
        """``scenarios.load(name, changes, origin=origin)``, the files read once a batch."""
        if name not in self._bases:
            self._bases[name] = scenarios.load(name)
        return self._bases[name].updated(changes, origin)

    def reference(self, sc: scenarios.Scenario) -> np.ndarray:
        """``sc.reference_samples()`` (steps + 1, n_ref), read-only, sampled once for every
        scenario of the batch with the same reference: the same table, file, times and
        controller model (a waypoint path's default acceleration follows from the model)."""
        key = (sc.source, json.dumps(sc.settings["reference"], sort_keys=True, default=repr),
               sc.controller_params.vector().tobytes(), sc.duration, sc.sim.dt)
        if key not in self._refs:
            ref = np.array(sc.reference_samples())  # owns its data: feasibility may keep it
            ref.flags.writeable = False
            self._refs[key] = ref
        return self._refs[key]


def map_batches(run_batch: Callable[[list[T]], list[R]], tasks: Sequence[T], desc: str, *,
                workers: int | None = None, scheduler: str | None = None) -> list[R]:
    """``run_batch`` over batches of ``tasks``; the results of every task, in task order.

    Parameters
    ----------
    run_batch : callable
        list of tasks -> list of results (one per task, in order); importable by the workers
        (a module-level function), tasks picklable.
    tasks : sequence
        The study's tasks.
    desc : str
        The progress bar's text (one step per task).
    workers : int, optional
        Local processes (default: all cores; 1 runs in this process).
    scheduler : str, optional
        A Dask scheduler address (``tcp://host:8786``); then ``workers`` is not used.
    """
    if scheduler:
        return _on_dask(run_batch, tasks, desc, scheduler)
    workers = workers or os.cpu_count() or 1
    parts = batches(tasks, workers)
    done: dict[int, list[R]] = {}
    with progress.bar(len(tasks), desc) as bar:
        if workers == 1:
            for k, part in enumerate(parts):
                done[k] = run_batch(part)
                bar.update(len(part))
        else:
            with ProcessPoolExecutor(max_workers=min(workers, len(parts))) as pool:
                futures = {pool.submit(run_batch, part): k for k, part in enumerate(parts)}
                for fut in as_completed(futures):
                    k = futures[fut]
                    done[k] = fut.result()
                    bar.update(len(parts[k]))
    return [r for k in range(len(parts)) for r in done[k]]


def _on_dask(run_batch: Callable[[list[T]], list[R]], tasks: Sequence[T], desc: str,
             scheduler: str) -> list[R]:
    """``map_batches`` on the Dask cluster at ``scheduler`` (its workers' threads as workers)."""
    from dask.distributed import Client
    from dask.distributed import as_completed as dask_completed

    with Client(scheduler) as client:
        workers = max(1, sum(client.nthreads().values()))
        parts = batches(tasks, workers)
        futures = client.map(run_batch, parts, pure=False)
        index = {f.key: k for k, f in enumerate(futures)}
        with progress.bar(len(tasks), desc) as bar:
            for fut in dask_completed(futures):
                bar.update(len(parts[index[fut.key]]))
        results: list[Any] = client.gather(futures)
    return [r for part in results for r in part]

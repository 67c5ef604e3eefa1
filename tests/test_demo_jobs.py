"""The demo's jobs (``sbtwr.commands.demo.run_jobs``): on forked workers each job's result
under its name, as in one process; an error in a job reaches the caller."""

from __future__ import annotations

import os

import pytest
from sbtwr.commands import demo


def _square(k: int) -> tuple[int, int]:
    return k * k, os.getpid()


def _fails() -> None:
    raise ValueError("job failed")


def test_jobs_on_two_workers_give_what_one_process_gives():
    jobs = [(f"j{k}", _square, (k,)) for k in range(6)]
    forked = demo.run_jobs(jobs, workers=2)
    serial = demo.run_jobs(jobs, workers=1)
    assert {n: v for n, (v, _) in forked.items()} == {n: v for n, (v, _) in serial.items()}
    assert sorted(forked) == [f"j{k}" for k in range(6)]
    assert {pid for _, pid in serial.values()} == {os.getpid()}
    assert os.getpid() not in {pid for _, pid in forked.values()}  # ran in the workers


def test_a_failing_job_raises_in_the_caller():
    with pytest.raises(ValueError, match="job failed"):
        demo.run_jobs([("ok", _square, (2,)), ("bad", _fails, ())], workers=2)

"""Timing helpers: medians of repeated runs after a warm-up; two programs interleaved."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Timing:
    """Wall-clock seconds of ``repeats`` runs after ``warmup`` discarded ones."""

    samples: tuple[float, ...]

    @property
    def median(self) -> float:
        return statistics.median(self.samples)

    @property
    def spread(self) -> float:
        """(max - min) / median of the samples."""
        return (max(self.samples) - min(self.samples)) / self.median


def measure(fn: Callable[[], object], repeats: int = 7, warmup: int = 1) -> Timing:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return Timing(tuple(out))


@dataclass(frozen=True)
class Paired:
    """Seconds of two programs timed alternately (a, b, a, b, ...): ``a[k]`` and ``b[k]`` ran
    one right after the other, so a load that comes and goes hits both of a pair alike."""

    a: tuple[float, ...]
    b: tuple[float, ...]

    @property
    def ratios(self) -> tuple[float, ...]:
        """a[k] / b[k] of each alternation."""
        return tuple(x / y for x, y in zip(self.a, self.b, strict=True))

    @property
    def ratio(self) -> float:
        """The median of the per-alternation ratios."""
        return statistics.median(self.ratios)

    @property
    def ratio_of_minima(self) -> float:
        """min(a) / min(b): each program at its least disturbed."""
        return min(self.a) / min(self.b)

    @property
    def ratio_range(self) -> tuple[float, float]:
        """The 10th and 90th percentiles of the per-alternation ratios."""
        q = statistics.quantiles(self.ratios, n=10, method="inclusive")
        return q[0], q[-1]


def interleave(a: Callable[[], Sequence[float]], b: Callable[[], Sequence[float]],
               alternations: int = 21, warmup: int = 1) -> tuple[Paired, ...]:
    """Run ``a`` and ``b`` alternately ``alternations`` times after ``warmup`` pairs; each
    returns the seconds it measured itself on one or more clocks (a program timed inside, or
    ``timed(fn)``: wall and CPU). One ``Paired`` a clock. The order within a pair swaps every
    alternation (a b, b a, ...) so neither always runs second."""
    for _ in range(warmup):
        a(), b()
    ta, tb = [], []
    for k in range(alternations):
        if k % 2:
            tb.append(b())
            ta.append(a())
        else:
            ta.append(a())
            tb.append(b())
    return tuple(Paired(tuple(x[c] for x in ta), tuple(y[c] for y in tb))
                 for c in range(len(ta[0])))


def timed(fn: Callable[[], object]) -> Callable[[], tuple[float, float]]:
    """``fn`` as a callable returning its (wall-clock, CPU) seconds (for ``interleave``; the
    CPU time of this process: time off the CPU, waiting for a core, is not in it)."""
    def run() -> tuple[float, float]:
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        return time.perf_counter() - t0, time.process_time() - c0
    return run

"""Where users wait (issue #21): ``make demo`` (its first run on an empty build cache and its
second, caches warm), ``make test-quick`` and ``make test``, as wall-clock seconds of the
commands those targets run, one after another, with the CPU (user + sys of the command and
its children) and the load average beside them: the targets hold on the idle 2-core machine,
so a loaded one is reported as such, not hidden.

``make demo`` = ``python -m derive --if-stale`` + ``sbtwr demo --out <folder>``; the first
run gets a fresh ``SBTWR_CACHE`` (every C library compiled, as on a new machine), the second
the same cache. The tests run as the Makefile runs them (``pytest -n <jobs> --dist loadgroup``,
``--quick`` for the quick loop) on the machine's own build cache (warm after one run).
Everything runs with Python's default of writing bytecode caches; where the environment sets
``PYTHONDONTWRITEBYTECODE`` (some sandboxes do: every process then compiles the project's
modules and pytest rewrites every test module's asserts again, about 3 s of each worker's
collection), the tests are timed that way too, reported beside, without a target.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: name -> target [s] (wall clock, the idle 2-core machine).
TARGETS = {"make demo, first run (empty build cache)": None,
           "make demo, second run": 180.0, "make test-quick": 60.0, "make test": 180.0}


@dataclass(frozen=True)
class Wait:
    """One command's wall clock [s], CPU [s] (user + sys, children included), load average
    (1 min) before it, and exit status."""

    name: str
    wall: float
    cpu: float
    load: float
    status: int


def timed(name: str, argv: Sequence[Sequence[str]], env: dict[str, str] | None = None,
          cwd: Path = ROOT) -> Wait:
    """Run the commands ``argv`` one after another; their summed wall clock and CPU."""
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    status = 0
    for cmd in argv:
        status = subprocess.run(list(cmd), cwd=cwd, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, check=False).returncode or status
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return Wait(name, wall, cpu, load, status)


def jobs() -> int:
    """The Makefile's JOBS: one pytest worker a core, at most 4."""
    return min(4, os.cpu_count() or 2)


#: The variable that stops Python writing bytecode caches.
NO_BYTECODE = "PYTHONDONTWRITEBYTECODE"


def measure(python: str = sys.executable) -> list[Wait]:
    """The four waits of ``TARGETS``, in order, with bytecode caches written (Python's
    default); then, if the environment sets ``NO_BYTECODE``, the tests again as it has it."""
    out = []
    default = {k: v for k, v in os.environ.items() if k != NO_BYTECODE}
    with tempfile.TemporaryDirectory(prefix="sbtwr-waits-") as tmp:
        env = {**default, "SBTWR_CACHE": str(Path(tmp) / "cache")}
        for k, name in enumerate(list(TARGETS)[:2]):
            out.append(timed(name, [[python, "-m", "derive", "--if-stale"],
                                    [python, "-m", "sbtwr", "demo", "--out",
                                     str(Path(tmp) / f"results{k}")]], env))
    pytest = [python, "-m", "pytest", "-n", str(jobs()), "--dist", "loadgroup", "-q",
              "-p", "no:cacheprovider"]
    out.append(timed("make test-quick", [[*pytest, "--quick"]], default))
    out.append(timed("make test", [pytest], default))
    if os.environ.get(NO_BYTECODE):
        for name, argv in (("make test-quick", [*pytest, "--quick"]), ("make test", pytest)):
            out.append(timed(f"{name}, {NO_BYTECODE}={os.environ[NO_BYTECODE]} (as here)",
                             [argv]))
    return out


def lines(waits: Sequence[Wait]) -> list[str]:
    """The section's markdown: the table and each target's verdict."""
    rows = ["| what | wall [s] | CPU [s] | load before | exit |", "|---|---:|---:|---:|---:|"]
    rows += [f"| {w.name} | {w.wall:.0f} | {w.cpu:.0f} | {w.load:.1f} | {w.status} |"
             for w in waits]
    verdicts = []
    for w in waits:
        target = TARGETS.get(w.name)
        if target is None:
            continue
        ok = w.status == 0 and w.wall <= target
        what = "met" if ok else "not met"
        verdicts.append(f"* {w.name} at most {target:.0f} s: **{what}** ({w.wall:.0f} s"
                        f"{'' if w.status == 0 else f', exit {w.status}'})")
    return [*rows, "", *verdicts]


def section() -> list[str]:
    """BENCHMARKS.md's section."""
    waits = measure()
    intro = " ".join(__doc__.split("\n\n")[:2]).replace("\n", " ").replace("``", "`")
    return ["## 9. Waiting: make demo, make test-quick, make test", "", intro, "",
            *lines(waits), "",
            f"The machine: {os.cpu_count()} cores; the load average is the 1-minute one before "
            "each command (other work on the machine shows there)."]

"""Shared fixtures (the derived model, once per session) and the hooks of the tool-dependent
tests (``@pytest.mark.tools``, see ``tools.py``)."""

from __future__ import annotations

import fcntl
import functools
import pickle
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

import tools  # noqa: E402  (tests/ is on sys.path from here on)

#: Tools ``--quick`` keeps: the host compiler, whose builds are cached (~/.cache/sbtwr).
QUICK_TOOLS = frozenset({"cc"})


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--quick", action="store_true",
                     help="`make test-quick`: leave out the slow tests, those that need a tool "
                          "other than the host compiler, and those that run the derivation "
                          "(SymPy); the summary lists what was left out")


def _derives(path: Path, memo: dict[Path, bool] = {}) -> bool:  # noqa: B006 (a cache)
    """The test module runs the derivation (imports ``sbtwr.derive``)."""
    if path not in memo:
        text = path.read_text()
        memo[path] = "sbtwr.derive" in text or "from sbtwr import derive" in text
    return memo[path]


#: Whole modules ``--quick`` leaves out besides, and why (the longest of the rest, measured).
QUICK_LEFT_OUT = {
    "test_c_flags.py": "builds the C library under every flag of the matrix",
    "test_c_example.py": "builds the C example as a user does (make, CMake)",
    "test_c_concurrency.py": "threaded stress of the C library's snapshots",
    "test_results_figures.py": "renders whole results folders (a short demo, figures, HTML)",
    "test_inputs_property.py": "property tests (hypothesis, 2,000+ examples)",
    "test_dask.py": "starts a Dask cluster",
    "test_figure_layout.py": "draws every kind of figure and measures its text and legends "
                             "(a third of the quick run's CPU before it was left out)",
}
_FIGURES = "draws the summary figure (matplotlib: seconds of CPU a figure)"
#: Single tests ``--quick`` leaves out besides (their function name), and why.
QUICK_LEFT_OUT_TESTS = {
    "test_casadi_vm_within_1e_12": "CasADi's virtual machine on whole scenarios (the compiled "
                                   "loop's golden test runs)",
    "test_the_api_example_runs_verbatim": "runs the README's API example whole",
    "test_the_readme_example_runs_verbatim": "runs the README's Python example whole (an FBFN "
                                             "run and its figures)",
    # the CLI writing whole results folders with their figures (a summary figure is ~3 s of
    # CPU, most of these tests' time); the CLI's other tests write with --no-plots and run
    "test_simulate_writes_results_via_the_checkout_alias": _FIGURES,
    "test_a_results_directory_is_written_fresh": _FIGURES,
    "test_plot_kinds_return_figures": _FIGURES,
    "test_no_backend_is_forced": _FIGURES,
    # a quarter of the quick run's time (measured 24 Dec 2026, junit: 180 of 713 s): the
    # identification's fits on simulated logs
    "test_round_trip_of_one_short_log": "identifies a robot from a simulated log (the "
                                        "longest quick test: 14 % of the quick run)",
    "test_excite_writes_a_scenario_that_runs_and_expects_intervals": "designs, runs and "
                                                                     "identifies an excitation "
                                                                     "(10 % of the quick run)",
}


def quick_reason(item: pytest.Item) -> str | None:
    """Why ``--quick`` leaves ``item`` out, or None if it runs."""
    if item.path.name in QUICK_LEFT_OUT:
        return QUICK_LEFT_OUT[item.path.name]
    name = getattr(item, "originalname", item.name)
    if name in QUICK_LEFT_OUT_TESTS:
        return QUICK_LEFT_OUT_TESTS[name]
    if item.get_closest_marker("slow"):
        return "slow (fuzzing, MISRA, Cortex-M4F under QEMU, wheel install)"
    needs = sorted({t for m in item.iter_markers("tools") for t in m.args} - QUICK_TOOLS)
    if needs:
        return "needs " + ", ".join(needs)
    if {"mech", "model"} & set(getattr(item, "fixturenames", ())) or _derives(item.path):
        return "runs the derivation (SymPy; `make derive`, the full `make test`)"
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """``--quick``: deselect what ``quick_reason`` names. Then long tests first (slow ones, and
    the xdist groups: modules kept on one worker for a costly module fixture): xdist hands tests
    out in this order, so a long test collected last would leave the other worker idle at the
    end."""
    if config.getoption("--quick"):
        left: dict[str, int] = {}
        keep, dropped = [], []
        for item in items:
            why = quick_reason(item)
            if why is None:
                keep.append(item)
            else:
                dropped.append(item)
                left[why] = left.get(why, 0) + 1
        config.hook.pytest_deselected(items=dropped)
        items[:] = keep
        config.stash[QUICK_LEFT] = left
        if hasattr(config, "workeroutput"):  # an xdist worker: its controller prints the list
            config.workeroutput["quick_left"] = left
    items.sort(key=lambda item: not (item.get_closest_marker("slow")
                                     or item.get_closest_marker("xdist_group")))


QUICK_LEFT = pytest.StashKey[dict]()


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error) -> None:
    """xdist's controller collects nothing itself: it takes ``--quick``'s list of what it left
    out from a worker (each worker collects, and leaves out, the same tests)."""
    left = getattr(node, "workeroutput", {}).get("quick_left")
    if left is not None:
        node.config.stash[QUICK_LEFT] = left


def pytest_runtest_setup(item: pytest.Item) -> None:
    for mark in item.iter_markers("tools"):
        absent = tools.missing(*mark.args)
        if absent:
            tools.unavailable(*absent)


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    """After the run, every skipped test: those skipped for want of tools by file (with the
    command that installs the tools), the others by reason (``-r`` leaves skips out)."""
    stats = terminalreporter.stats
    seen: dict[str, set[str]] = {}  # file -> node ids of every test reported
    for reports in stats.values():
        for rep in reports:
            if hasattr(rep, "nodeid") and rep.nodeid:
                seen.setdefault(rep.nodeid.split("::")[0], set()).add(rep.nodeid)
    by_file: dict[str, dict[str, list]] = {}  # file -> function -> [count, tool names]
    other: dict[str, int] = {}
    for rep in stats.get("skipped", []):
        reason = rep.longrepr[2] if isinstance(rep.longrepr, tuple) else str(rep.longrepr)
        reason = reason.removeprefix("Skipped: ")
        if not reason.startswith(tools.REASON):
            other[reason] = other.get(reason, 0) + 1
            continue
        names = reason.removeprefix(tools.REASON).split(" (")[0].split(", ")
        path, _, function = rep.nodeid.partition("::")
        entry = by_file.setdefault(path, {}).setdefault(function.split("[")[0], [0, set()])
        entry[0] += 1
        entry[1].update(names)
    tr = terminalreporter
    left = config.stash.get(QUICK_LEFT, None)
    if left:
        tr.write_sep("=", f"--quick left out {sum(left.values())} tests (`make test` runs them)",
                     yellow=True)
        for why, n in sorted(left.items()):
            tr.write_line(f"  [{n}] {why}")
    if by_file:
        absent = sorted(set().union(*(e[1] for f in by_file.values() for e in f.values())))
        total = sum(e[0] for f in by_file.values() for e in f.values())
        tr.write_sep("=", f"{total} tests skipped for want of tools: {', '.join(absent)}",
                     yellow=True)
        for path, functions in sorted(by_file.items()):
            n = sum(e[0] for e in functions.values())
            names = ", ".join(sorted(set().union(*(e[1] for e in functions.values()))))
            if n == len(seen.get(path, ())):
                tr.write_line(f"  {path}: all {n} ({names})")
            else:
                listed = ", ".join(f"{fn}{f' [{e[0]}]' if e[0] > 1 else ''}"
                                   for fn, e in sorted(functions.items()))
                tr.write_line(f"  {path}: {n} of {len(seen[path])} ({names}): {listed}")
        command = tools.install_command()
        tr.write_line(f"install them: {command}  (`make test` does so itself as root or with "
                      "passwordless sudo on Debian/Ubuntu)" if command else
                      "their system packages are installed, yet not on PATH")
    if other:
        tr.write_sep("=", f"{sum(other.values())} tests skipped for other reasons", yellow=True)
        for reason, n in sorted(other.items()):
            tr.write_line(f"  [{n}] {reason}")


def _once_per_session(tmp_path_factory, worker_id: str, name: str, compute):
    """``compute()`` once per test session: the first xdist worker to ask computes and pickles
    it, the others wait for it and unpickle (SymPy expressions pickle exactly)."""
    if worker_id == "master":
        return compute()
    shared = tmp_path_factory.getbasetemp().parent / f"{name}.pickle"
    with open(shared.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if shared.exists():
            return pickle.loads(shared.read_bytes())
        value = compute()
        shared.write_bytes(pickle.dumps(value))
        return value


def tree_parts(root: Path, tops: Sequence[str]) -> list[str | bytes]:
    """Every file under the folders ``tops`` of ``root`` (bytecode caches aside) as its path
    relative to ``root`` and its bytes, in order: a cache key's part that changes with an
    edit, a new file or a rename there."""
    files = [p for top in sorted(tops) for p in sorted((root / top).rglob("*"))
             if p.is_file() and "__pycache__" not in p.parts]
    return [part for p in files for part in (p.relative_to(root).as_posix(), p.read_bytes())]


@functools.cache
def derive_key() -> str:
    """What a symbolic result of ``sbtwr.derive`` depends on: every file (name and bytes) of
    derive/ (the package reads nothing else of the project: tests/test_generated.py), the
    interpreter and SymPy's version."""
    import sympy
    from sbtwr.core.cache import sha256

    return sha256("test-symbolic-v1", sys.version, sympy.__version__,
                  *tree_parts(ROOT, ["derive"]))


def derived(tmp_path_factory, worker_id: str, name: str, compute):
    """``compute()`` (a derivation: SymPy, seconds) once per session and, across sessions,
    from the build cache while ``derive_key`` is unchanged (``SBTWR_TEST_NO_CACHE=1``: not)."""
    import os

    from sbtwr.core.cache import cache_dir

    if os.environ.get("SBTWR_TEST_NO_CACHE"):
        return _once_per_session(tmp_path_factory, worker_id, name, compute)
    path = cache_dir() / "test-symbolic" / f"{name}-{derive_key()[:24]}.pickle"

    def cached():
        if path.is_file():
            return pickle.loads(path.read_bytes())
        value = compute()
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_bytes(pickle.dumps(value))
        os.replace(tmp, path)
        return value

    return _once_per_session(tmp_path_factory, worker_id, name, cached)


@pytest.fixture(scope="session")
def mech(tmp_path_factory, worker_id):
    from sbtwr.derive.model.mechanics import derive_lagrange

    return derived(tmp_path_factory, worker_id, "mech", derive_lagrange)


@pytest.fixture(scope="session")
def model(mech, tmp_path_factory, worker_id):
    from sbtwr.derive.model.forms import build_model

    return derived(tmp_path_factory, worker_id, "model", lambda: build_model(mech))


@pytest.fixture(scope="session")
def p_table1() -> np.ndarray:
    from sbtwr.robot.params import table_i

    return table_i().vector()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """n random states (n x 7) over a generous range of the operating envelope."""
    lo = np.array([-5, -5, -np.pi, -1.2, -3.0, -3.0, -2.0])
    hi = -lo
    return rng.uniform(lo, hi, size=(n, 7))


def random_params(rng: np.random.Generator, n: int, p0: np.ndarray) -> np.ndarray:
    """n parameter vectors within +-40 % of p0 (n x n_params)."""
    return p0 * rng.uniform(0.6, 1.4, size=(n, p0.size))


class ProgramEvaluator:
    """Evaluates a ``Program`` with SymPy step by step (each assignment lambdified once), the
    reference the generated functions are compared with; inlining would blow the tree up."""

    def __init__(self, program) -> None:
        import sympy as sp

        self.program = program
        self.steps = []
        for sym, expr in program.steps:
            free = sorted(expr.free_symbols, key=sp.default_sort_key)
            self.steps.append((sym, free, sp.lambdify(free, expr, "math")))
        self.outs = []
        for out in program.outs:
            free = sorted(out.exprs.free_symbols, key=sp.default_sort_key)
            self.outs.append((free, sp.lambdify(free, list(out.exprs), "math"), out.exprs.shape))

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        env = {}
        for arg, val in zip(self.program.args, args, strict=True):
            env.update(zip(arg.symbols, (float(v) for v in np.ravel(val)), strict=True))
        for sym, free, fn in self.steps:
            env[sym] = fn(*(env[f] for f in free))
        return [np.array(fn(*(env[f] for f in free)), dtype=float).reshape(shape, order="F")
                for free, fn, shape in self.outs]

"""`python -m derive` (what `make derive` runs): derive, audit, generate everything.

Stages, each timed: mechanics (Lagrange), model (form (2), groupings), controllers, audit,
code generation, reports. On a terminal a status line shows the running stage and its elapsed
time (tqdm, on stderr; off with ``--quiet`` or when stderr is not a terminal). Everything is
written to a fresh temporary directory that then replaces ``generated/``, so a failed run leaves
the previous output intact and a successful one leaves nothing stale. ``--if-stale`` skips the
run when the manifest's input hashes match the sources and every recorded output is present and
unmodified.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")
ROOT = Path(__file__).resolve().parent.parent


def _reexec_with_fixed_hash_seed() -> None:
    # SymPy iterates sets of symbols in places; a fixed hash seed keeps the output byte-stable.
    if os.environ.get("PYTHONHASHSEED") != "0":
        env = dict(os.environ, PYTHONHASHSEED="0")
        os.execve(sys.executable, [sys.executable, "-m", __package__ or "derive", *sys.argv[1:]],
                  env)


def is_fresh(out: Path) -> tuple[bool, str]:
    """Whether ``out`` holds what the current sources would generate (by recorded hashes)."""
    from .output import hash_inputs, package_versions

    manifest = out / "MANIFEST.json"
    if not manifest.exists():
        return False, "no generated/MANIFEST.json"
    data = json.loads(manifest.read_text())["data"]
    if data["inputs"] != hash_inputs(ROOT):
        return False, "derive/ or templates/ changed since the last `make derive`"
    if data.get("packages") != package_versions():
        return False, (f"the derivation's packages differ from the manifest's "
                       f"({data.get('packages')} there, {package_versions()} here)")
    for rel, digest in data["outputs"].items():
        path = out / rel
        if not path.exists() or hashlib.sha256(path.read_bytes()).hexdigest() != digest:
            return False, f"{rel} is missing or was modified"
    return True, "generated/ is up to date"


@contextmanager
def _status(enabled: bool) -> Iterator[Callable[[str], None]]:
    """A status line (tqdm) naming the running stage with its elapsed time, refreshed twice a
    second while the stage runs (one stage takes up to ~10 s); yields ``show(stage name)``."""
    if not enabled:
        yield lambda name: None
        return
    from tqdm import tqdm

    bar: Any = tqdm(total=None, bar_format="derive: {desc} {elapsed}", file=sys.stderr,
                    leave=False)
    stop = threading.Event()

    def tick() -> None:
        while not stop.wait(0.5):
            bar.refresh()

    thread = threading.Thread(target=tick, daemon=True)
    thread.start()
    try:
        yield lambda name: (bar.set_description_str(name), bar.reset())
    finally:
        stop.set()
        thread.join()
        bar.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m derive", description=__doc__)
    parser.add_argument("--out", type=Path, default=ROOT / "generated")
    parser.add_argument("--if-stale", action="store_true", help="do nothing if up to date")
    parser.add_argument("--timings", type=Path, help="write stage timings (JSON) here")
    parser.add_argument("--quiet", action="store_true",
                        help="no status line (it is off anyway when stderr is not a terminal)")
    args = parser.parse_args(argv)

    if args.if_stale:
        fresh, why = is_fresh(args.out)
        print(f"derive: {why}")
        if fresh:
            return 0
    _reexec_with_fixed_hash_seed()
    # SymPy's multivariate factorisation (Wang's algorithm, reached from simplify) draws its
    # evaluation points from a generator seeded at import from os.urandom: the output does not
    # depend on them, the run time does. Seeded, a derivation takes the same path every run.
    from sympy.core.random import seed

    seed(0)

    from . import pipeline

    timings: dict[str, float] = {}

    tmp = args.out.with_name(args.out.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    t_start = time.perf_counter()
    with _status(not args.quiet and sys.stderr.isatty()) as show:

        def stage(name: str, fn: Callable[[], T]) -> T:
            show(name)
            t0 = time.perf_counter()
            result = fn()
            timings[name] = time.perf_counter() - t0
            print(f"derive: {name:<12} {timings[name]:6.2f} s", flush=True)
            return result

        summary = pipeline.run(tmp, stage)
    if args.out.exists():
        shutil.rmtree(args.out)
    tmp.rename(args.out)
    timings["total"] = time.perf_counter() - t_start
    print(f"derive: {'total':<12} {timings['total']:6.2f} s")
    print(summary)
    if args.timings:
        args.timings.write_text(json.dumps(timings, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

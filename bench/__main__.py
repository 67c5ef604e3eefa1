"""`python -m bench` (what `make bench` runs): measure, print, write BENCHMARKS.md."""

from __future__ import annotations

import platform
from pathlib import Path

import casadi
import numpy as np

from bench import closed_loop

ROOT = Path(__file__).resolve().parent.parent


def machine() -> str:
    import os

    return (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"numpy {np.__version__}, casadi {casadi.__version__}")


def main() -> int:
    rows = closed_loop.run()
    ours = rows[0]["wall_s"]
    lines = ["# Benchmarks", "", "Written by `make bench` (`python -m bench`); every figure below "
             "was measured in the same run, medians after a warm-up.", "", f"Machine: {machine()}",
             "", "## Closed-loop simulation: 20 s circle, 1 kHz ZOH controller, RK4 1 ms", "",
             "| variant | wall [ms] | real-time factor | ratio to ours | spread |",
             "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['name']} | {r['wall_s'] * 1e3:.2f} | {r['sim_s'] / r['wall_s']:.0f}x "
                     f"| {r['wall_s'] / ours:.2f} | {r['spread']:.0%} |")
    target = ours < 0.020
    verdict = "met" if target else "not met"
    lines += ["", f"Target (issue #3): under 20 ms once compiled: **{verdict}** "
              f"({ours * 1e3:.2f} ms).", ""]
    text = "\n".join(lines) + "\n"
    (ROOT / "BENCHMARKS.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

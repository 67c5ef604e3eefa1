"""The waiting-time section of the bench (bench/waits.py): what it measures and how it judges
(the section itself runs the demo and the whole suite: `make bench`)."""

from __future__ import annotations

import sys

from bench import waits

CHILD = ("import subprocess, sys; subprocess.run([sys.executable, '-c', "
         "'sum(range(4_000_000))'], check=True)")


def test_timed_counts_the_commands_and_their_children():
    w = waits.timed("two", [[sys.executable, "-c", CHILD], [sys.executable, "-c", "pass"]])
    assert w.status == 0 and w.wall > 0 and w.cpu >= 0.05  # the grandchild's sum counts
    assert waits.timed("fails", [[sys.executable, "-c", "raise SystemExit(3)"]]).status == 3


def test_lines_judge_each_target_and_say_a_failed_command():
    ws = [waits.Wait("make demo, first run (empty build cache)", 300, 250, 0.1, 0),
          waits.Wait("make demo, second run", 170, 300, 0.2, 0),
          waits.Wait("make test-quick", 61, 100, 0.1, 0),
          waits.Wait("make test", 150, 280, 0.1, 1)]
    text = "\n".join(waits.lines(ws))
    assert "| make demo, first run (empty build cache) | 300 | 250 | 0.1 | 0 |" in text
    assert "* make demo, second run at most 180 s: **met** (170 s)" in text
    assert "* make test-quick at most 60 s: **not met** (61 s)" in text
    assert "* make test at most 180 s: **not met** (150 s, exit 1)" in text
    assert "first run (empty build cache) at most" not in text  # reported, no target
    assert list(waits.TARGETS) == [w.name for w in ws]

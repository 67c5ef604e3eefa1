"""``make test-quick`` (``pytest --quick``, tests/conftest.py) says what it left out, also when
xdist's workers collect and the controller, which collects nothing, writes the summary."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_quick_lists_what_it_left_out_under_xdist():
    proc = subprocess.run([sys.executable, "-m", "pytest", "-n", "2", "--quick", "-q",
                           "-p", "no:cacheprovider", "tests/test_c_flags.py",
                           "tests/test_interrupts.py"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:]
    lines = proc.stdout.splitlines()
    head = [i for i, ln in enumerate(lines) if "--quick left out" in ln]
    assert head, proc.stdout[-2000:]
    n = int(lines[head[0]].split("--quick left out ")[1].split()[0])
    listed = [ln for ln in lines[head[0] + 1:] if ln.startswith("  [")]
    assert n > 0 and sum(int(ln.split("]")[0].strip(" [")) for ln in listed) == n
    assert any("flag of the matrix" in ln for ln in listed), listed

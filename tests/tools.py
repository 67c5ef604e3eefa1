"""The external tools some tests need: skip without them (or fail, in CI), and say which.

A test declares its tools with ``@pytest.mark.tools("clang", ...)`` (checked before it runs) or
calls :func:`need` where the tool depends on a parameter. Without a tool the test is skipped
with the reason ``missing tool: <names>``, which the summary at the end of the run lists
(``conftest.pytest_terminal_summary``) together with the command that installs them
(``.ci/system-packages --command``). With ``SBTWR_REQUIRE_TOOLS=1`` (CI's full run) a missing
tool fails the test instead: there, everything must run.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SYSTEM_PACKAGES = ROOT / ".ci" / "system-packages"
REASON = "missing tool: "

#: The emulated Cortex-M4F: cross compiler (with newlib) and QEMU.
CORTEX_M4F = ("arm-none-eabi-gcc", "qemu-system-arm")


def required() -> bool:
    """Whether a missing tool is an error (``SBTWR_REQUIRE_TOOLS=1``) instead of a skip."""
    return os.environ.get("SBTWR_REQUIRE_TOOLS", "") not in ("", "0")


def missing(*tools: str) -> list[str]:
    """The ``tools`` not found on PATH."""
    return [t for t in tools if shutil.which(t) is None]


def unavailable(*tools: str, detail: str = "") -> None:
    """Skip (or with ``SBTWR_REQUIRE_TOOLS=1`` fail) the running test for want of ``tools``."""
    why = REASON + ", ".join(tools) + (f" ({detail})" if detail else "")
    if required():
        pytest.fail(f"{why}; SBTWR_REQUIRE_TOOLS=1 requires every tool", pytrace=False)
    pytest.skip(why)


def need(*tools: str) -> str:
    """The path of the first of ``tools`` after checking that all are on PATH (else skip)."""
    absent = missing(*tools)
    if absent:
        unavailable(*absent)
    return str(shutil.which(tools[0]))


def first(*names: str) -> str:
    """The path of the first of ``names`` on PATH (alternatives for one tool, e.g. a browser);
    skips the test (fails with ``SBTWR_REQUIRE_TOOLS=1``) for want of ``names[0]`` if none is."""
    for name in names:
        if shutil.which(name):
            return str(shutil.which(name))
    unavailable(names[0], detail="or " + ", ".join(names[1:]) if names[1:] else "")
    raise AssertionError("unreachable")


def install_command() -> str:
    """What installs the missing system packages (empty if their packages are installed)."""
    try:
        proc = subprocess.run([str(SYSTEM_PACKAGES), "--command"], capture_output=True,
                              text=True, check=False, timeout=60)
    except OSError:
        return ""
    return proc.stdout.strip()

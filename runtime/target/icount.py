"""Guest instructions executed between two marker functions of a firmware under QEMU, exactly.

``count_instructions`` and ``instruction_intervals`` bracket the code under measurement with
the marker functions that ``runtime/target/qemu.py``'s docstring describes (what is counted:
from the first instruction of ``begin`` up to the first instruction of ``end``). Two
independent methods: a small TCG plugin (``sbtwr_icount.c``, host C, built on first use and
cached by its source and the tools' identities; fast) and QEMU's per-instruction execution
log (slow, the cross-check). The PIL loop (``pil_bridge``) loads the same plugin to log its
stages.
"""

from __future__ import annotations

import re
import shutil
import tempfile
from pathlib import Path
from typing import Any

from ..core import cbuild
from ..core.cache import cache_dir, new_tmp_dir, publish, sha256
from . import qemu
from .qemu import HarnessError, QemuError, RunResult, qemu_escape, run_tool, symbol_address

HOST_CC_CANDIDATES = ("gcc", "cc", "clang")
#: The instruction-count TCG plugin (host C, built on first use by ``plugin_path``).
PLUGIN_C = Path(__file__).resolve().parent / "sbtwr_icount.c"


def _host_cc() -> str:
    for cc in HOST_CC_CANDIDATES:
        if shutil.which(cc):
            return cc
    raise HarnessError("no host C compiler (gcc/cc/clang) found to build the QEMU plugin")


def plugin_path() -> Path:
    """Build (once, cached by source hash) and return the instruction-count plugin."""
    cc = _host_cc()
    key = sha256("plugin-v2", cbuild.tool_identity(cc), qemu.tool_identity(qemu.QEMU),
                 PLUGIN_C.read_text())
    entry = cache_dir() / "plugin" / key[:16]
    so = entry / "sbtwr_icount.so"
    if so.is_file():
        return so
    tmp = new_tmp_dir()
    try:
        run_tool(
            [cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-Wall",
             str(PLUGIN_C), "-o", str(tmp / "sbtwr_icount.so")],
            "building the QEMU instruction-count plugin",
        )
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return publish(tmp, entry) / "sbtwr_icount.so"


def _intervals_plugin(
    elf: Path, begin: int, end: int, timeout: float
) -> tuple[list[int], RunResult]:
    plugin = plugin_path()
    with tempfile.TemporaryDirectory(prefix="sbtwr-icount-") as td:
        report = Path(td) / "icount.txt"
        arg = ",".join([
            qemu_escape(str(plugin)), f"begin={begin:#x}", f"end={end:#x}",
            f"out={qemu_escape(str(report))}",
        ])
        result = qemu.run_qemu(elf, ["-plugin", arg], timeout)
        text = report.read_text() if report.is_file() else ""
    lines = text.splitlines()
    if not lines or not lines[0].startswith("ready"):
        raise QemuError(f"instruction-count plugin did not load for {elf}:\n{result.stderr}")
    errors = [ln for ln in lines if ln.startswith("error")]
    if errors:
        raise QemuError(f"inconsistent marker calls in {elf}: {errors[0][6:]}")
    return [int(ln.split()[1]) for ln in lines if ln.startswith("interval ")], result


_TRACE_RE = re.compile(r"^Trace \d+: \S+ \[[0-9a-fA-F]+/([0-9a-fA-F]+)/")


def _intervals_trace(
    elf: Path, begin: int, end: int, timeout: float
) -> tuple[list[int], RunResult]:
    # One instruction per TB and no TB chaining: every executed instruction logs one line.
    with tempfile.TemporaryDirectory(prefix="sbtwr-trace-") as td:
        log = Path(td) / "exec.log"
        result = qemu.run_qemu(elf, ["-singlestep", "-d", "exec,nochain", "-D", str(log)], timeout)
        intervals: list[int] = []
        armed, n = False, 0
        with log.open() as fh:
            for line in fh:
                m = _TRACE_RE.match(line)
                if not m:
                    continue
                pc = int(m.group(1), 16)
                if pc == end:
                    if not armed:
                        raise QemuError(
                            f"inconsistent marker calls in {elf}: "
                            "end marker reached before begin marker"
                        )
                    intervals.append(n)
                    armed = False
                elif pc == begin:
                    if armed:
                        raise QemuError(
                            f"inconsistent marker calls in {elf}: "
                            "begin marker reached again before end marker"
                        )
                    armed, n = True, 0
                if armed:
                    n += 1
    return intervals, result


def instruction_intervals(
    elf: Path,
    begin_symbol: str,
    end_symbol: str,
    *,
    timeout: float = 60.0,
    method: str = "plugin",
    check_exit: bool = True,
) -> list[int]:
    """Instruction counts of every begin->end marker interval, in execution order.

    Each count covers [first instruction of ``begin_symbol``, first instruction
    of ``end_symbol``): begin marker body included, end marker body excluded
    (see the module docstring).  ``method``: ``"plugin"`` (default; TCG plugin
    with inline per-instruction counters, fast) or ``"trace"`` (``-singlestep
    -d exec,nochain`` log, one line per executed instruction; slow, kept as an
    independent cross-check).  ``timeout`` is host seconds.  Raises
    :class:`QemuError` if the markers are never reached, are nested or
    unbalanced, or (with ``check_exit``) the firmware exits non-zero.
    """
    elf = Path(elf)
    begin = symbol_address(elf, begin_symbol)
    end = symbol_address(elf, end_symbol)
    if begin == end:
        raise HarnessError(f"{begin_symbol} and {end_symbol} are the same address in {elf}")
    if method == "plugin":
        intervals, result = _intervals_plugin(elf, begin, end, timeout)
    elif method == "trace":
        intervals, result = _intervals_trace(elf, begin, end, timeout)
    else:
        raise ValueError(f"unknown method {method!r} (use 'plugin' or 'trace')")
    if check_exit and result.returncode != 0:
        raise QemuError(
            f"{elf} exited with status {result.returncode} during instruction counting\n"
            f"stdout:\n{result.stdout[-2000:]}\nstderr:\n{result.stderr[-2000:]}"
        )
    if not intervals:
        raise QemuError(f"no complete {begin_symbol} -> {end_symbol} interval executed in {elf}")
    return intervals


def count_instructions(elf: Path, begin_symbol: str, end_symbol: str, **options: Any) -> int:
    """Guest instructions executed from the call of ``begin_symbol`` to the call of ``end_symbol``.

    Exact and deterministic (TCG executes the guest deterministically; no
    sampling).  If the pair is executed several times the counts are summed;
    use :func:`instruction_intervals` for the individual counts, whose keyword
    ``options`` (``timeout``, ``method``, ``check_exit``) it takes.  Included /
    excluded instructions: see :func:`instruction_intervals`.
    """
    return sum(instruction_intervals(elf, begin_symbol, end_symbol, **options))

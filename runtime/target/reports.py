"""Sizes and stack use of cross-built objects: Berkeley section sizes (``arm-none-eabi-size``)
and per-function stack frames from GCC's ``.su`` files (``-fstack-usage``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from . import qemu


def section_sizes(obj: Path) -> dict[str, int]:
    """Berkeley sizes in bytes of an object, archive or ELF: keys text, data, bss.

    ``text`` includes read-only data and vectors, ``data`` initialised RAM
    (also stored in flash), ``bss`` zero-initialised RAM.  Archive members are summed.
    """
    proc = qemu.run_tool([qemu.require(qemu.SIZE), "--format=berkeley", str(obj)], f"size {obj}")
    totals = {"text": 0, "data": 0, "bss": 0}
    rows = 0
    for line in proc.stdout.splitlines()[1:]:
        fields = line.split()
        if len(fields) >= 3 and all(f.isdigit() for f in fields[:3]):
            totals["text"] += int(fields[0])
            totals["data"] += int(fields[1])
            totals["bss"] += int(fields[2])
            rows += 1
    if rows == 0:
        raise qemu.HarnessError(f"could not parse {qemu.SIZE} output for {obj}:\n{proc.stdout}")
    return totals


class StackUsage(dict[str, int]):
    """Function name -> stack frame size in bytes, parsed from ``.su`` files.

    ``qualifiers`` maps every function to GCC's qualifier (``static``,
    ``dynamic`` or ``dynamic,bounded``); :attr:`non_static` lists those whose
    size is not a compile-time constant (alloca/VLA: the byte count is then a
    lower bound).  Sizes are per frame, not including callees.
    """

    def __init__(self) -> None:
        super().__init__()
        self.qualifiers: dict[str, str] = {}

    @property
    def non_static(self) -> dict[str, str]:
        """Functions whose qualifier is not ``static`` -> their qualifier."""
        return {f: q for f, q in self.qualifiers.items() if q != "static"}


def stack_usage(su_files: Sequence[Path]) -> StackUsage:
    """Parse GCC ``-fstack-usage`` files into a :class:`StackUsage` (bytes per function).

    Line format: ``file.c:LINE:COL:function<TAB>bytes<TAB>qualifier``.  If
    the same function name (e.g. two ``static`` helpers) appears more than once
    the largest frame is kept and qualifiers are joined conservatively.
    """
    usage = StackUsage()
    for su in su_files:
        for lineno, line in enumerate(Path(su).read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                where, nbytes, qualifier = line.rsplit("\t", 2)
                size = int(nbytes)
            except ValueError:
                raise qemu.HarnessError(
                    f"{su}:{lineno}: not a stack-usage line: {line!r}") from None
            name = where.rsplit(":", 1)[-1]
            qualifier = qualifier.strip()
            if name in usage:
                size = max(size, usage[name])
                if usage.qualifiers[name] != "static":
                    qualifier = usage.qualifiers[name] if qualifier == "static" else qualifier
            usage[name] = size
            usage.qualifiers[name] = qualifier
    return usage

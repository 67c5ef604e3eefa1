"""The PIL exchange alone: semihosting FIFOs (what ``sbtwr pil`` uses) against the CMSDK UART0
through a QEMU pipe chardev. ``python -m bench.pil_transport`` (seconds).

The firmware (``bench/pil_echo.c``) echoes N blocks of B bytes; the host sends one, waits for
it back, sends the next, as the PIL loop does each period. Both under ``-icount shift=0,
sleep=off`` as in the PIL run. Reported: round trips per host second, and for the UART the
polls of its status register spent waiting (each poll costs the emulated CPU virtual time,
and how many there are depends on the host's speed: the reason the PIL run uses semihosting,
whose read blocks the emulated CPU without advancing its clock).
"""

from __future__ import annotations

import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from sbtwr.target import pil_build, qemu

ECHO_C = Path(__file__).resolve().parent / "pil_echo.c"
N, BLOCK = 2000, 128


def _machine(uart: Path | None) -> list[str]:
    serial = f"pipe:{uart}" if uart is not None else "none"
    return ["-M", "mps2-an386", "-display", "none", "-monitor", "none", "-serial", serial,
            "-semihosting-config", "enable=on,target=native", "-icount", "shift=0,sleep=off"]


def _read(fd: int, n: int, proc: subprocess.Popen[bytes]) -> bytes:
    got = b""
    while len(got) < n:
        ready, _, _ = select.select([fd], [], [], 30.0)
        if not ready or proc.poll() not in (None, 0):
            raise RuntimeError("the echo firmware stopped answering")
        got += os.read(fd, n - len(got))
    return got


def measure(kind: str) -> dict[str, float]:
    """Round trips per second (and the UART's wait polls) for ``kind`` "semihosting" or
    "uart"."""
    defines = {"PIL_ECHO_N": str(N), "PIL_ECHO_BLOCK": str(BLOCK)}
    if kind == "uart":
        defines["PIL_ECHO_UART"] = None
    d = Path(tempfile.mkdtemp(prefix="sbtwr-echo-"))
    try:
        elf = qemu.build_elf([ECHO_C], d / "echo.elf", defines=defines,
                             include_dirs=[pil_build.PIL_DIR])
        names = ("uart.in", "uart.out") if kind == "uart" else ("pil.in", "pil.out")
        for n in names:
            os.mkfifo(d / n)
        fds = [os.open(d / n, os.O_RDWR) for n in names]
        proc = subprocess.Popen([shutil.which(qemu.QEMU) or qemu.QEMU,
                                 *_machine(d / "uart" if kind == "uart" else None),
                                 "-kernel", str(elf)], cwd=d, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        block = bytes(range(BLOCK))
        t0 = time.perf_counter()
        for k in range(N):
            os.write(fds[0], block)
            back = _read(fds[1], BLOCK, proc)
            if k + 1 < N and back != block:
                raise RuntimeError(f"{kind}: block {k} came back changed")
        wall = time.perf_counter() - t0
        proc.wait(timeout=30)
        for fd in fds:
            os.close(fd)
        polls = int.from_bytes(back[:4], "little")
        return {"round_trips_per_s": N / wall, "us_per_round_trip": wall / N * 1e6,
                "wait_polls_per_round_trip": polls / N}
    finally:
        shutil.rmtree(d, ignore_errors=True)


def section() -> list[str]:
    """The table of the two exchanges."""
    lines = [f"PIL exchange alone ({N} round trips of {BLOCK} B each way, `bench/pil_echo.c`):",
             "", "| exchange | round trips/s | us per round trip | firmware polls waiting |",
             "|---|---:|---:|---:|"]
    for kind in ("semihosting", "uart"):
        m = measure(kind)
        lines.append(f"| {kind} | {m['round_trips_per_s']:,.0f} | "
                     f"{m['us_per_round_trip']:.1f} | {m['wait_polls_per_round_trip']:,.0f} |")
    return lines


if __name__ == "__main__":
    print("\n".join(section()))

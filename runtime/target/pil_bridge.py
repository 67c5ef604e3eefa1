"""The two ways a PIL period's bytes reach the firmware: :class:`HostFirmware` (the firmware's
application compiled for the host, the ``sil`` backend) and :class:`QemuFirmware` (the
Cortex-M4F image in ``qemu-system-arm -M mps2-an386 -icount``, the ``pil`` backend).

Both take the same blocks (``pil_protocol``) and return the same bytes, so the loop
(``pil_loop``) cannot tell them apart except by speed. The QEMU bridge: two FIFOs in a private
folder (the firmware opens them by semihosting, relative to QEMU's working folder); the host
opens both ends read-write so no open blocks and QEMU's death is seen by polling it. The
instruction-count plugin logs the firmware's stage markers (``pil_profile``).
"""

from __future__ import annotations

import ctypes
import os
import select
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from . import icount, pil_build, qemu
from .pil_protocol import STOP, Blocks

#: Virtual time: 2**shift ns per instruction, sleep=off (an idle CPU jumps to the next timer),
#: so the run is deterministic and not tied to the host's clock.
ICOUNT_SHIFT = 0
#: Instructions of one 1 ms period on the virtual clock (the overrun fault's unit).
BUDGET = 1_000_000 >> ICOUNT_SHIFT
MARKS = ("pil_mark_begin", "pil_mark_est", "pil_mark_ctl", "pil_mark_stage", "pil_mark_end")


class HostFirmware:
    """The application compiled for the host (``pil_build.host_library``)."""

    def __init__(self, blocks: Blocks, controller: str, estimator: str, voltage: bool
                 ) -> None:
        self.blocks = blocks
        self.lib = pil_build.host_library(controller, estimator, voltage)
        sizes = (ctypes.c_uint32 * 3)()
        self.lib.pil_host_sizes(sizes)
        want = (blocks.init.itemsize, blocks.sample.itemsize, blocks.output.itemsize)
        if tuple(sizes) != want:
            raise RuntimeError(f"pil_app.h's blocks are {tuple(sizes)} bytes, "
                               f"pil_protocol's {want}")
        # outputs of the periods sent and not yet received (the loop may send one ahead)
        self._outs = [np.zeros(1, blocks.output) for _ in range(2)]
        self._sent = self._taken = 0

    def start(self, init: np.ndarray) -> int:
        """Init; returns the status."""
        buf = np.ascontiguousarray(init)
        return int(self.lib.pil_app_init(ctypes.c_void_p(buf.ctypes.data)))

    def send(self, sample: np.ndarray) -> None:
        """One period on the sample block (1,) (run at once; its output waits for
        ``receive``). At most two periods in flight."""
        if self._sent - self._taken >= len(self._outs):
            raise RuntimeError("HostFirmware: more than two periods sent ahead")
        out = self._outs[self._sent % len(self._outs)]
        self.lib.pil_host_period(sample.ctypes.data, out.ctypes.data)
        self._sent += 1

    def receive(self) -> np.ndarray:
        """The output block (1,) of the oldest period sent and not received (reused: copy
        it to keep it)."""
        out = self._outs[self._taken % len(self._outs)]
        self._taken += 1
        return out

    def stop(self) -> dict[str, int] | None:
        """End of the run (nothing to report on the host; outputs not received dropped)."""
        self._sent = self._taken = 0
        return None


class QemuFirmware:
    """The firmware image on the emulated Cortex-M4F."""

    def __init__(self, blocks: Blocks, fw: pil_build.Firmware, timeout: float = 30.0,
                 per_insn: bool = False) -> None:
        self.blocks, self.fw, self.timeout = blocks, fw, timeout
        self._pending = 0
        self.dir = Path(tempfile.mkdtemp(prefix="sbtwr-pil-"))
        self.marks_file = self.dir / "marks.txt"
        for name in ("pil.in", "pil.out"):
            os.mkfifo(self.dir / name)
        self.fd_in = os.open(self.dir / "pil.in", os.O_RDWR)
        self.fd_out = os.open(self.dir / "pil.out", os.O_RDWR)
        addrs = ":".join(f"{qemu.symbol_address(fw.elf, m):#x}" for m in MARKS)
        plugin = ",".join([qemu.qemu_escape(str(icount.plugin_path())), f"marks={addrs}",
                           f"out={qemu.qemu_escape(str(self.marks_file))}",
                           *(["per_insn=1"] if per_insn else [])])
        exe = shutil.which(qemu.QEMU)
        if exe is None:
            raise qemu.QemuError(f"{qemu.QEMU} not found on PATH")
        self.log = open(self.dir / "qemu.log", "wb")
        self.proc = subprocess.Popen(
            [exe, *qemu.QEMU_ARGS, "-icount", f"shift={ICOUNT_SHIFT},sleep=off",
             "-plugin", plugin, "-kernel", str(fw.elf)],
            cwd=self.dir, stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT)

    def _fail(self, what: str) -> qemu.QemuError:
        self.proc.kill()
        self.proc.wait()
        text = (self.dir / "qemu.log").read_bytes().decode(errors="replace")[-2000:]
        return qemu.QemuError(f"PIL firmware {what} (QEMU status {self.proc.returncode}):\n"
                              f"{text}")

    def _read(self, n: int) -> bytes:
        got = b""
        while len(got) < n:
            ready, _, _ = select.select([self.fd_out], [], [], self.timeout)
            if not ready:
                raise self._fail(f"sent nothing for {self.timeout:g} s")
            got += os.read(self.fd_out, n - len(got))
        return got

    def _write(self, data: bytes) -> None:
        if self.proc.poll() is not None:
            raise self._fail("stopped")
        os.write(self.fd_in, data)

    def start(self, init: np.ndarray) -> int:
        """Send the init block; returns the firmware's init status."""
        self._write(init.tobytes())
        rep = np.frombuffer(self._read(self.blocks.report.itemsize), self.blocks.report)[0]
        return int(rep["init_status"])

    def send(self, sample: np.ndarray) -> None:
        """The sample block (1,) of the next period (the FIFO holds it until the firmware
        reads it: the loop may send one period ahead)."""
        self._write(sample.tobytes())
        self._pending += 1

    def receive(self) -> np.ndarray:
        """The output block (1,) of the oldest period sent and not received."""
        self._pending -= 1
        return np.frombuffer(self._read(self.blocks.output.itemsize), self.blocks.output)

    def stop(self) -> dict[str, int]:
        """Stop the firmware (the outputs of periods sent ahead and not received are read
        and dropped); its final report (stack high-water mark, periods, missed ticks) and
        the marker log's path in ``self.marks_file``."""
        while self._pending > 0:
            self.receive()
        stop = np.zeros(1, self.blocks.sample)
        stop["flags"] = STOP
        self._write(stop.tobytes())
        rep = np.frombuffer(self._read(self.blocks.report.itemsize), self.blocks.report)[0]
        try:
            self.proc.wait(timeout=self.timeout)
        except subprocess.TimeoutExpired:
            raise self._fail("did not exit") from None
        self.close()
        if self.proc.returncode != 0:
            raise self._fail(f"exited with status {self.proc.returncode}")
        return {k: int(rep[k]) for k in self.blocks.report.names}

    def close(self) -> None:
        """Release the FIFOs and QEMU (the marker log stays until ``cleanup``)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        for fd in (self.fd_in, self.fd_out):
            try:
                os.close(fd)
            except OSError:
                pass
        self.log.close()

    def cleanup(self) -> None:
        """Remove the private folder."""
        self.close()
        shutil.rmtree(self.dir, ignore_errors=True)

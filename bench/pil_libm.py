"""The C library functions in the PIL equivalence: newlib's (the firmware) against the
host's (glibc), on the same float inputs. ``python -m bench.pil_libm`` (seconds).

The generated float C calls tanhf (the output stage's Coulomb-friction compensation) every
period, and sinf, cosf, expf only outside the range of its own inline versions; floorf and
sqrtf are exact by definition (IEEE), fabsf too. Where the two implementations differ on an
input, a PIL run and its SIL twin can differ from the first period that meets it: this
measures how often and by how much (units in the last place).
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from sbtwr.core import cbuild
from sbtwr.target import pil_build, qemu

SRC = Path(__file__).resolve().parent / "pil_libm.c"
NAMES = ("tanhf", "sinf", "cosf", "expf")
#: the same inputs in double (numpy), rounded to float: the reference each side is measured by
#: (the bit patterns and ranges are pil_libm.c's table)
RANGES = ((np.tanh, 0x33800000, 0x41200000), (np.sin, 0x43480000, 0x47C35000),
          (np.cos, 0x43480000, 0x47C35000), (np.exp, 0x3F800000, 0x42B20000))


def _ordered(bits: np.ndarray) -> np.ndarray:
    """Float bit patterns -> integers in the floats' order (so a difference counts ulps)."""
    b = bits.astype(np.int64)
    return np.where(b & 0x80000000, 0x80000000 - b, b)


def compare(stride: int = 997) -> dict[str, dict[str, float]]:
    """Per function: inputs compared, how many differ, the largest difference in ulp."""
    defines = {"LIBM_STRIDE": f"{stride}u"}
    so = cbuild.build_shared({"pil_libm.c": SRC.read_text()}, "pil_libm",
                             extra_flags=(f"-DLIBM_STRIDE={stride}u", "-ffp-contract=off"))
    host = ctypes.CDLL(str(so))
    host.libm_eval.restype = ctypes.c_uint32
    host.libm_eval.argtypes = [ctypes.c_uint32, ctypes.c_void_p]
    d = Path(tempfile.mkdtemp(prefix="sbtwr-libm-"))
    try:
        elf = qemu.build_elf([SRC], d / "libm.elf", defines=defines,
                             include_dirs=[pil_build.PIL_DIR], extra_cflags=("-ffp-contract=off",))
        proc = subprocess.run([shutil.which(qemu.QEMU) or qemu.QEMU, *qemu.QEMU_ARGS,
                               "-kernel", str(elf)], cwd=d, capture_output=True, timeout=600,
                              check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"pil_libm firmware exited {proc.returncode}")
        chip = np.fromfile(d / "libm.out", dtype="<u4")
    finally:
        shutil.rmtree(d, ignore_errors=True)
    out, k = {}, 0
    for i, name in enumerate(NAMES):
        n = host.libm_eval(i, None)
        ref = np.zeros(n, np.uint32)
        host.libm_eval(i, ref.ctypes.data)
        mine = chip[k:k + n]
        k += n
        diff = np.abs(_ordered(mine) - _ordered(ref))
        fn, lo, hi = RANGES[i]
        pos = np.arange(lo, hi + 1, stride, dtype=np.uint32)
        x = np.concatenate([pos, pos | np.uint32(0x80000000)]).view(np.float32)
        with np.errstate(over="ignore"):
            exact = _ordered(fn(x.astype(np.float64)).astype(np.float32).view(np.uint32))
        out[name] = {"inputs": int(n), "differ": int(np.count_nonzero(diff)),
                     "max_ulp": int(diff.max()) if n else 0,
                     "newlib_max_ulp": int(np.abs(_ordered(mine) - exact).max()),
                     "glibc_max_ulp": int(np.abs(_ordered(ref) - exact).max())}
    return out


def section() -> list[str]:
    """The table (BENCHMARKS.md)."""
    lines = ["newlib (firmware) against glibc (host) on the same floats (every 997th float "
             "of the range, both signs; `bench/pil_libm.c`):", "",
             "| function | inputs | differ | max difference [ulp] | newlib max error [ulp] | "
             "glibc max error [ulp] |", "|---|---:|---:|---:|---:|---:|"]
    for name, r in compare().items():
        lines.append(f"| {name} | {r['inputs']:,} | {r['differ']:,} | {r['max_ulp']} | "
                     f"{r['newlib_max_ulp']} | {r['glibc_max_ulp']} |")
    lines += ["", "(errors against the double result rounded to float)"]
    return lines


if __name__ == "__main__":
    print("\n".join(section()))

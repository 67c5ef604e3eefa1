"""Build the processor-in-the-loop firmware (Cortex-M4F) and its host twin.

* :func:`firmware` runs ``make`` on ``runtime/target/pil/Makefile``: the generated C library
  through the documented make fragment (``generated/c/example/sbtwr.mk``) in float at
  ``-O2 -ffp-contract=off``, the application ``pil/pil_app.c``, the firmware main
  ``pil/pil_main.c`` and ``startup.c``, linked with ``mps2_an386.ld``. Cached by the hash of
  every input and the compiler's identity.
* :func:`host_library` compiles the same application and library files for the host (the
  ``sil`` backend) with the same flags (``-std=c99 -O2 -ffp-contract=off``), plus
  ``pil/pil_host.c`` in place of the firmware main.

``pil_config.h`` names the controller and estimator (``sbtwr.host_c.sil``'s ``SIL_*`` macros),
the output (``PIL_VOLTAGE``) and the counters of the measurement vector (``PIL_N_COUNTS``,
``PIL_COUNTER_Z``, ``PIL_COUNTER_BIT``: from the generated layout).
"""

from __future__ import annotations

import ctypes
import functools
import shutil
from dataclasses import dataclass
from pathlib import Path

from ..core import cbuild
from ..core.cache import cache_dir, new_tmp_dir, publish, sha256
from ..estimation import measurement
from ..host_c import controllers as cctl
from ..host_c import sil
from ..robot import motors
from . import qemu

PIL_DIR = Path(__file__).resolve().parent / "pil"
#: The torque dither stage's C source (shared with the compiled loop and the C SIL).
DITHER_H = sil.DITHER_H
#: The flags both builds share (the host adds -fPIC -shared; the chip its -mcpu/-mfpu).
COMMON_FLAGS = ("-std=c99", "-O2", "-ffp-contract=off")
_LIBRARY = ("sbtwr_controller", "sbtwr_estimator", "sbtwr_drive", "sbtwr_motors")


@dataclass(frozen=True)
class Firmware:
    """A built firmware image: the ELF, its linker map and GCC's stack-usage files."""

    elf: Path
    map: Path
    su_files: tuple[Path, ...]


def config_header(controller: str, estimator: str, voltage: bool) -> str:
    """``pil_config.h`` for controller and estimator names as in ``sbtwr_c.json``."""
    api = cctl.manifest()
    lines = ["/* Written by sbtwr.target.pil_build: the controller and estimator the firmware",
             " * runs (sbtwr.host_c.sil's SIL_* names), the counters of z, the output. */",
             "#ifndef PIL_CONFIG_H", "#define PIL_CONFIG_H", *_counter_lines(),
             *sil.controller_lines(api["controllers"][controller], api["estimators"][estimator]),
             f"#define PIL_VOLTAGE {int(voltage)}", f"#define PIL_N_M {len(motors.layout())}",
             "#endif"]
    return "\n".join(lines) + "\n"


def _counter_lines() -> list[str]:
    """The counters' counts in the sample block: each one's index in z and its group's bit
    (``sbtwr.estimation.measurement``, from ``generated/estimators.json``)."""
    bits = {g.name: g.bit for g in measurement.groups()}
    index = [i for e in measurement.counters() for i in range(e.slice.start, e.slice.stop)]
    bit = [f"{bits[e.group]}u" for e in measurement.counters() for _ in range(e.size)]
    return [f"#define PIL_N_COUNTS {len(index)}",
            "#define PIL_COUNTER_Z {" + ", ".join(map(str, index)) + "}",
            "#define PIL_COUNTER_BIT {" + ", ".join(bit) + "}"]


def _inputs() -> list[tuple[str, bytes]]:
    c = cctl.c_dir()
    files = sorted([*c.glob("*.c"), *c.glob("*.h"), *(c / "example").glob("*.mk"),
                    *PIL_DIR.iterdir(), qemu.STARTUP_C, qemu.LINKER_SCRIPT, DITHER_H])
    return [(p.name, p.read_bytes()) for p in files if p.is_file()]


def firmware(controller: str, estimator: str, voltage: bool) -> Firmware:
    """Build (or fetch from the cache) the firmware for this controller, estimator and output.
    Raises ``qemu.BuildError`` with make's output when the build fails."""
    config = config_header(controller, estimator, voltage)
    parts = [p for name, data in _inputs() for p in (name, data)]
    key = sha256("pil-fw-v1", qemu.tool_identity(qemu.GCC), config, *parts)
    entry = cache_dir() / "pil" / key[:2] / key
    if not (entry / "firmware.elf").is_file():
        tmp = new_tmp_dir()
        try:
            (tmp / "pil_config.h").write_text(config)
            shutil.copy(DITHER_H, tmp / DITHER_H.name)  # found by the Makefile's -I.
            qemu.run_tool(["make", "-s", "-f", str(PIL_DIR / "Makefile"),
                            f"SBTWR_DIR={cctl.c_dir().resolve()}"], "building the PIL firmware",
                           cwd=tmp)
            for su in tmp.rglob("*.su"):
                shutil.move(str(su), tmp / su.name)
            shutil.rmtree(tmp / "sbtwr-build", ignore_errors=True)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        entry = publish(tmp, entry)
    return Firmware(entry / "firmware.elf", entry / "firmware.map",
                    tuple(sorted(entry.glob("*.su"))))


def make_available() -> bool:
    """True if ``make`` and the cross tools are on PATH."""
    return shutil.which("make") is not None and qemu.toolchain_available()


@functools.cache
def host_library(controller: str, estimator: str, voltage: bool) -> ctypes.CDLL:
    """The application and the library compiled for the host (``pil_app_init``,
    ``pil_host_period``), cached by content hash."""
    c = cctl.c_dir()
    sources = {f"{n}.c": (c / f"{n}.c").read_text() for n in _LIBRARY}
    sources.update({p.name: p.read_text() for p in c.glob("*.h")})
    sources.update({n: (PIL_DIR / n).read_text() for n in ("pil_app.c", "pil_app.h",
                                                           "pil_host.c")})
    sources["pil_config.h"] = config_header(controller, estimator, voltage)
    sources[DITHER_H.name] = DITHER_H.read_text()
    lib = ctypes.CDLL(str(cbuild.build_shared(sources, "pil_host",
                                              flags=(*COMMON_FLAGS, "-fPIC", "-shared"))))
    lib.pil_app_init.argtypes = [ctypes.c_void_p]
    lib.pil_app_init.restype = ctypes.c_int32
    lib.pil_host_period.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.pil_host_period.restype = ctypes.c_uint32
    return lib


def tool_versions() -> dict[str, str]:
    """The compiler and emulator identities (for the report)."""
    out = {}
    for tool in (qemu.GCC, qemu.QEMU):
        try:
            out[tool] = qemu.tool_identity(tool).splitlines()[-1]
        except qemu.HarnessError:
            out[tool] = "missing"
    out["make"] = "found" if shutil.which("make") else "missing"
    return out


__all__ = ["COMMON_FLAGS", "Firmware", "config_header", "firmware", "host_library",
           "make_available", "tool_versions"]

"""Cross-compile, run and measure Cortex-M4F firmware under QEMU.

The harness proves that generated C code runs on an emulated Cortex-M4F
(``qemu-system-arm -M mps2-an386``) and measures it:

* :func:`build_elf` cross-compiles C sources together with the bare-metal
  runtime in ``runtime/target/`` (vector table, reset code, linker script)
  against newlib + librdimon (semihosting), with a content-hash build cache.
* :func:`run_elf` runs an ELF, returning the guest's semihosting stdout/stderr
  and its exit status (the value returned by ``main`` or passed to ``exit``).
* ``runtime/target/icount.py`` counts guest instructions executed between two
  marker functions (below), exactly, with a small TCG plugin built on first use.
* :func:`section_sizes` and :func:`stack_usage` report code size (bytes) and
  per-function stack usage (bytes) from ``arm-none-eabi-size`` and GCC's
  ``-fstack-usage`` files.

Marker functions
----------------
The firmware brackets the code under measurement with two calls::

    __attribute__((noinline)) void bench_begin(void) { __asm__ volatile("" ::: "memory"); }
    __attribute__((noinline)) void bench_end(void)   { __asm__ volatile("" ::: "memory"); }

    bench_begin(); controller_step(&s); bench_end();

(The empty ``asm volatile`` keeps GCC from proving the markers pure and
deleting the calls.  If GCC's identical-code folding ever merged the two
markers into one address the harness raises; give them ``no_icf`` or
different bodies then.)  The count is the number of instructions executed from
the first instruction of ``begin`` (included) up to the first instruction of
``end`` (excluded).  So it includes the begin marker's own body (1 instruction,
``bx lr``, for the markers above) and the caller's ``bl end``, and excludes the
caller's ``bl begin`` and the end marker's body.  For the markers above the
fixed overhead is therefore 2 instructions plus whatever argument set-up the
caller places between the two calls; measure an empty region to calibrate.

Only the standard library is used (plus the external tools).
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import time
import types
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from ..core import cbuild
from ..core.cache import cache_dir, new_tmp_dir, publish, sha256
from ..core.errors import ToolMissingError

__all__ = [
    "CFLAGS_M4",
    "LDFLAGS_M4",
    "LINKER_SCRIPT",
    "QEMU_ARGS",
    "STARTUP_C",
    "BuildError",
    "HarnessError",
    "QemuError",
    "RunResult",
    "artifacts_dir",
    "build_elf",
    "cache_dir",
    "compile_object",
    "run_elf",
    "run_qemu",
    "symbol_address",
    "toolchain_available",
]

GCC = "arm-none-eabi-gcc"
NM = "arm-none-eabi-nm"
SIZE = "arm-none-eabi-size"
QEMU = "qemu-system-arm"

#: Code generation flags for the Cortex-M4F.  ``-std=c99`` (not gnu99) keeps
#: GCC from contracting a*b+c into a fused multiply-add, so float results match
#: a host computation operation by operation.
CFLAGS_M4: tuple[str, ...] = (
    "-mcpu=cortex-m4",
    "-mthumb",
    "-mfloat-abi=hard",
    "-mfpu=fpv4-sp-d16",
    "-std=c99",
)

#: Link flags: our own startup code instead of newlib's crt0, semihosting libc.
LDFLAGS_M4: tuple[str, ...] = (
    "-nostartfiles",
    "--specs=rdimon.specs",
    "-Wl,--gc-sections",
)

TARGET_DIR = Path(__file__).resolve().parent
STARTUP_C = TARGET_DIR / "startup.c"
LINKER_SCRIPT = TARGET_DIR / "mps2_an386.ld"

#: QEMU command line (before ``-kernel``).  ``-nographic`` is avoided on
#: purpose: it wires the monitor to stdin and fails when stdin is closed (CI).
QEMU_ARGS: tuple[str, ...] = (
    "-M", "mps2-an386",
    "-display", "none",
    "-monitor", "none",
    "-serial", "none",
    "-semihosting-config", "enable=on,target=native",
)

# Warnings for the runtime's own startup code (user sources get only what they ask for).
_STARTUP_WARN = ("-Wall", "-Wextra")


class HarnessError(RuntimeError):
    """Base class for harness failures (tool missing, build or run failure)."""


class BuildError(HarnessError):
    """Cross-compilation or linking failed; the message holds the compiler output."""


class QemuError(HarnessError):
    """QEMU failed to start, timed out, or the measurement was inconsistent."""


class ToolNotFoundError(HarnessError, ToolMissingError):
    """The cross compiler, its binutils or QEMU is not on PATH (the CLI's exit code 4)."""


# --------------------------------------------------------------------------
# Tools and cache
# --------------------------------------------------------------------------

def toolchain_available() -> bool:
    """True if ``arm-none-eabi-gcc`` and ``qemu-system-arm`` are on ``PATH``."""
    return shutil.which(GCC) is not None and shutil.which(QEMU) is not None


def require(tool: str) -> str:
    """The path of ``tool``; ``ToolNotFoundError`` naming it and its package if it is missing."""
    exe = shutil.which(tool)
    if exe is None:
        package = "qemu-system-arm" if tool == QEMU else "gcc-arm-none-eabi"
        raise ToolNotFoundError(f"{tool} is not on PATH (Debian/Ubuntu: apt-get install "
                                f"{package} libnewlib-arm-none-eabi)")
    return exe


def tool_identity(tool: str) -> str:
    """``cbuild.tool_identity`` of a cross tool (``GCC``, ``QEMU``), ``ToolNotFoundError``
    naming its package if it is missing."""
    return cbuild.tool_identity(require(tool))


def run_tool(
    cmd: Sequence[str], what: str, *, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(list(cmd), capture_output=True, text=True, cwd=cwd, check=False)
    if proc.returncode != 0:
        raise BuildError(
            f"{what} failed (exit {proc.returncode}):\n"
            f"$ {' '.join(cmd)}\n{proc.stdout}{proc.stderr}"
        )
    return proc


# --------------------------------------------------------------------------
# Building
# --------------------------------------------------------------------------

def _compile_flags(
    include_dirs: Iterable[Path | str],
    defines: Mapping[str, str | None],
    opt: str,
    extra_cflags: Iterable[str],
) -> list[str]:
    flags = [*CFLAGS_M4, opt]
    flags += [f"-I{Path(d).resolve()}" for d in include_dirs]
    for name, value in defines.items():
        flags.append(f"-D{name}" if value is None else f"-D{name}={value}")
    flags += list(extra_cflags)
    return flags


def _cached_object(source: Path, flags: Sequence[str]) -> tuple[Path, str]:
    """Compile ``source`` into the cache; return (cache entry dir, key).

    The key hashes the *preprocessed* source, so every included header (local
    or system) is covered, together with the flags and the compiler identity.
    The entry holds ``obj.o`` and ``obj.su`` (``-fstack-usage`` is always on).
    The compiler runs in the source's folder on its bare name, with include
    folders inside it given relative to it: nothing of the object or the key
    then depends on where that folder is, so the same sources written into a
    fresh temporary folder (the tests, the bench) hit the cache (without
    ``-g`` an object records no folder: only the file's name).
    """
    gcc = require(GCC)
    source = source.resolve()
    if not source.is_file():
        raise BuildError(f"source file not found: {source}")
    here = source.parent
    flags = [_relative_include(f, here) for f in flags]
    pre = subprocess.run([gcc, *flags, "-E", source.name], capture_output=True, check=False,
                         cwd=here)
    if pre.returncode != 0:
        raise BuildError(f"preprocessing {source} failed:\n{pre.stderr.decode(errors='replace')}")
    keyed_flags, text = _placed_anywhere(flags, pre.stdout)
    key = sha256("obj-v3", tool_identity(GCC), "\0".join(keyed_flags), source.name, text)
    entry = cache_dir() / "obj" / key[:2] / key
    if (entry / "obj.o").is_file():
        return entry, key
    tmp = new_tmp_dir()
    try:
        run_tool(
            [gcc, *flags, "-fstack-usage", "-c", source.name, "-o", str(tmp / "obj.o")],
            f"compiling {source}", cwd=here,
        )
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return publish(tmp, entry), key


def _placed_anywhere(flags: Sequence[str], pre: bytes) -> tuple[list[str], bytes]:
    """The flags and the preprocessed source with each include folder outside the source's
    (``-I/abs/dir``, e.g. a test's temporary folder holding a generated header) named by its
    place in the flags instead of its path, in the flags and in the line markers
    (``# 1 "/abs/dir/golden.h"``) only: the same files in another folder give the same key.
    A path elsewhere in the text (``__FILE__`` in the code) is kept: it is in the object."""
    placed = [f[2:] for f in flags if f.startswith("-I") and Path(f[2:]).is_absolute()]
    if not placed:
        return list(flags), pre
    names = {d: f"<include folder {i}>" for i, d in enumerate(dict.fromkeys(placed))}
    dirs = sorted(names, key=len, reverse=True)  # /a/b replaced before /a
    keyed = [f"-I{names[f[2:]]}" if f.startswith("-I") and f[2:] in names else f for f in flags]
    lines = pre.split(b"\n")
    for k, line in enumerate(lines):
        if line.startswith(b"# ") and b'"' in line:
            for d in dirs:
                line = line.replace(b'"' + d.encode() + b"/", b'"' + names[d].encode() + b"/")
            lines[k] = line
    return keyed, b"\n".join(lines)


def _relative_include(flag: str, here: Path) -> str:
    """``-I<dir>`` relative to ``here`` when ``dir`` is ``here`` or inside it; else as is."""
    if not flag.startswith("-I"):
        return flag
    d = Path(flag[2:])
    return f"-I{d.relative_to(here).as_posix() or '.'}" if d.is_relative_to(here) else flag


def compile_object(
    source: Path,
    out: Path,
    *,
    include_dirs: Sequence[Path | str] = (),
    defines: Mapping[str, str | None] = types.MappingProxyType({}),
    opt: str = "-O2",
    extra_cflags: Sequence[str] = (),
) -> Path:
    """Cross-compile one C file for the Cortex-M4F into object file ``out``.

    The stack-usage report is written next to it as ``out.with_suffix(".su")``.
    Uses the cache (see :func:`cache_dir`).  Returns ``out``.
    """
    flags = _compile_flags(include_dirs, defines, opt, extra_cflags)
    entry, _ = _cached_object(Path(source), flags)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(entry / "obj.o", out)
    shutil.copyfile(entry / "obj.su", out.with_suffix(".su"))
    return out


def artifacts_dir(elf: Path) -> Path:
    """Directory :func:`build_elf` fills next to ``elf``: ``<elf>.build/``.

    It holds one ``<stem>.o`` and ``<stem>.su`` per source (``startup.*`` for
    the runtime) and the linker map ``firmware.map``.
    """
    elf = Path(elf)
    return elf.with_name(elf.name + ".build")


def build_elf(
    sources: Sequence[Path],
    out: Path,
    *,
    include_dirs: Sequence[Path | str] = (),
    defines: Mapping[str, str | None] = types.MappingProxyType({}),
    opt: str = "-O2",
    extra_cflags: Sequence[str] = (),
    extra_ldflags: Sequence[str] = (),
) -> Path:
    """Cross-compile and link ``sources`` with the runtime into a bootable ELF.

    ``sources`` must define ``int main(void)``; ``runtime/target/startup.c``
    and ``mps2_an386.ld`` are added automatically, newlib (full, with float
    printf) + librdimon + libm are linked.  ``defines`` maps a macro name to its
    value (``None`` for a bare ``-DNAME``).  ``opt`` is the optimisation flag,
    ``extra_cflags`` apply to ``sources`` only (not to the startup code).

    Objects and the linked ELF are cached by content hash; the ELF is copied to
    ``out`` and per-object ``.o``/``.su`` files to :func:`artifacts_dir`.
    Raises :class:`BuildError` on failure.  Returns ``out``.
    """
    if not sources:
        raise BuildError("build_elf needs at least one source file")
    gcc = require(GCC)
    flags = _compile_flags(include_dirs, defines, opt, extra_cflags)
    startup_flags = [*CFLAGS_M4, opt, *_STARTUP_WARN]

    objects: list[tuple[str, Path, str]] = []  # (artifact stem, cache entry, key)
    used: set[str] = set()
    for src, src_flags in [(STARTUP_C, startup_flags)] + [(Path(s), flags) for s in sources]:
        entry, key = _cached_object(src, src_flags)
        stem, n = src.stem, 1
        while stem in used:  # same file name in two directories
            n += 1
            stem = f"{src.stem}-{n}"
        used.add(stem)
        objects.append((stem, entry, key))

    ldflags = [*CFLAGS_M4, opt, *LDFLAGS_M4, f"-T{LINKER_SCRIPT}", *extra_ldflags]
    link_key = sha256(
        "elf-v1", tool_identity(GCC), "\0".join(ldflags), LINKER_SCRIPT.read_bytes(),
        *[key for _, _, key in objects],
    )
    entry = cache_dir() / "elf" / link_key[:2] / link_key
    if not (entry / "firmware.elf").is_file():
        tmp = new_tmp_dir()
        try:
            run_tool(
                [gcc, *ldflags,
                 "-Xlinker", f"-Map={tmp / 'firmware.map'}",  # -Wl, would split on commas
                 *[str(e / "obj.o") for _, e, _ in objects],
                 "-lm", "-o", str(tmp / "firmware.elf")],
                f"linking {out}",
            )
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        entry = publish(tmp, entry)

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(entry / "firmware.elf", out)
    art = artifacts_dir(out)
    if art.exists():
        shutil.rmtree(art)
    art.mkdir()
    shutil.copyfile(entry / "firmware.map", art / "firmware.map")
    for stem, obj_entry, _ in objects:
        shutil.copyfile(obj_entry / "obj.o", art / f"{stem}.o")
        shutil.copyfile(obj_entry / "obj.su", art / f"{stem}.su")
    return out


# --------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class RunResult:
    """Outcome of one QEMU run.

    ``stdout``/``stderr``: what the guest wrote to semihosting stdout/stderr
    (QEMU's own diagnostics also land in ``stderr``).  ``returncode``: the
    guest's exit status (``main``'s return value; 128 + exception number if an
    unhandled exception hit the runtime's default handler).  ``wall_time_s``:
    host wall-clock duration of the QEMU process, seconds.
    """

    stdout: str
    returncode: int
    stderr: str = ""
    wall_time_s: float = 0.0


def qemu_escape(value: str) -> str:
    """Escape a value for a QEMU ``key=value,...`` option (commas are doubled)."""
    return value.replace(",", ",,")


def run_qemu(elf: Path, extra_args: Sequence[str], timeout: float) -> RunResult:
    elf = Path(elf)
    if not elf.is_file():
        raise QemuError(f"ELF not found: {elf}")
    # QEMU would load any other file as a raw image and then lock up: check first.
    header = elf.read_bytes()[:20]
    is_arm32_elf = (
        len(header) == 20 and header[:4] == b"\x7fELF" and header[4] == 1  # ELFCLASS32
        and header[18:20] == b"\x28\x00"  # e_machine EM_ARM, little-endian
    )
    if not is_arm32_elf:
        raise QemuError(f"not a 32-bit ARM ELF file: {elf}")
    qemu = shutil.which(QEMU)
    if qemu is None:
        raise QemuError(f"{QEMU} not found on PATH; cannot run {elf}")
    cmd = [qemu, *QEMU_ARGS, *extra_args, "-kernel", str(elf)]
    t0 = time.monotonic()
    try:
        proc = subprocess.run(
            cmd, stdin=subprocess.DEVNULL, capture_output=True, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired as exc:  # subprocess.run has killed QEMU already
        raise QemuError(
            f"QEMU timed out after {timeout:g} s running {elf} (guest hung or too slow?)\n"
            f"stdout so far:\n{(exc.stdout or b'').decode(errors='replace')[-2000:]}"
        ) from None
    except OSError as exc:
        raise QemuError(f"could not start QEMU for {elf}: {exc}") from exc
    elapsed = time.monotonic() - t0
    stdout = proc.stdout.decode(errors="replace")
    stderr = proc.stderr.decode(errors="replace")
    # QEMU reports its own start-up errors as "qemu-system-arm: ..." on stderr.
    qemu_errors = [ln for ln in stderr.splitlines() if ln.startswith(f"{QEMU}:")]
    if proc.returncode != 0 and qemu_errors:
        raise QemuError(
            f"QEMU failed to run {elf} (exit {proc.returncode}):\n"
            + "\n".join(qemu_errors) + f"\n$ {' '.join(cmd)}"
        )
    # "qemu: fatal: Lockup ..." (fault while faulting, bad vector table) aborts QEMU.
    if proc.returncode < 0 or "qemu: fatal:" in stderr:
        raise QemuError(
            f"QEMU aborted while running {elf} (status {proc.returncode}):\n{stderr[-2000:]}"
        )
    return RunResult(stdout=stdout, returncode=proc.returncode, stderr=stderr, wall_time_s=elapsed)


def run_elf(elf: Path, *, timeout: float = 60.0) -> RunResult:
    """Run ``elf`` on ``qemu-system-arm -M mps2-an386`` with semihosting.

    ``timeout`` is host wall-clock seconds.  Raises :class:`QemuError` naming
    the ELF if QEMU cannot start, rejects the image, or times out.  A non-zero
    guest exit status is *not* an error: check ``RunResult.returncode``.
    """
    return run_qemu(Path(elf), (), timeout)


# --------------------------------------------------------------------------
# Instruction counting
# --------------------------------------------------------------------------

def symbol_address(elf: Path, name: str) -> int:
    """Address (bytes) of symbol ``name`` in ``elf``, Thumb bit cleared."""
    proc = run_tool([require(NM), "--defined-only", str(elf)], f"nm {elf}")
    found = {
        int(parts[0], 16) & ~1
        for parts in (line.split() for line in proc.stdout.splitlines())
        if len(parts) == 3 and parts[2] == name
    }
    if not found:
        raise HarnessError(f"symbol {name!r} not found in {elf}")
    if len(found) > 1:  # e.g. two static functions of that name in different files
        raise HarnessError(f"symbol {name!r} is ambiguous in {elf}: {sorted(map(hex, found))}")
    return found.pop()

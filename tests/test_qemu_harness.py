"""Tests for runtime/qemu.py: Cortex-M4F build, QEMU run, instruction counts, size reports.

Every test builds a small firmware from C written into ``tmp_path``.  The whole
module is skipped when arm-none-eabi-gcc or qemu-system-arm is missing (tools.CORTEX_M4F).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
import tools
from sbtwr.target import icount, qemu, reports

pytestmark = pytest.mark.tools(*tools.CORTEX_M4F)

MARKERS = r"""
__attribute__((noinline)) void bench_begin(void) { __asm__ volatile("" ::: "memory"); }
__attribute__((noinline)) void bench_end(void) { __asm__ volatile("" ::: "memory"); }
"""


@pytest.fixture(scope="module", autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory):
    """Use a fresh build cache so the tests also exercise cold builds."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SBTWR_CACHE", str(tmp_path_factory.mktemp("sbtwr-cache")))
        yield


def _build(tmp_path: Path, source: str, name: str = "fw", **kwargs) -> Path:
    src = tmp_path / f"{name}.c"
    src.write_text(source)
    return qemu.build_elf([src], tmp_path / f"{name}.elf", **kwargs)


def _c_array(name: str, ctype: str, values: np.ndarray, fmt: str) -> str:
    body = ", ".join(fmt.format(int(v)) for v in values)
    return f"{ctype} {name}[{len(values)}] = {{{body}}};\n"


# --------------------------------------------------------------------------
# floating point: bit-exact against numpy
# --------------------------------------------------------------------------

def _float32_inputs(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(20240611)
    a = rng.uniform(-1000.0, 1000.0, n).astype(np.float32)
    b = (rng.choice([-1.0, 1.0], n) * rng.uniform(1e-3, 500.0, n)).astype(np.float32)
    c = rng.uniform(-10.0, 10.0, n).astype(np.float32)
    a[:4] = np.array([1.0, 3.0e38, 1.0e-30, 0.1], dtype=np.float32)   # rounding / overflow cases
    b[:4] = np.array([3.0, 10.0, 1.0e-8, 0.2], dtype=np.float32)
    return a, b, c


def test_float32_ops_bit_exact_vs_numpy(tmp_path: Path) -> None:
    n = 64
    a, b, c = _float32_inputs(n)
    src = "#include <stdint.h>\n#include <stdio.h>\n#include <string.h>\n#include <math.h>\n"
    for name, arr in (("A", a), ("B", b), ("C", c)):
        src += _c_array(name, "uint32_t", arr.view(np.uint32), "0x{:08x}u")
    src += r"""
static float f(uint32_t u) { float x; memcpy(&x, &u, 4); return x; }
static void put(float x) { uint32_t u; memcpy(&u, &x, 4); printf("%08lx ", (unsigned long)u); }
int main(void) {
    for (int i = 0; i < %d; i++) {
        float a = f(A[i]), b = f(B[i]), c = f(C[i]);
        put(a + b); put(a - b); put(a * b); put(a / b); put(a * b + c); put(sqrtf(fabsf(a)));
        printf("\n");
    }
    return 0;
}
""".replace("%d", str(n))
    res = qemu.run_elf(_build(tmp_path, src), timeout=30)
    assert res.returncode == 0, res.stderr
    got = np.array([[int(w, 16) for w in ln.split()] for ln in res.stdout.splitlines()],
                   dtype=np.uint32)
    with np.errstate(over="ignore"):
        want = np.stack(
            [a + b, a - b, a * b, a / b, (a * b) + c, np.sqrt(np.abs(a))], axis=1
        ).astype(np.float32).view(np.uint32)
    assert got.shape == want.shape
    mismatches = np.argwhere(got != want)
    assert mismatches.size == 0, f"first mismatches (row, op): {mismatches[:5].tolist()}"
    assert want[1, 2] == 0x7F800000  # 3e38 * 10 overflowed to +inf on both sides


def test_float64_ops_bit_exact_vs_numpy(tmp_path: Path) -> None:
    n = 48
    rng = np.random.default_rng(7)
    a = rng.uniform(-1e6, 1e6, n)
    b = rng.choice([-1.0, 1.0], n) * rng.uniform(1e-6, 1e3, n)
    c = rng.uniform(-1.0, 1.0, n)
    a[0], b[0] = 1.0, 3.0
    src = "#include <stdint.h>\n#include <stdio.h>\n#include <string.h>\n#include <math.h>\n"
    for name, arr in (("A", a), ("B", b), ("C", c)):
        src += _c_array(name, "uint64_t", arr.view(np.uint64), "0x{:016x}ull")
    src += r"""
static double d(uint64_t u) { double x; memcpy(&x, &u, 8); return x; }
static void put(double x) {
    uint64_t u; memcpy(&u, &x, 8);
    printf("%08lx%08lx ", (unsigned long)(u >> 32), (unsigned long)(u & 0xffffffffu));
}
int main(void) {
    for (int i = 0; i < %d; i++) {
        double a = d(A[i]), b = d(B[i]), c = d(C[i]);
        put(a + b); put(a - b); put(a * b); put(a / b); put(a * b + c); put(sqrt(fabs(a)));
        printf("\n");
    }
    return 0;
}
""".replace("%d", str(n))
    res = qemu.run_elf(_build(tmp_path, src), timeout=30)
    assert res.returncode == 0, res.stderr
    got = np.array([[int(w, 16) for w in ln.split()] for ln in res.stdout.splitlines()],
                   dtype=np.uint64)
    want = np.stack(
        [a + b, a - b, a * b, a / b, (a * b) + c, np.sqrt(np.abs(a))], axis=1
    ).view(np.uint64)
    assert got.shape == want.shape
    mismatches = np.argwhere(got != want)
    assert mismatches.size == 0, f"first mismatches (row, op): {mismatches[:5].tolist()}"


# --------------------------------------------------------------------------
# exit status, faults, failures
# --------------------------------------------------------------------------

EXIT_SRC = r"""
#include <stdio.h>
#include <stdlib.h>
static void leave(int code) { printf("leaving via exit\n"); exit(code); }
int main(void) {
    printf("hello from m4\n");
#ifdef VIA_EXIT
    leave(CODE);
#endif
    return CODE;
}
"""


@pytest.mark.parametrize("code,via_exit", [(0, False), (3, False), (42, True)])
def test_exit_status_propagates(tmp_path: Path, code: int, via_exit: bool) -> None:
    defines: dict[str, str | None] = {"CODE": str(code)}
    if via_exit:
        defines["VIA_EXIT"] = None
    res = qemu.run_elf(_build(tmp_path, EXIT_SRC, defines=defines), timeout=20)
    assert res.returncode == code
    assert res.stdout.startswith("hello from m4\n")
    assert ("leaving via exit" in res.stdout) == via_exit


def test_unhandled_fault_exits_with_128_plus_exception(tmp_path: Path) -> None:
    src = r"""
#include <stdint.h>
int main(void) { void (*f)(void) = (void (*)(void))(uintptr_t)0x30000001u; f(); return 0; }
"""
    res = qemu.run_elf(_build(tmp_path, src), timeout=20)
    assert res.returncode == 128 + 3  # HardFault (escalated bus fault on instruction fetch)
    assert "unhandled exception 003" in res.stderr


def test_timeout_raises_naming_the_elf(tmp_path: Path) -> None:
    elf = _build(tmp_path, "int main(void) { for (;;) { __asm__ volatile(\"\"); } }\n", name="hang")
    with pytest.raises(qemu.QemuError, match=re.escape(str(elf))):
        qemu.run_elf(elf, timeout=1.0)


def test_bad_image_raises_naming_the_elf(tmp_path: Path) -> None:
    bogus = tmp_path / "not_an_elf.elf"
    bogus.write_bytes(b"\x7fELF garbage")
    with pytest.raises(qemu.QemuError, match=r"not_an_elf\.elf"):
        qemu.run_elf(bogus, timeout=20)
    # A valid ELF whose vector table points nowhere: QEMU locks up and aborts.
    src = tmp_path / "novec.c"
    src.write_text("int main(void) { return 0; }\n")
    obj = qemu.compile_object(src, tmp_path / "novec.o")
    raw = tmp_path / "novec.elf"
    subprocess.run(["arm-none-eabi-gcc", *qemu.CFLAGS_M4, "-nostdlib", "-Wl,-e,main",
                    str(obj), "-o", str(raw)], check=True, capture_output=True)
    with pytest.raises(qemu.QemuError, match=r"novec\.elf"):
        qemu.run_elf(raw, timeout=20)
    with pytest.raises(qemu.QemuError, match=r"missing\.elf"):
        qemu.run_elf(tmp_path / "missing.elf")


def test_compile_error_raises_build_error(tmp_path: Path) -> None:
    with pytest.raises(qemu.BuildError, match="undeclared"):
        _build(tmp_path, "int main(void) { return nope; }\n")


# --------------------------------------------------------------------------
# instruction counting vs. objdump
# --------------------------------------------------------------------------

_FUNC_RE = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
_INSN_RE = re.compile(r"^\s+([0-9a-f]+):\s+(\S+)\s*(.*)$")


def _disassemble(elf: Path) -> dict[str, list[tuple[int, str, str]]]:
    """Function -> [(address, mnemonic, operands)], literal-pool words removed."""
    out = subprocess.run(
        ["arm-none-eabi-objdump", "-d", "--no-show-raw-insn", str(elf)],
        capture_output=True, text=True, check=True,
    ).stdout
    funcs: dict[str, list[tuple[int, str, str]]] = {}
    current: list[tuple[int, str, str]] | None = None
    for line in out.splitlines():
        if m := _FUNC_RE.match(line):
            current = funcs.setdefault(m.group(2), [])
        elif current is not None and (m := _INSN_RE.match(line)) and not m.group(2).startswith("."):
            current.append((int(m.group(1), 16), m.group(2), m.group(3)))
    return funcs


def _is_return(mnemonic: str, operands: str) -> bool:
    bx_lr = mnemonic == "bx" and operands.startswith("lr")
    return bx_lr or (mnemonic.startswith("pop") and "pc" in operands)


def _straight_body(insns: list[tuple[int, str, str]]) -> int:
    """Instructions executed by a branch-free function: everything up to its return."""
    for i, (_, mnem, ops) in enumerate(insns):
        if _is_return(mnem, ops):
            return i + 1
        assert not mnem.startswith(("b", "cb", "it", "tb")), f"not straight-line: {mnem} {ops}"
    raise AssertionError("no return instruction found")


Insns = list[tuple[int, str, str]]


def _region_between_calls(insns: Insns, first: str, second: str) -> Insns:
    """Caller instructions after ``bl first`` up to and including ``bl second``."""
    calls = [i for i, (_, m, ops) in enumerate(insns) if m == "bl" and f"<{first}>" in ops]
    ends = [i for i, (_, m, ops) in enumerate(insns) if m == "bl" and f"<{second}>" in ops]
    assert len(calls) == 1 and len(ends) == 1 and calls[0] < ends[0]
    return insns[calls[0] + 1: ends[0] + 1]


STRAIGHT_SRC = MARKERS + r"""
#include <stdint.h>
#include <stdio.h>
volatile uint32_t va = 0x12345678u, vb = 0x9abcdef0u;
__attribute__((noinline)) uint32_t straight(uint32_t a, uint32_t b)
{
    uint32_t x = a * 2654435761u;
    x ^= b >> 3;
    x += a << 7;
    x = (x >> 11) | (x << 21);
    x -= b * 40503u;
    return x ^ (x >> 16);
}
int main(void)
{
    uint32_t a = va, b = vb;
    bench_begin();
    uint32_t r = straight(a, b);
    bench_end();
    printf("%08lx\n", (unsigned long)r);
    return 0;
}
"""


def _straight_reference(a: int, b: int) -> int:
    m = 0xFFFFFFFF
    x = (a * 2654435761) & m
    x ^= b >> 3
    x = (x + (a << 7)) & m
    x = ((x >> 11) | (x << 21)) & m
    x = (x - b * 40503) & m
    return x ^ (x >> 16)


def test_straight_line_count_matches_objdump(tmp_path: Path) -> None:
    elf = _build(tmp_path, STRAIGHT_SRC, name="straight")
    res = qemu.run_elf(elf, timeout=20)
    assert res.returncode == 0
    assert int(res.stdout.strip(), 16) == _straight_reference(0x12345678, 0x9ABCDEF0)

    funcs = _disassemble(elf)
    region = _region_between_calls(funcs["main"], "bench_begin", "bench_end")
    # Between the markers main may only set up arguments and call straight().
    branches = [(m, ops) for _, m, ops in region if m.startswith(("b", "cb", "it", "tb"))]
    assert [m for m, _ in branches] == ["bl", "bl"]
    assert "<straight>" in branches[0][1] and "<bench_end>" in branches[1][1]
    body = _straight_body(funcs["straight"])
    assert body >= 8  # the function really does the arithmetic
    expected = _straight_body(funcs["bench_begin"]) + len(region) + body

    counts = {icount.count_instructions(elf, "bench_begin", "bench_end") for _ in range(3)}
    assert counts == {expected}, f"objdump says {expected}"
    assert icount.count_instructions(elf, "bench_begin", "bench_end", method="trace") == expected


LOOP_SRC = MARKERS + r"""
volatile int sink;
volatile int iterations[] = {1, 2, 10, 100, 1000};
__attribute__((noinline)) void loop(int n) { for (int i = 0; i < n; i++) sink = i; }
int main(void)
{
    for (unsigned k = 0; k < sizeof iterations / sizeof iterations[0]; k++) {
        int n = iterations[k];
        bench_begin();
        loop(n);
        bench_end();
    }
    return 0;
}
"""


def _loop_body_length(insns: list[tuple[int, str, str]]) -> int:
    """Instructions per iteration: from the backward branch's target to the branch."""
    addrs = [a for a, _, _ in insns]
    back = []
    for i, (addr, mnem, ops) in enumerate(insns):
        m = re.match(r"([0-9a-f]+) <", ops)
        if mnem.startswith("b") and mnem != "bl" and m and int(m.group(1), 16) < addr:
            back.append(i - addrs.index(int(m.group(1), 16)) + 1)
    assert len(back) == 1, f"expected exactly one loop, found {len(back)}"
    return back[0]


def test_loop_count_is_linear_in_iterations(tmp_path: Path) -> None:
    elf = _build(tmp_path, LOOP_SRC, name="loop")
    per_iter = _loop_body_length(_disassemble(elf)["loop"])
    ns = [1, 2, 10, 100, 1000]
    counts = icount.instruction_intervals(elf, "bench_begin", "bench_end")
    assert len(counts) == len(ns)
    base = counts[0] - per_iter * ns[0]
    assert base > 0
    assert counts == [base + per_iter * n for n in ns], f"per-iteration {per_iter} from objdump"
    assert icount.count_instructions(elf, "bench_begin", "bench_end") == sum(counts)
    assert icount.instruction_intervals(elf, "bench_begin", "bench_end", method="trace") == counts


def test_unreached_marker_raises(tmp_path: Path) -> None:
    src = MARKERS + "int main(void) { bench_begin(); return 0; }\n"
    elf = _build(tmp_path, src, name="nomarker")
    with pytest.raises(qemu.QemuError, match="no complete"):
        icount.count_instructions(elf, "bench_begin", "bench_end")
    with pytest.raises(qemu.HarnessError, match="not_a_symbol"):
        icount.count_instructions(elf, "bench_begin", "not_a_symbol")


# --------------------------------------------------------------------------
# size / stack reports, cache
# --------------------------------------------------------------------------

SIZES_SRC = r"""
#include <stdint.h>
int32_t table[10] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};   /* 40 bytes .data */
int32_t scratch[25];                                    /* 100 bytes .bss */
int32_t fixed_frame(int32_t k)
{
    volatile int32_t buf[64];                           /* >= 256 bytes of stack */
    for (int i = 0; i < 64; i++) buf[i] = i * k;
    scratch[k & 15] = buf[k & 63];
    return buf[(k + 1) & 63] + table[k % 10];
}
int32_t variable_frame(int n)
{
    volatile int32_t vla[n];                            /* VLA: "dynamic" stack usage */
    for (int i = 0; i < n; i++) vla[i] = i;
    return vla[n - 1];
}
"""


def test_section_sizes_and_stack_usage(tmp_path: Path) -> None:
    src = tmp_path / "sizes.c"
    src.write_text(SIZES_SRC)
    obj = qemu.compile_object(src, tmp_path / "sizes.o")
    sizes = reports.section_sizes(obj)
    assert set(sizes) == {"text", "data", "bss"}
    assert sizes["data"] == 40 and sizes["bss"] == 100
    assert 20 < sizes["text"] < 1000

    su = reports.stack_usage([obj.with_suffix(".su")])
    assert set(su) == {"fixed_frame", "variable_frame"}
    assert 256 <= su["fixed_frame"] < 512
    assert su.qualifiers["fixed_frame"] == "static"
    assert su.non_static == {"variable_frame": su.qualifiers["variable_frame"]}
    assert su.qualifiers["variable_frame"].startswith("dynamic")


def test_elf_sizes_and_artifacts(tmp_path: Path) -> None:
    elf = _build(tmp_path, "int main(void) { return 0; }\n", name="tiny")
    sizes = reports.section_sizes(elf)
    assert sizes["text"] > 1000  # vectors + startup + newlib exit path
    assert sizes["data"] > 0 and sizes["bss"] >= 0
    art = qemu.artifacts_dir(elf)
    su = reports.stack_usage(sorted(art.glob("*.su")))
    assert {"main", "Reset_Handler", "Default_Handler"} <= set(su)
    assert su.non_static == {}
    assert (art / "firmware.map").is_file()


def test_cache_keys_follow_content(tmp_path: Path) -> None:
    inc = tmp_path / "inc"
    inc.mkdir()
    (inc / "value.h").write_text("#define VALUE 5\n")
    src = tmp_path / "cached.c"
    src.write_text('#include "value.h"\nint main(void) { return VALUE + OFFSET; }\n')
    elf_dir = qemu.cache_dir() / "elf"

    def build(offset: str) -> tuple[int, int]:
        elf = qemu.build_elf([src], tmp_path / "cached.elf", include_dirs=[inc],
                             defines={"OFFSET": offset})
        return qemu.run_elf(elf, timeout=20).returncode, sum(1 for _ in elf_dir.glob("*/*"))

    rc1, n1 = build("1")
    rc2, n2 = build("1")
    assert (rc1, rc2) == (6, 6) and n2 == n1          # identical inputs: cache hit
    rc3, n3 = build("2")
    assert rc3 == 7 and n3 == n1 + 1                  # new define: new entry
    (inc / "value.h").write_text("#define VALUE 9\n")
    rc4, n4 = build("2")
    assert rc4 == 11 and n4 == n1 + 2                 # header change seen through preprocessing



def test_an_include_folder_elsewhere_is_keyed_by_content_not_place(tmp_path: Path) -> None:
    """The same header in two temporary folders (a test's generated header, outside the
    source's folder): one object; another header's content, or ``__FILE__`` (the path is then
    in the object): another."""
    src = tmp_path / "src" / "uses.c"
    src.parent.mkdir()
    src.write_text('#include "value.h"\nint value(void) { return VALUE; }\n')
    obj_dir = qemu.cache_dir() / "obj"

    def compile_with(folder: str, header: str) -> int:
        inc = tmp_path / folder
        inc.mkdir(exist_ok=True)
        (inc / "value.h").write_text(header)
        qemu.compile_object(src, tmp_path / f"{folder}.o", include_dirs=[inc])
        return sum(1 for _ in obj_dir.glob("*/*"))

    n1 = compile_with("a", "#define VALUE 5\n")
    assert compile_with("b", "#define VALUE 5\n") == n1  # same content elsewhere: a hit
    assert (tmp_path / "a.o").read_bytes() == (tmp_path / "b.o").read_bytes()
    assert compile_with("c", "#define VALUE 6\n") == n1 + 1
    # the header's own path, in the object
    named = 'static const char path[] = __FILE__;\n#define VALUE ((int)sizeof(path))\n'
    n2 = compile_with("d", named)
    assert compile_with("ee", named) == n2 + 1

def test_one_tool_identity_for_the_host_and_the_cross_tools():
    # the cross tools' cache keys and the host compiler's come from one function
    # (sbtwr.core.cbuild.tool_identity): the resolved path, then the --version banner
    import os
    import shutil

    from sbtwr.core import cbuild

    for tool in (qemu.GCC, qemu.QEMU):
        ident = qemu.tool_identity(tool)
        assert ident == cbuild.tool_identity(tool)
        path, banner = ident.split("\n")
        assert path == os.path.realpath(shutil.which(tool)) and banner
    with pytest.raises(qemu.ToolNotFoundError, match="not on PATH"):
        qemu.tool_identity("sbtwr-no-such-tool")

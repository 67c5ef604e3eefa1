"""Controller step cost in instructions: our generated C against CasADi's own generated C.

Host (x86-64): valgrind callgrind counts the instructions of K calls inside one function of a
driver program (the warm-up call is outside it), divided by K. Both libraries are compiled the
same way, as shared objects: -O2 -fPIC -shared -fno-semantic-interposition (CasADi's helpers
are not static: without that flag every call to them would go through the PLT), linked with
-Wl,-z,now (no lazy binding inside the count). Ours is the whole step (input checks, the law,
the output checks); CasADi's is the bare evaluation of the same function.

Cortex-M4F: the instruction counts of bench/embedded.py (QEMU TCG plugin), float and
double.
"""

from __future__ import annotations

import re
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from sbtwr.control import controllers
from sbtwr.core import artifacts, cbuild
from sbtwr.host_c import controllers as cctl
from sbtwr.robot.params import table_i

SO_FLAGS = ("-O2", "-std=c99", "-fPIC", "-shared", "-fno-semantic-interposition",
            "-Wl,-z,now")
CALLS = 1000


def _literal(v: float) -> str:
    return repr(float(v))


def _driver(decls: str, setup: str, call: str) -> str:
    return f"""
#include <stdio.h>
{decls}
__attribute__((noinline)) void bench_region(void);
int main(void) {{
{setup}
    {call} /* warm-up, not counted */
    bench_region();
    return 0;
}}
"""


def _callgrind(exe: Path) -> int:
    """Instructions counted inside bench_region (the library is found by rpath)."""
    with tempfile.TemporaryDirectory() as td:
        out = Path(td) / "cg.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                        "--toggle-collect=bench_region", str(exe)], check=True,
                       capture_output=True)
        text = out.read_text()
    m = re.search(r"^summary:\s+(\d+)", text, re.M) or re.search(r"^totals:\s+(\d+)", text,
                                                                  re.M)
    if m is None:
        raise RuntimeError(f"no callgrind summary for {exe}")
    return int(m.group(1))


def _build(d: Path, lib_sources: dict[str, str], lib_name: str, flags: tuple[str, ...],
           main: str) -> Path:
    cc = cbuild.host_compiler()
    for f, text in lib_sources.items():
        (d / f).write_text(text)
    c_files = [str(d / f) for f in lib_sources if f.endswith(".c")]
    subprocess.run([cc, *SO_FLAGS, *flags, "-I", str(d), *c_files, "-o",
                    str(d / f"lib{lib_name}.so"), "-lm"], check=True, capture_output=True)
    (d / "main.c").write_text(main)
    exe = d / "main"
    subprocess.run([cc, "-O2", "-std=c99", *flags, "-I", str(d), str(d / "main.c"), "-L", str(d),
                    f"-l{lib_name}", "-Wl,-z,now", f"-Wl,-rpath,{d}", "-o", str(exe), "-lm"],
                   check=True,
                   capture_output=True)
    return exe


def _inputs(name: str) -> tuple[np.ndarray, ...]:
    ctl = controllers.load(name)
    x = np.array([0.0, -0.3, -0.2, 0.02, 0.1, 0.3, 0.05])
    ref = np.array([0.1, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    th = controllers.initial_theta(ctl) if ctl.adaptive else np.zeros(0)
    return x, ref, table_i().vector(), ctl.gains(), th


def ours(name: str, real: str = "double", directory: Path | None = None) -> int:
    """Instructions per ``<prefix>_step`` of the generated C (x86-64, callgrind)."""
    return ours_in(cctl.c_dir(directory), name, real)


def ours_in(d_c: Path, name: str, real: str, theta0: np.ndarray | None = None) -> int:
    """As ``ours`` for the C library in directory ``d_c`` (its sbtwr_c.json names it)."""
    spec = cctl.manifest(d_c)["controllers"][name]
    p, st = spec["prefix"], spec["state_type"]
    x, ref, *_ = _inputs(name)
    del theta0  # init loads the library's own theta0
    diag = ", diag" if spec["n_diag"] else ""
    decls = (f'#include "sbtwr_controller.h"\nstatic {st} state;\n'
             f"static sbtwr_real x[7] = {{{', '.join(map(_literal, x))}}};\n"
             f"static sbtwr_real ref[7] = {{{', '.join(map(_literal, ref))}}};\n"
             f"static sbtwr_real u[2], diag[{max(spec['n_diag'], 1)}];\n"
             f"volatile int sink;\n"
             f"void bench_region(void) {{ for (int i = 0; i < {CALLS}; i++) "
             f"sink += (int){p}_step(&state, x, ref, u{diag}); }}\n")
    setup = f"    if ({p}_init(sbtwr_table1_params, {p}_default_gains, &state)) return 1;"
    srcs = {"sbtwr_common.h": (d_c / "sbtwr_common.h").read_text(),
            "sbtwr_controller.h": (d_c / "sbtwr_controller.h").read_text(),
            "sbtwr_controller.c": (d_c / "sbtwr_controller.c").read_text()}
    with tempfile.TemporaryDirectory() as td:
        exe = _build(Path(td), srcs, "sbtwrctl", cctl.real_flags(real),
                     _driver(decls, setup, f"{p}_step(&state, x, ref, u{diag});"))
        return round(_callgrind(exe) / CALLS)


def casadi_generated(name: str) -> tuple[int, int]:
    """Instructions per call of CasADi's ``Function.generate`` C of the same controller, and
    the function's SX instruction count."""
    fn = artifacts.function(name)
    x, ref, p, g, th = _inputs(name)
    args = [x, ref, p, g] + ([th] if th.size else [])
    with tempfile.TemporaryDirectory() as td:
        d = Path(td)
        cg = ca.CodeGenerator(f"{name}_cg.c", {"with_header": True})
        cg.add(fn)
        cg.generate(str(d) + "/")
        srcs = {f"{name}_cg.c": (d / f"{name}_cg.c").read_text(),
                f"{name}_cg.h": (d / f"{name}_cg.h").read_text()}
        arrays = "\n".join(
            f"static double a{i}[{max(a.size, 1)}] = {{{', '.join(map(_literal, a)) or '0'}}};"
            for i, a in enumerate(args))
        nout = fn.n_out()
        outs = "\n".join(f"static double r{i}[{fn.nnz_out(i)}];" for i in range(nout))
        decls = (f'#include "{name}_cg.h"\n{arrays}\n{outs}\n'
                 f"static const double *arg[{len(args)}];\nstatic double *res[{nout}];\n"
                 f"static long long iw[64]; static double w[{fn.sz_w() + 16}];\n"
                 f"volatile int sink;\n"
                 f"void bench_region(void) {{ for (int i = 0; i < {CALLS}; i++) "
                 f"sink += {name}(arg, res, iw, w, 0); }}\n")
        setup = "\n".join([*(f"    arg[{i}] = a{i};" for i in range(len(args))),
                           *(f"    res[{i}] = r{i};" for i in range(nout))])
        exe = _build(d, srcs, "casadictl", (), _driver(decls, setup,
                                                       f"{name}(arg, res, iw, w, 0);"))
        return round(_callgrind(exe) / CALLS), int(fn.n_instructions())


def op_count(name: str) -> int:
    """Operations after CSE of the generated C step (the printer's count, a lower bound)."""
    return int(cctl.manifest()["controllers"][name]["ops"])


def run() -> list[dict[str, Any]]:
    rows = []
    for name in ("smc", "fbfn"):
        cas, sx = casadi_generated(name)
        rows.append({"controller": name, "ops_after_cse": op_count(name),
                     "ours_double": ours(name, "double"), "ours_float": ours(name, "float"),
                     "casadi_generate_double": cas, "casadi_sx_instructions": sx})
    return rows

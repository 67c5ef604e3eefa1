"""The generated controllers on a Cortex-M4F, measured (the "Embedded" section of BENCHMARKS.md).

With ``arm-none-eabi-gcc`` and ``qemu-system-arm`` on PATH (``runtime.qemu``), for the float and
the double build:

* ``.text/.data/.bss`` of ``sbtwr_controller.o`` at -Os and -O2, and each controller's share
  (``arm-none-eabi-nm -S``: its functions and constant tables);
* stack: the frames GCC reports (``-fstack-usage``) along each step's call chain (step, eval,
  the largest helper; libm not included), and the high-water mark measured under QEMU by
  painting the stack before one step (libm included);
* instructions per step on the M4 (``target.icount.instruction_intervals``, exact), one step at
  a fixed tracking input after init with Table I and the default gains; likewise for each
  estimator of ``sbtwr_estimator.c`` (when the files hold it): one step with every sample
  delivered after init with Table I, the default config and the same state.

These are measurements of the generated C with one toolchain (whose versions the report
records), so they live in ``make bench``, not in ``generated/``: the derivation never compiles
or runs anything. Without the toolchain the section says what to install.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from sbtwr.derive.codegen.c import render as c_render
from sbtwr.derive.codegen.c.render import signed_literal
from sbtwr.target import icount, qemu, reports

#: The step's input: on a 0.5 m/s line along +X, 0.3 m to its right, turned and tilted a little.
BENCH_X = (0.0, -0.3, -0.2, 0.02, 0.1, 0.3, 0.05)
BENCH_REF = (0.1, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)
#: The estimators' step input: torques, a gyro and accelerometer sample of a robot tilted and
#: turning a little, and encoder increments of about one count.
BENCH_U = (1.5, 1.2)
BENCH_GYRO = (0.01, 0.1, 0.06)
BENCH_ACCEL = (0.4, 0.02, 9.8)
BENCH_DPHI = (0.003, 0.0031)
HELPERS = ("sbtwr_all_finite", "sbtwr_copy")  # what a step calls besides its eval
REALS = ("float", "double")
OPTS = ("-Os", "-O2")


def _first_line(cmd: Sequence[str]) -> str:
    out = subprocess.run(list(cmd), capture_output=True, text=True, check=False).stdout
    return out.splitlines()[0].strip() if out else "?"


def _defines(real: str) -> dict[str, str | None]:
    return {"SBTWR_DOUBLE": None} if real == "double" else {}


def _symbol_sizes(obj: Path) -> dict[str, tuple[str, int]]:
    """Symbol -> (nm type letter, size in bytes) of the sized symbols of an object."""
    out = subprocess.run(["arm-none-eabi-nm", "-S", "--defined-only", str(obj)],
                         capture_output=True, text=True, check=True).stdout
    sizes: dict[str, tuple[str, int]] = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4:
            sizes[parts[3]] = (parts[2], int(parts[1], 16))
    return sizes


def _measure_object(work: Path, real: str, opt: str) -> dict[str, Any]:
    obj = qemu.compile_object(work / "sbtwr_controller.c",
                              work / f"ctl-{real}{opt}.o", include_dirs=[work],
                              defines=_defines(real), opt=opt)
    su = reports.stack_usage([obj.with_suffix(".su")])
    return {"sections": reports.section_sizes(obj), "symbols": _symbol_sizes(obj),
            "stack": dict(su), "non_static": su.non_static}


def _measure_target(work: Path, real: str) -> dict[str, Any]:
    units = [work / "bench_main.c", work / "sbtwr_controller.c"]
    if (work / "sbtwr_estimator.c").exists():
        units.append(work / "sbtwr_estimator.c")
    elf = qemu.build_elf(units,
                         work / f"bench-{real}.elf", include_dirs=[work],
                         defines=_defines(real), opt="-O2")
    counts = icount.instruction_intervals(elf, "bench_begin", "bench_end", timeout=120)
    run = qemu.run_elf(elf, timeout=120)
    if run.returncode != 0:
        raise RuntimeError(f"benchmark firmware failed ({run.returncode}): {run.stderr}")
    lines = dict(re.findall(r"^(\S+) (status=\S+ stack=\d+)$", run.stdout, re.M))
    bad = [k for k, v in lines.items() if not v.startswith("status=0 ")]
    if bad or not lines:
        raise RuntimeError(f"benchmark step did not return SBTWR_OK: {run.stdout}")
    return {"counts": counts, "lines": lines}


def _stack_chain(stack: Mapping[str, int], prefix: str) -> tuple[int, str]:
    """Frames along step -> eval -> largest helper (eval absent if inlined), in bytes."""
    parts = [(f, stack[f]) for f in (f"{prefix}_step", f"{prefix}_eval") if f in stack]
    helpers = [(f, stack[f]) for f in HELPERS if f in stack]
    if helpers:
        parts.append(max(helpers, key=lambda fh: fh[1]))
    return sum(b for _, b in parts), " + ".join(f"{f} {b}" for f, b in parts)


def _share(symbols: Mapping[str, tuple[str, int]], prefix: str) -> tuple[int, int]:
    code = sum(n for s, (t, n) in symbols.items() if s.startswith(prefix + "_") and t in "Tt")
    data = sum(n for s, (t, n) in symbols.items() if s.startswith(prefix + "_") and t in "Rr")
    return code, data


def absent_report(tools: Sequence[str]) -> str:
    return ("Not measured: " + ", ".join(tools) + " not found on PATH when `make bench` ran. "
            "Install `gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm` "
            "(`.ci/system-packages --install`) and re-run `make bench`.\n")


def report(files: Mapping[str, str], manifest: Mapping[str, Any]) -> str:
    """Body of REPORT.md for the rendered ``files`` (relative path -> text)."""

    missing = [t for t in ("arm-none-eabi-gcc", "arm-none-eabi-nm", "qemu-system-arm")
               if shutil.which(t) is None]
    if missing:
        return absent_report(missing)
    specs = list(manifest["controllers"].values())
    with tempfile.TemporaryDirectory(prefix="sbtwr-report-") as td:
        work = Path(td)
        _write_work(work, files, manifest)
        with ThreadPoolExecutor(max_workers=2) as pool:
            objs = {(r, o): pool.submit(_measure_object, work, r, o) for r in REALS for o in OPTS}
            targets = {r: pool.submit(_measure_target, work, r) for r in REALS}
            objs_done = {k: f.result() for k, f in objs.items()}
            targets_done = {k: f.result() for k, f in targets.items()}
    return _markdown(specs, objs_done, targets_done, _estimators(files, manifest))


def instruction_counts(files: Mapping[str, str], manifest: Mapping[str, Any]
                       ) -> dict[str, dict[str, int]]:
    """{real: {prefix: instructions per step}} on the Cortex-M4F (-O2), as REPORT.md has them;
    for the benchmarks, which also need them for controllers REPORT.md does not cover."""
    prefixes = [c["prefix"] for c in manifest["controllers"].values()]
    prefixes += [e["prefix"] for e in _estimators(files, manifest)]
    with tempfile.TemporaryDirectory(prefix="sbtwr-counts-") as td:
        work = Path(td)
        _write_work(work, files, manifest)
        with ThreadPoolExecutor(max_workers=2) as pool:
            runs = {r: pool.submit(_measure_target, work, r) for r in REALS}
            return {r: dict(zip(prefixes, f.result()["counts"], strict=True))
                    for r, f in runs.items()}


def _estimators(files: Mapping[str, str], manifest: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The estimators to measure: those of the manifest, if the files hold their C."""
    if "sbtwr_estimator.c" not in files:
        return []
    return list(manifest.get("estimators", {}).values())


def _write_work(work: Path, files: Mapping[str, str], manifest: Mapping[str, Any]) -> None:
    """The C sources and the rendered benchmark main into ``work``."""
    lit = signed_literal
    ests = _estimators(files, manifest)
    env = c_render.environment()
    bench = c_render.render(env, "target/bench_main.c.j2",
                            controllers=_bench_specs(manifest),
                            estimators=[{"prefix": e["prefix"]} for e in ests],
                            bench_x=[lit(v) for v in BENCH_X],
                            bench_ref=[lit(v) for v in BENCH_REF],
                            bench_u=[lit(v) for v in BENCH_U],
                            bench_gyro=[lit(v) for v in BENCH_GYRO],
                            bench_accel=[lit(v) for v in BENCH_ACCEL],
                            bench_dphi=[lit(v) for v in BENCH_DPHI])
    names = ["sbtwr_common.h", "sbtwr_controller.h", "sbtwr_controller.c"]
    if ests:
        names += ["sbtwr_estimator.h", "sbtwr_estimator.c"]
    for name in names:
        (work / name).write_text(files[name])
    (work / "bench_main.c").write_text(bench)


#: The states of the cost distribution: how many, and the largest |theta|, |theta_r| (rad).
N_STATES = 10_000
HEADING_MAX = 1.0e4


def random_states(n: int = N_STATES, seed: int = 20261215) -> np.ndarray:
    """(n, 14) rows [x (7), reference (7)]: the operating envelope of the C tests' random
    inputs (positions within 3 m, tilt within 0.6 rad, rates, a reference near the robot),
    with the heading theta uniform in +-HEADING_MAX and theta_r within 1 rad of it, so the
    distribution covers every branch of the trigonometry's argument reduction."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(-HEADING_MAX, HEADING_MAX, n)
    x = np.column_stack([
        rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), th,
        rng.uniform(-0.6, 0.6, n), rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n),
        rng.uniform(-1.5, 1.5, n)])
    ref = np.column_stack([
        x[:, 0] + rng.uniform(-1, 1, n), x[:, 1] + rng.uniform(-1, 1, n),
        th + rng.uniform(-1, 1, n), rng.uniform(-1, 1.5, n), rng.uniform(-1, 1, n),
        rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)])
    return np.hstack([x, ref])


def measure_distribution(work: Path, spec: dict[str, Any], real: str, states: np.ndarray,
                          defines: Mapping[str, str | None] | None = None,
                          theta: np.ndarray | None = None) -> dict[str, Any]:
    """One controller's counts over ``states``; ``defines`` added to the precision's,
    ``theta`` (the controller's) set after init instead of theta0."""
    env = c_render.environment()

    def lit(v: float) -> str:
        return signed_literal(float(np.float32(v)) if real == "float" else float(v))

    tag = "-".join([spec["prefix"], real, "diag" if spec["pass_diag"] else "nodiag",
                    *sorted(defines or {}), "theta" if theta is not None else "theta0"])
    src = work / f"states-{tag}.c"
    src.write_text(c_render.render(env, "target/bench_states.c.j2", c=spec, states=[
        [lit(v) for v in row] for row in states],
        theta=None if theta is None else [lit(v) for v in theta]))
    elf = qemu.build_elf([src, work / "sbtwr_controller.c"],
                         work / f"states-{tag}.elf", include_dirs=[work],
                         defines={**_defines(real), **(defines or {})}, opt="-O2")
    counts = np.array(icount.instruction_intervals(elf, "bench_begin", "bench_end",
                                                 timeout=1800))
    run = qemu.run_elf(elf, timeout=600)
    m = re.search(r"ok=(\d+) n=(\d+)", run.stdout)
    if run.returncode != 0 or m is None:
        raise RuntimeError(f"state benchmark failed ({run.returncode}): {run.stdout}")
    return {"typical": int(np.median(counts)), "worst": int(counts.max()),
            "best": int(counts.min()), "p99": int(np.quantile(counts, 0.99)),
            "ok": int(m.group(1)), "n": int(m.group(2))}


def cost_distribution(files: Mapping[str, str], manifest: Mapping[str, Any], *,
                      reals: Sequence[str] = ("float",), n: int = N_STATES,
                      diag: bool = True) -> dict[str, dict[str, dict[str, Any]]]:
    """{real: {prefix: {typical (median), worst, best, p99, ok, n}}}: instructions per step on
    the Cortex-M4F (-O2) over ``random_states(n)``, each step counted exactly; ``diag``: steps
    that ask for the diagnostics (else diag_out is NULL)."""
    states = random_states(n)
    specs = [{**s, "pass_diag": diag} for s in _bench_specs(manifest)]
    with tempfile.TemporaryDirectory(prefix="sbtwr-states-") as td:
        work = Path(td)
        for name in ("sbtwr_common.h", "sbtwr_controller.h", "sbtwr_controller.c"):
            (work / name).write_text(files[name])
        with ThreadPoolExecutor(max_workers=2) as pool:
            jobs = {(r, s["prefix"]): pool.submit(measure_distribution, work, s, r, states)
                    for r in reals for s in specs}
            out: dict[str, dict[str, dict[str, Any]]] = {r: {} for r in reals}
            for (r, prefix), job in jobs.items():
                out[r][prefix] = job.result()
    return out


def _bench_specs(manifest: Mapping[str, Any]) -> list[dict[str, Any]]:
    return [{"prefix": c["prefix"], "upper": c["prefix"].upper(), "has_diag": c["n_diag"] > 0}
            for c in manifest["controllers"].values()]


def _markdown(specs: list[dict[str, Any]], objs: Mapping[tuple[str, str], dict[str, Any]],
              targets: Mapping[str, dict[str, Any]], ests: Sequence[Mapping[str, Any]] = ()
              ) -> str:
    tools = [_first_line(["arm-none-eabi-gcc", "--version"]),
             _first_line(["arm-none-eabi-nm", "--version"]),
             _first_line(["qemu-system-arm", "--version"])]
    flags = " ".join(qemu.CFLAGS_M4)
    out = [
        "Measured by `make bench` (`bench/embedded.py`): `sbtwr_controller.c` "
        f"cross-compiled with `{flags}` and run on `qemu-system-arm -M mps2-an386` "
        "(`runtime/target/qemu.py`; newlib + libm, semihosting). Deterministic for a given "
        "toolchain:",
        "",
        *[f"* {t}" for t in tools],
        "",
        "### Instructions per step",
        "",
        "One `step` after `init` with Table I and the default gains, at x = "
        f"{list(BENCH_X)}, reference = {list(BENCH_REF)} (status SBTWR_OK), -O2. Counted "
        "exactly by a QEMU TCG plugin between two marker calls (included: 2 instructions of "
        "marker overhead and the call's argument set-up). The M4's FPU is single precision: "
        "in the double build every operation is a libgcc soft-float call.",
        "",
        "| controller | ops after CSE | float: instructions | double: instructions | "
        "double / float |",
        "|---|---|---|---|---|",
    ]
    for k, c in enumerate(specs):
        f, d = targets["float"]["counts"][k], targets["double"]["counts"][k]
        out.append(f"| `{c['prefix']}` | {c['ops']} | {f} | {d} | {d / f:.1f} |")
    for k, e in enumerate(ests, start=len(specs)):
        f, d = targets["float"]["counts"][k], targets["double"]["counts"][k]
        st_f = targets["float"]["lines"].get(e["prefix"], "").split("stack=")[-1]
        out.append(f"| `{e['prefix']}` (estimator; stack {st_f} B in float) | {e['ops']} | "
                   f"{f} | {d} | {d / f:.1f} |")
    out += [
        "",
        "### Code size of sbtwr_controller.o (bytes)",
        "",
        "Berkeley sizes of the whole object (every controller; .text includes read-only data), "
        "then each controller's share: its functions (code) and its constant tables (default "
        "gains, theta0). Helpers shared by all controllers are in the totals only.",
        "",
        "| build | .text | .data | .bss | " + " | ".join(
            f"`{c['prefix']}` code / const" for c in specs) + " |",
        "|---|---|---|---|" + "---|" * len(specs),
    ]
    for real in REALS:
        for opt in OPTS:
            o = objs[(real, opt)]
            sec = o["sections"]
            shares = [_share(o["symbols"], c["prefix"]) for c in specs]
            out.append(f"| {real} {opt} | {sec['text']} | {sec['data']} | {sec['bss']} | "
                       + " | ".join(f"{a} / {b}" for a, b in shares) + " |")
    out += [
        "",
        ".data and .bss are 0: the library has no mutable static state (the caller owns each "
        "controller's state struct).",
    ]
    return "\n".join(out + _stack_lines(specs, objs, targets)) + "\n"


def _stack_lines(specs: list[dict[str, Any]], objs: Mapping[tuple[str, str], dict[str, Any]],
                 targets: Mapping[str, dict[str, Any]]) -> list[str]:
    """The report's stack section: static bounds along each step's chain and the measured
    high-water marks."""
    out = [
        "",
        "### Stack (bytes)",
        "",
        "Static: GCC's `-fstack-usage` frames along the step's call chain (step, its eval if "
        "not inlined, the largest helper), without libm's frames. Measured: the high-water mark "
        "of one step under QEMU (stack painted before the call; libm included), -O2.",
        "",
        "| controller | build | static bound | chain | measured |",
        "|---|---|---|---|---|",
    ]
    for c in specs:
        for real in REALS:
            for opt in OPTS:
                total, chain = _stack_chain(objs[(real, opt)]["stack"], c["prefix"])
                measured = ""
                if opt == "-O2":
                    line = targets[real]["lines"].get(c["prefix"], "")
                    measured = line.split("stack=")[-1] if "stack=" in line else "?"
                out.append(f"| `{c['prefix']}` | {real} {opt} | {total} | {chain} | "
                           f"{measured} |")
    dyn = sorted({f for o in objs.values() for f in o["non_static"]})
    return [*out, "", "Every frame is static (no VLA, no alloca)." if not dyn else
            "Frames that are not static: " + ", ".join(dyn) + "."]

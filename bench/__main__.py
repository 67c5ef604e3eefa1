"""`python -m bench` (what `make bench` runs): every benchmark in one run, BENCHMARKS.md.

Timings are medians of at least 5 runs after a warm-up, and every ratio is between figures
measured in this same run (the machine is shared and noisy). Instruction counts (callgrind,
QEMU) are exact and repeatable. ``--quick`` skips the slow baselines (the research script and
python-control, about 5 minutes) for a fast look; BENCHMARKS.md then says they were skipped.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

import casadi
import numpy as np
from sbtwr.control import controllers
from sbtwr.estimation.sensors import draw_errors
from sbtwr.host_c.sil import SilLoop
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop, Sensing, SimConfig

from . import (
    active_rules,
    calibration,
    closed_loop,
    derivation,
    embedded,
    float_adaptation,
    identify,
    motor_loop_speed,
    pil,
    pil_rate,
    plain_c,
    rules,
    scaling,
    step_cost,
    throughput,
    waits,
)

ROOT = Path(__file__).resolve().parent.parent
#: The generated C the embedded measurements compile.
C_FILES = ("sbtwr_common.h", "sbtwr_controller.h", "sbtwr_controller.c", "sbtwr_estimator.h",
           "sbtwr_estimator.c")


def _version(cmd: list[str]) -> str:
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, check=False).stdout
        return out.splitlines()[0] if out else "not found"
    except OSError:
        return "not found"


def machine() -> list[str]:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import scipy
    import sympy

    try:
        import control

        pc = control.__version__
    except ImportError:
        pc = "not installed"
    return [
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}",
        f"Python {platform.python_version()}, numpy {np.__version__}, scipy "
        f"{scipy.__version__}, sympy {sympy.__version__}, casadi {casadi.__version__}, "
        f"python-control {pc}",
        f"{_version(['cc', '--version'])}; {_version(['valgrind', '--version'])}; "
        f"{_version(['arm-none-eabi-gcc', '--version'])}; "
        f"{_version(['qemu-system-arm', '--version'])}",
    ]


def _met(ok: bool) -> str:
    return "**met**" if ok else "**not met**"


def closed_loop_section(quick: bool) -> tuple[list[str], dict[str, Any]]:
    sc, ctl, p, ref, g = closed_loop.circle_20s()
    rows = closed_loop.run()
    x_ours = ClosedLoop(ctl, SimConfig()).run(sc.x0, ref, p, p, g).x
    rows[0]["x"] = x_ours
    sil = SilLoop("smc", SimConfig(), real="double")
    from .timing import measure

    t = measure(lambda: sil.run(sc.x0, ref, p, p, g), repeats=9)
    rows.append({"name": "ours, the generated C controller in the loop (runtime.sil.SilLoop, "
                         "double, C plant)",
                 "command": "sbtwr.host_c.sil.SilLoop('smc').run(...)",
                 "wall_s": t.median, "spread": t.spread, "sim_s": 20.0,
                 "x": sil.run(sc.x0, ref, p, p, g).x})
    plain = plain_c.run(sc.x0, p, g, ref)
    rows.append(plain)
    skipped = quick
    if not quick:
        from . import pycontrol, scipy_script

        rows += scipy_script.run(5) + pycontrol.run(5)
    ours = rows[0]["wall_s"]
    lines = ["## 1. Closed-loop simulation: 20 s circle, 1 kHz ZOH controller, RK4 1 ms", "",
             "The bundled `circle` scenario cut to 20 s; Table I plant = controller model; the "
             "sliding-mode controller with the default (paper) gains; torques clipped at 50 N m. "
             "Agreement is the largest |x - x_ours| over the whole trajectory (the plain C "
             "program reports its final state only).", "",
             "| variant | wall [ms] | real-time factor | ratio to ours | max abs(x - x_ours) | "
             "spread |", "|---|---|---|---|---|---|"]
    for r in rows:
        if "x" in r:
            dx = float(np.max(np.abs(np.asarray(r["x"]) - x_ours)))
        else:
            dx = float(np.max(np.abs(r["x_final"] - x_ours[-1])))
        r["dx"] = dx
        lines.append(f"| {r['name']} | {r['wall_s'] * 1e3:.2f} | {r['sim_s'] / r['wall_s']:.0f}x"
                     f" | {r['wall_s'] / ours:.2f} | {dx:.1e} | {r['spread']:.0%} |")
    lines += ["", "Commands:", ""] + [f"* {r['name']}: `{r['command']}`" for r in rows]
    wall, cpu = plain_c.interleaved(lambda: ClosedLoop(ctl, SimConfig()).run(sc.x0, ref, p, p, g),
                                    sc.x0, p, g, ref, alternations=21)
    lines += ["", "Ours against the plain C loop, interleaved (`bench.timing.interleave`: 21 "
              "alternations, ours then plain C then plain C then ours ..., each pair one right "
              "after the other, so a load that comes and goes hits both alike):", "",
              "| clock | ratio (median of the pairs) | 10th-90th percentile of the pairs | "
              "min / min | ours min [ms] | plain C min [ms] |", "|---|---|---|---|---|---|"]
    for clock, pr in (("wall", wall), ("CPU (this process; the C program's)", cpu)):
        lo, hi = pr.ratio_range
        lines.append(f"| {clock} | {pr.ratio:.2f} | {lo:.2f}-{hi:.2f} | "
                     f"{pr.ratio_of_minima:.2f} | {min(pr.a) * 1e3:.2f} | "
                     f"{min(pr.b) * 1e3:.2f} |")
    plain_ratio = cpu.ratio
    lines += ["", f"* ours within 1.2x of the plain C loop (CPU, median of the pairs): "
              f"{_met(plain_ratio <= 1.2)} ({plain_ratio:.2f}; load average "
              f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores while measured)",
              f"* issue #3: a 20 s circle at 1 kHz in under 20 ms once compiled: "
              f"{_met(ours < 0.020)} ({ours * 1e3:.2f} ms wall, median; "
              f"{min(cpu.a) * 1e3:.2f} ms CPU, the least of the interleaved runs)"]
    zoh = [r for r in rows if "ZOH" in r["name"] or "python-control" in r["name"]]
    slow = [r for r in zoh if "solve_ivp" in r["name"] or "python-control" in r["name"]]
    if skipped:
        lines.append("* research-script and python-control baselines: skipped (`--quick`)")
    else:
        fastest = min(r["wall_s"] for r in slow)
        lines.append(f"* at least 100x faster than the solve_ivp and python-control ZOH "
                     f"variants: {_met(fastest / ours >= 100)} (the fastest of them is "
                     f"{fastest / ours:.0f}x slower)")
        same_alg = [r for r in rows[1:] if "ZOH" in r["name"] or "python-control" in r["name"]
                    or "plain C" in r["name"] or "SilLoop" in r["name"]]
        worst = max(same_alg, key=lambda r: r["dx"])
        cont = next(r for r in rows if "continuous" in r["name"])
        lines.append(f"* the ZOH variants agree with ours: largest difference {worst['dx']:.1e} "
                     f"({worst['name']}), target 1e-9: {_met(worst['dx'] <= 1e-9)}. The "
                     f"continuous-control solve_ivp run is {cont['dx']:.1e} away (the 1 kHz "
                     "sampling, not the tolerance: see bench/README.md)")
    return lines, {"ours": ours, "plain": plain["wall_s"]}


def measured_loop_section() -> list[str]:
    """Issue #10: the closed loop with the estimator against a plain C loop of the same work."""
    from .timing import measure

    sc = scenarios.load("circle_sensors").with_changes(duration=20.0)
    ctl = controllers.load("smc")
    g = ctl.gains(dict(sc.gains))
    p = sc.plant.vector()
    ref = sc.reference_samples()
    loop = ClosedLoop(ctl, sc.sim, Sensing(sc.sensors, sc.estimator))
    # the plain C program is given the run's sensor errors; so is ours (the same work)
    errs = draw_errors(sc.sensors, ref.shape[0] - 1, sc.sim.dt)
    t_draw = measure(lambda: draw_errors(sc.sensors, ref.shape[0] - 1, sc.sim.dt), repeats=9)
    t = measure(lambda: loop.run(sc.x0, ref, p, p, g, errors=errs), repeats=9)
    ours = loop.run(sc.x0, ref, p, p, g, errors=errs)
    sil = SilLoop("smc", sc.sim, real="double", sensing=Sensing(sc.sensors, sc.estimator))
    ts = measure(lambda: sil.run(sc.x0, ref, p, p, g, errors=errs), repeats=9)
    plain = plain_c.run_measured(sc, ctl, g)
    dx = float(np.max(np.abs(plain["x_final"] - ours.x[-1])))
    ratio = t.median / plain["wall_s"]
    rows = [("ours: compiled measured loop (CasADi C step: sensors + EKF + controller + RK4)",
             t.median, t.spread, 0.0),
            ("ours, the generated C estimator and controller in the loop (SilLoop, double)",
             ts.median, ts.spread, float(np.max(np.abs(sil.run(sc.x0, ref, p, p, g).x[-1]
                                                       - ours.x[-1])))),
            (plain["name"], plain["wall_s"], plain["spread"], dx)]
    lines = ["## 1b. Closed loop on the estimate: 20 s circle with the default sensors and the "
             "EKF", "",
             "The bundled `circle_sensors` scenario cut to 20 s: the sensor models, their "
             "errors (seed 1), the EKF, the sliding-mode controller, the 1 ms delay, RK4 with "
             "the wheel angles. The plain C program runs the same generated C (sensors, EKF, "
             "controller, plant; double) in `runtime/host_c/csrc/sil_loop.c` (its measured "
             "stages).", "",
             "| variant | wall [ms] | real-time factor | ratio to plain C | abs(x_final - "
             "x_final ours) | spread |", "|---|---|---|---|---|---|"]
    for name, wall, spread, d in rows:
        lines.append(f"| {name} | {wall * 1e3:.2f} | {20.0 / wall:.0f}x | "
                     f"{wall / plain['wall_s']:.2f} | {d:.1e} | {spread:.0%} |")
    lines += ["", f"* issue #10: the closed loop with the estimator within 1.5x of a plain C "
                  f"loop of the same work: {_met(ratio <= 1.5)} (ours / plain C = {ratio:.2f})",
              f"* both are given the run's sensor errors (drawing them, "
              f"`runtime.sensing.draw_errors`, takes {t_draw.median * 1e3:.2f} ms more when "
              "`run` draws them itself)",
              f"* command of the plain C loop: `{plain['command']}`"]
    return lines


def step_cost_section() -> list[str]:
    host = step_cost.run()
    from sbtwr.host_c import controllers as cctl

    d = cctl.c_dir()
    files = {n: (d / n).read_text() for n in C_FILES}
    manifest = cctl.manifest(d)
    m4 = embedded.instruction_counts(files, manifest)
    dist = embedded.cost_distribution(files, manifest)["float"]
    # The firmware call: diag_out NULL (a controller with a lean evaluation skips the work only
    # the diagnostics need; CConfig.lean_max_ops).
    bare = embedded.cost_distribution(files, manifest, diag=False)["float"]
    lines = ["## 2. Controller step cost (instructions per step)", "", step_cost.__doc__ or "",
             "| controller | ops after CSE (lower bound) | ours x86-64 double | ours x86-64 "
             "float | CasADi Function.generate x86-64 double | ours / CasADi | M4 float | "
             "M4 double |", "|---|---|---|---|---|---|---|---|"]
    ok_casadi = True
    targets = {"smc": 600, "fbfn": 4000}  # issue #21 (the firmware call: diag_out NULL)
    m4_ok = []
    for r in host:
        prefix = manifest["controllers"][r["controller"]]["prefix"]
        f, dd = m4["float"][prefix], m4["double"][prefix]
        ratio = r["ours_double"] / r["casadi_generate_double"]
        ok_casadi &= ratio <= 1.0
        # the SMC's target is the firmware call's (diag_out NULL); the FBFN's is both's
        m4_ok.append((r["controller"], dist[prefix],
                      None if r["controller"] == "smc" else targets[r["controller"]]))
        m4_ok.append((r["controller"] + " (diag_out NULL)", bare[prefix],
                      targets[r["controller"]]))
        lines.append(f"| {r['controller']} | {r['ops_after_cse']} | {r['ours_double']} | "
                     f"{r['ours_float']} | {r['casadi_generate_double']} | {ratio:.2f} | {f} | "
                     f"{dd} |")
    lines += ["", f"Cortex-M4F, float, -O2, over {embedded.N_STATES:,} random states "
              f"(`bench.embedded.random_states`: the operating envelope, |theta| up to "
              f"{embedded.HEADING_MAX:g} rad), each step counted:", "",
              "| controller | typical (median) | p99 | worst | best | worst / typical | "
              "steps OK |", "|---|---|---|---|---|---|---|"]
    for name, d, _ in m4_ok:
        lines.append(f"| {name} | {d['typical']:,} | {d['p99']:,} | {d['worst']:,} | "
                     f"{d['best']:,} | {d['worst'] / d['typical']:.2f} | {d['ok']:,} / "
                     f"{d['n']:,} |")
    lines += ["", f"* ours at most CasADi's: {_met(ok_casadi)}"]
    for name, d, target in m4_ok:
        if target is None:
            continue
        lines.append(f"* {name} at most {target:,} instructions per step on the M4 in float "
                     f"(typical): {_met(d['typical'] <= target)} ({d['typical']:,}); worst "
                     f"within 1.05x of typical: {_met(d['worst'] <= 1.05 * d['typical'])} "
                     f"({d['worst'] / d['typical']:.2f})")
    lines += ["", "The step's values of params and gains alone are computed by init and "
              "set_params (`derive/codegen/c/prepare.py`), not by the step.", ""]
    lines += active_rules.section(bare[manifest["controllers"]["fbfn"]["prefix"]]["typical"])
    lines += ["", "Estimators (issue #10): one step with every sample delivered "
              "(`bench.embedded`, M4 -O2).", "",
              "| estimator | ops after CSE | M4 float | M4 double |", "|---|---|---|---|"]
    for name, spec in manifest.get("estimators", {}).items():
        f, dd = m4["float"][spec["prefix"]], m4["double"][spec["prefix"]]
        lines.append(f"| {name} | {spec['ops']} | {f} | {dd} |")
    if "ekf" in manifest.get("estimators", {}):
        f = m4["float"][manifest["estimators"]["ekf"]["prefix"]]
        lines += ["", f"* issue #10: the EKF step at most 4,000 instructions on the M4 in "
                      f"float: {_met(f <= 4000)} ({f:,})"]
    lines += ["", "Commands: `bench/step_cost.py` (callgrind `--toggle-collect=bench_region` "
              "over 1000 calls after a warm-up call), `bench.embedded."
              "instruction_counts` (QEMU mps2-an386, TCG plugin, -O2)."]
    return lines


def derivation_section() -> list[str]:
    d = derivation.run(3)
    med = d["median_s"]
    lines = ["## 4. Derivation (`make derive`)", "",
             "| stage | wall [s] |", "|---|---|"]
    lines += [f"| {k} | {v:.2f} |" for k, v in med.items()]
    lines += ["", f"* under 60 s in total: {_met(med['total'] < 60)} ({med['total']:.1f} s; "
              f"median of {d['repeats']} runs of `{d['command']}`). Nothing in it compiles "
              "or runs C (the embedded figures are section 6)."]
    return lines


def scaling_section() -> list[str]:
    r_rows = rules.run()
    cl_rows = scaling.rule_scaling()
    d_rows = scaling.duration_scaling()
    slope_m4, r2_m4 = scaling.linear_fit(r_rows, "rules", "m4_float_instructions")
    slope_t, r2_t = scaling.linear_fit(d_rows, "steps", "wall_s")
    lines = ["## 5. Scaling", "", "### FBFN controller cost against its number of rules", "",
             "| rules per network | adapted parameters | ops after CSE | x86-64 float "
             "instructions | M4 float instructions | M4 double instructions | closed loop "
             "(CasADi), us per step |", "|---|---|---|---|---|---|---|"]
    by_n = {r["rules"]: r for r in cl_rows}
    for r in r_rows:
        lines.append(f"| {r['rules']} | {r['n_theta']} | {r['ops_after_cse']} | "
                     f"{r['host_float_instructions']} | {r['m4_float_instructions']} | "
                     f"{r['m4_double_instructions']} | {by_n[r['rules']]['us_per_step']:.2f} |")
    lines += ["", f"Linear: {slope_m4:.0f} M4 instructions per rule (R^2 = {r2_m4:.4f}).", "",
              "### Simulation cost against duration (compiled circle loop)", "",
              "| simulated [s] | steps | wall [ms] | us per step | Python-side peak "
              "allocation per step [B] |", "|---|---|---|---|---|"]
    for r in d_rows:
        lines.append(f"| {r['duration_s']:g} | {r['steps']} | {r['wall_s'] * 1e3:.2f} | "
                     f"{r['us_per_step']:.3f} | {r['peak_alloc_bytes_per_step']:.0f} |")
    lines += ["", f"Linear in the number of steps: {slope_t * 1e6:.3f} us per step "
              f"(R^2 = {r2_t:.4f}). The C loop allocates its work arrays once per run; the "
              "Python side allocates only the result arrays, a constant number of bytes per "
              "step (the column above)."]
    return lines


def embedded_section() -> list[str]:
    """Code size, stack and instructions per step on the Cortex-M4F (QEMU)."""
    from sbtwr.host_c import controllers as cctl

    d = cctl.c_dir()
    files = {n: (d / n).read_text() for n in C_FILES}
    return ["## 6. Embedded: the generated controllers on a Cortex-M4F", "",
            embedded.report(files, cctl.manifest(d)).rstrip("\n")]


def sections(quick: bool) -> dict[str, Any]:
    """The sections of BENCHMARKS.md in order: name -> function returning its lines."""
    return {"closed-loop": lambda: closed_loop_section(quick)[0],
            "measured-loop": measured_loop_section, "motor-loop": motor_loop_speed.section,
            "step-cost": step_cost_section, "montecarlo": throughput.section,
            "derivation": derivation_section, "scaling": scaling_section,
            "embedded": embedded_section, "float-adaptation": float_adaptation.section,
            "identify": identify.section, "pil": pil.section, "pil-rate": pil_rate.section,
            "calibration": calibration.section, "waits": waits.section}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="skip the slow baselines")
    ap.add_argument("--out", type=Path, default=None,
                    help="default: BENCHMARKS.md (every section), none (--only)")
    ap.add_argument("--only", choices=list(sections(False)), action="append",
                    help="run only this section (repeatable); printed, written only to --out")
    args = ap.parse_args(argv)
    out = args.out or (None if args.only else ROOT / "BENCHMARKS.md")
    t0 = time.perf_counter()
    controllers.load("smc")
    scenarios.load("circle")
    parts = []
    for name, fn in sections(args.quick).items():
        if args.only and name not in args.only:
            continue
        part = fn()
        print("\n".join(part), flush=True)
        parts.append(part)
    if out is None:
        return 0
    head = ["# Benchmarks", "", "Written by `make bench` (`python -m bench"
            + (" --quick" if args.quick else "") + "`): every figure below was measured in "
            "one run on this machine; timings are medians of at least 5 runs after a warm-up, "
            "ratios are between figures of the same run, instruction counts are exact.", "",
            "Machine:", "", *[f"* {m}" for m in machine()], ""]
    tail = ["", f"Total benchmark time: {time.perf_counter() - t0:.0f} s."]
    text = "\n".join(head + [line for part in parts for line in [*part, ""]] + tail) + "\n"
    out.write_text(text)
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

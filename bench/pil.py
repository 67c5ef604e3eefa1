"""Processor-in-the-loop: the firmware on the emulated Cortex-M4F in the closed loop.
``python -m bench.pil [--duration S]`` (about 5 minutes at full length).

* the rate (control periods per host second, QEMU's start included) and the per-stage
  instructions (mean, worst) of the hobby figure-eight with sensors, EKF and output stage,
  40 s, for SMC and FBFN; the target is the whole period within 20 % of a 168 MHz M4F at one
  cycle per instruction (33,600 instructions);
* the exchange alone, semihosting FIFOs against a polled UART (``bench.pil_transport``);
* bit-identical PIL and SIL (the same firmware C compiled for the host, same flags)
  trajectories on every bundled scenario with sensors;
* the C library functions the generated C calls, newlib against glibc (``bench.pil_libm``);
* one run per fault kind (the hobby figure-eight, 5 s, the fault at 2 s): what the firmware
  did, the tilt-estimate error, the recovery and the position error.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
from sbtwr.run import Variant, run_scenario
from sbtwr.scenario import scenarios
from sbtwr.target import pil_profile, pil_report

from . import pil_libm, pil_transport

HOBBY = "hobby_figure8_sensors"
BUDGET = 33_600  # 20 % of 168 MHz at CPI 1, per 1 ms period
FAULTS: tuple[dict[str, Any], ...] = (
    {"kind": "imu_spike", "t": 2.0, "duration": 0.005, "gyro": [0.0, 30.0, 0.0]},
    {"kind": "imu_stuck", "t": 2.0, "duration": 0.05},
    {"kind": "imu_missing", "t": 2.0, "duration": 0.1},
    {"kind": "encoder_stuck", "t": 2.0, "duration": 0.1, "wheel": "right"},
    {"kind": "reset", "t": 2.0, "duration": 0.02},
    {"kind": "overrun", "t": 2.0, "duration": 0.01, "factor": 1.5},
)


def _load(name: str, duration: float | None, **changes: Any) -> scenarios.Scenario:
    ch = dict(changes)
    if duration is not None:
        ch["duration"] = duration
    return scenarios.load(scenarios.resolve(name, None, "--scenario"), ch)


def sensor_scenarios() -> list[str]:
    """Every bundled scenario with [sensors]."""
    return [n for n in sorted(scenarios.available())
            if scenarios.load(scenarios.resolve(n, None, "x")).sensors is not None]


def budget_rows(duration: float | None) -> list[str]:
    rows = []
    for ctl in ("smc", "fbfn"):
        res = run_scenario(_load(HOBBY, duration), Variant(controller=ctl), backend="pil")
        data = pil_report.summary(res)
        st = data["profile"]["stages"]
        rows.append(f"| {ctl} | {data['periods']:,} | {data['periods_per_s']:,.0f} | "
                    + " | ".join(f"{st[s]['mean']:,.0f} / {st[s]['worst']:,}"
                                 for s in pil_profile.STAGES)
                    + f" | {100 * st['period']['utilisation_worst']:.2f} % | "
                    f"{'met' if st['period']['worst'] <= BUDGET else 'missed'} | "
                    f"{data['profile']['stack_high_water_bytes']:,} | "
                    f"{data['profile']['image']['flash']:,} / {data['profile']['image']['ram']:,} |"
                    f" {res.sim.status} |")
    return rows


def equivalence_rows(duration: float | None) -> list[str]:
    rows = []
    for name in sensor_scenarios():
        sc = _load(name, duration)
        sil, pil = run_scenario(sc, backend="sil"), run_scenario(sc, backend="pil")
        same = all(np.array_equal(getattr(sil.sim, a), getattr(pil.sim, a))
                   for a in ("x", "u", "xhat", "diag")) and (
            sil.sim.motor is None or np.array_equal(sil.sim.motor, pil.sim.motor))
        diff = float(np.abs(sil.sim.x - pil.sim.x).max()) if sil.sim.x.shape == \
            pil.sim.x.shape else float("nan")
        rows.append(f"| {name} | {sc.sim.output} | {pil.sim.x.shape[0] - 1:,} | "
                    f"{'bit for bit' if same else 'DIFFER'} | {diff:.3g} | {pil.sim.status} |")
    return rows


def fault_rows(duration: float) -> list[str]:
    rows = []
    for f in FAULTS:
        res = run_scenario(_load(HOBBY, duration, faults=[f]), backend="pil")
        (row,) = pil_report.fault_table(res)
        ev = ", ".join(f"{k} x{v}" for k, v in row["firmware_events"].items()) or "nothing"
        rows.append(f"| {f['kind']} | {f['duration']:g} | {ev} | "
                    f"{row.get('tilt_error_max_rad', float('nan')):.3f} | "
                    f"{row.get('recovery_s', float('nan')):.3f} | "
                    f"{row.get('position_error_max_m', float('nan')):.3f} | {res.sim.status} |")
    return rows


def section(duration: float | None = None, fault_duration: float = 5.0) -> list[str]:
    """BENCHMARKS.md's PIL section; ``duration`` shortens every run (None: the scenarios')."""
    lines = ["## PIL: the firmware on the emulated Cortex-M4F in the closed loop", "",
             "`sbtwr pil`: the firmware (estimator, controller, output stage; float, -O2, the "
             "make fragment) on qemu-system-arm -M mps2-an386 -icount, 1 kHz SysTick, the host "
             "playing plant, motors and sensors over semihosting FIFOs (one period ahead: "
             "the 1 ms sensor delay allows it; bit for bit the lockstep run). "
             "Instructions per stage: mean / worst over the run (exact); utilisation at 168 MHz "
             "at one cycle per instruction (a lower bound). The periods/s depend on the "
             "machine's load: the PIL-rate section gives them with the load average and "
             "reference programs.", "",
             "| controller | periods | periods/s | estimator | controller | output | period | "
             "worst at 168 MHz | <= 33,600 | stack [B] | flash / RAM [B] | status |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---|",
             *budget_rows(duration), "",
             *pil_transport.section(), "",
             "PIL against SIL (the same firmware C built for the host with the same flags):", "",
             "| scenario | output | periods | trajectories | max abs x difference | status |",
             "|---|---|---:|---|---:|---|", *equivalence_rows(duration), "",
             *pil_libm.section(), "",
             f"One fault per run (hobby_figure8_sensors, {fault_duration:g} s, the fault at "
             "2 s; effects followed for 1 s after it ends):", "",
             "| fault | duration [s] | firmware | tilt error max [rad] | recovery [s] | "
             "position error max [m] | status |", "|---|---:|---|---:|---:|---:|---|",
             *fault_rows(fault_duration)]
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.pil", description=__doc__)
    ap.add_argument("--duration", type=float, default=None,
                    help="shorten every run to this many seconds")
    args = ap.parse_args()
    print("\n".join(section(args.duration)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

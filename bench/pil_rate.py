"""The PIL rate: control periods per host second of ``sbtwr pil`` (the firmware on QEMU, the
host's plant, motors and sensors in the closed loop), with what the machine was doing at the
time. ``python -m bench.pil_rate [--duration S]`` (about 2 minutes at 40 s).

The target is real time at 1 kHz: at least 1,000 periods per second, so a 40 s scenario ends
within 40 s. The machine is shared (other agents' jobs on the same 2 cores), so each row
comes with the load average before and after it, and the same run measures two fixed
reference programs before the PIL runs and after them: the semihosting echo (2,000 round
trips of 128 B between the host and QEMU, ``bench.pil_transport``: the exchange alone) and a
fixed pure-Python loop (the host's CPU share). A rate far below the usual with the references
also down says the machine was busy, not that the loop got slower.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from typing import Any

from sbtwr.run import Variant, run_scenario
from sbtwr.scenario import scenarios
from sbtwr.target import pil_report

from . import pil_transport

HOBBY = "hobby_figure8_sensors"
DURATION = 40.0
TARGET = 1_000  # periods per second: real time at 1 kHz
CONTROLLERS = ("smc", "fbfn")


def cpu_reference(n: int = 2_000_000) -> float:
    """Iterations per second of a fixed pure-Python loop (the host's CPU share now)."""
    t0 = time.perf_counter()
    acc = 0
    for i in range(n):
        acc += i & 7
    return n / (time.perf_counter() - t0) if acc >= 0 else 0.0


def references() -> dict[str, float]:
    """The two reference programs' rates and the load average (1 min)."""
    echo = pil_transport.measure("semihosting")["round_trips_per_s"]
    return {"load": os.getloadavg()[0], "echo": echo, "cpu": cpu_reference()}


def rate(controller: str, duration: float) -> dict[str, Any]:
    """One PIL run of the hobby figure-eight: periods, the firmware loop's wall time (QEMU's
    start included, the build not) and the rate, the whole call's wall time, the loads."""
    sc = scenarios.load(scenarios.resolve(HOBBY, None, "--scenario"), {"duration": duration})
    run_scenario(scenarios.load(scenarios.resolve(HOBBY, None, "--scenario"),
                                {"duration": 0.01}), Variant(controller=controller),
                 backend="pil")  # the firmware and the plant built (cached) first
    load0 = os.getloadavg()[0]
    cpu0 = [resource.getrusage(w) for w in (resource.RUSAGE_CHILDREN, resource.RUSAGE_SELF)]
    t0 = time.perf_counter()
    res = run_scenario(sc, Variant(controller=controller), backend="pil")
    total = time.perf_counter() - t0
    cpu1 = [resource.getrusage(w) for w in (resource.RUSAGE_CHILDREN, resource.RUSAGE_SELF)]
    data = pil_report.summary(res)
    # CPU seconds (user + system) per period: QEMU (the child) and this process (the host's
    # plant and sensors, the exchange, the result): figures the machine's load moves little
    qemu_s, host_s = ((b.ru_utime + b.ru_stime - a.ru_utime - a.ru_stime) / data["periods"]
                      for a, b in zip(cpu0, cpu1, strict=True))
    return {"controller": controller, "periods": data["periods"], "wall_s": data["wall_s"],
            "rate": data["periods_per_s"], "total_s": total, "load0": load0,
            "load1": os.getloadavg()[0], "status": res.sim.status,
            "qemu_cpu_us": 1e6 * qemu_s, "host_cpu_us": 1e6 * host_s}


def section(duration: float = DURATION) -> list[str]:
    """BENCHMARKS.md's PIL-rate section."""
    before = references()
    rows = [rate(c, duration) for c in CONTROLLERS]
    after = references()
    lines = ["## PIL rate: control periods per host second", "",
             f"`sbtwr pil` on {HOBBY}, {duration:g} s (EKF, output stage; QEMU -icount "
             "shift=0,sleep=off, semihosting FIFOs; the host sends period k + 1's sample "
             "before period k's output returns, the 1 ms sensor delay allowing it). Target: "
             f">= {TARGET:,} periods/s. Rate = periods / the firmware loop's wall time (QEMU's "
             "start included, the cached build not); whole call = `run_scenario` (metrics, "
             "profile). The machine is shared: the load average (1 min) before and after each "
             "run, and two fixed reference programs before and after the runs.", "",
             "CPU per period: user + system time of QEMU and of the host process (plant, "
             "sensors, exchange, the result's assembly) over the whole call, per period.", "",
             "| controller | periods | wall [s] | periods/s | target | whole call [s] | "
             "CPU per period, QEMU / host [us] | load before / after | status |",
             "|---|---:|---:|---:|---|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r['controller']} | {r['periods']:,} | {r['wall_s']:.1f} | "
                     f"{r['rate']:,.0f} | {'met' if r['rate'] >= TARGET else 'missed'} | "
                     f"{r['total_s']:.1f} | {r['qemu_cpu_us']:.0f} / {r['host_cpu_us']:.0f} | "
                     f"{r['load0']:.1f} / {r['load1']:.1f} | "
                     f"{r['status']} |")
    lines += ["", "| reference program | before | after |", "|---|---:|---:|",
              f"| semihosting echo, round trips/s | {before['echo']:,.0f} | "
              f"{after['echo']:,.0f} |",
              f"| pure-Python loop, M iterations/s | {before['cpu'] / 1e6:.1f} | "
              f"{after['cpu'] / 1e6:.1f} |",
              f"| load average (1 min) | {before['load']:.1f} | {after['load']:.1f} |"]
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.pil_rate", description=__doc__)
    ap.add_argument("--duration", type=float, default=DURATION, help="simulated seconds")
    print("\n".join(section(ap.parse_args().duration)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

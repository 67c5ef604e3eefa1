"""The PIL firmware's execution profile: instructions per period and per stage, from the
instruction-count plugin's marker log (``sbtwr_icount.c`` with ``marks=``), the image's
flash and RAM (``arm-none-eabi-size``) and the stack.

QEMU does not emulate the DWT cycle counter, so the figures are instructions executed (exact,
deterministic); the utilisation at a clock assumes one cycle per instruction (CPI = 1: the
Cortex-M4's single-cycle ALU and FPU operations; loads, branches and divisions take more on
the chip, so the real figure is higher: a lower bound, stated with every table).

Stages (the markers of ``pil/pil_app.c``): ``estimator`` (begin -> est: the delay history,
the encoder increments and the estimator's step), ``controller`` (est -> ctl), ``output``
(ctl -> stage: the wheel rates and the output stage, or the torque clip), ``period`` (begin ->
end: all of the application's work in the period, the logs included; the exchange with the
host is not in it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import qemu
from .pil_protocol import EV_IN_RESET, EV_OVERRUN

STAGES = ("estimator", "controller", "output", "period")
CPI = 1.0
DEFAULT_MHZ = 168.0


@dataclass(frozen=True)
class Profile:
    """Instructions per period (n_run,) of each stage (``STAGES``), the periods they belong
    to, the image's sizes [bytes] and the firmware's stack high-water mark."""

    counts: dict[str, np.ndarray]
    periods: np.ndarray
    overrun: np.ndarray
    sizes: dict[str, int]
    stack_usage: dict[str, int]

    def summary(self, mhz: float = DEFAULT_MHZ, report: dict[str, int] | None = None
                ) -> dict[str, Any]:
        """JSON-ready figures: per stage mean, worst case, the worst period's index, the
        utilisation of the period at ``mhz`` (CPI assumed), the histogram of whole periods."""
        per_period = mhz * 1e6 * 1e-3  # cycles in one 1 ms period
        normal = ~self.overrun
        stages = {}
        for s in STAGES:
            c = self.counts[s][normal] if normal.any() else self.counts[s]
            worst = int(np.argmax(c)) if c.size else 0
            stages[s] = {"mean": float(c.mean()) if c.size else 0.0,
                         "min": int(c.min()) if c.size else 0,
                         "worst": int(c.max()) if c.size else 0,
                         "worst_period": int(self.periods[normal][worst]) if c.size else -1,
                         "utilisation_worst": float(c.max() * CPI / per_period) if c.size
                         else 0.0}
        hist, edges = np.histogram(self.counts["period"][normal], bins=20)
        out = {"mhz": mhz, "cpi": CPI, "periods_profiled": int(self.periods.size),
               "overrun_periods": int(self.overrun.sum()), "stages": stages,
               "histogram": {"edges": edges.tolist(), "counts": hist.tolist()},
               "image": self.sizes, "stack_frames": self.stack_usage}
        if report:
            out["stack_high_water_bytes"] = report.get("stack_bytes")
            out["stack_reserved_bytes"] = report.get("stack_size")
            out["missed_ticks"] = report.get("missed_ticks")
        return out


def image_sizes(elf: Path) -> dict[str, int]:
    """flash = text + data (the initial values), ram = data + bss (the stack's reserve apart)."""
    s = qemu.section_sizes(elf)
    return {"text": s["text"], "data": s["data"], "bss": s["bss"],
            "flash": s["text"] + s["data"], "ram": s["data"] + s["bss"]}


def read(marks_file: Path, events: np.ndarray, fw: Any) -> Profile:
    """Parse the marker log of a run whose firmware reported ``events`` per period."""
    rows = [ln.split() for ln in marks_file.read_text().splitlines() if ln.startswith("m ")]
    marks = np.array([[int(a), int(b)] for _, a, b in rows], dtype=np.int64).reshape(-1, 2)
    ran = np.flatnonzero((events & EV_IN_RESET) == 0)
    n = min(ran.size, marks.shape[0] // 5)
    seq = marks[:n * 5].reshape(n, 5, 2)
    if n and not np.all(seq[:, :, 0] == np.arange(5)):
        raise qemu.QemuError(f"PIL marker log out of order in {marks_file}")
    c = seq[:, :, 1]
    counts = {"estimator": c[:, 1] - c[:, 0], "controller": c[:, 2] - c[:, 1],
              "output": c[:, 3] - c[:, 2], "period": c[:, 4] - c[:, 0]}
    per_fn = qemu.stack_usage(list(fw.su_files))
    return Profile(counts, ran[:n], (events[ran[:n]] & EV_OVERRUN) != 0, image_sizes(fw.elf),
                   {f: int(per_fn[f]) for f in sorted(per_fn, key=per_fn.get, reverse=True)[:8]})


def table(summary: dict[str, Any]) -> str:
    """A Markdown table of the per-stage figures."""
    mhz = summary["mhz"]
    lines = [f"| stage | mean | worst | worst period | worst at {mhz:g} MHz (CPI {CPI:g}) |",
             "|---|---:|---:|---:|---:|"]
    for s, v in summary["stages"].items():
        lines.append(f"| {s} | {v['mean']:,.0f} | {v['worst']:,} | {v['worst_period']} | "
                     f"{100 * v['utilisation_worst']:.2f} % |")
    return "\n".join(lines)

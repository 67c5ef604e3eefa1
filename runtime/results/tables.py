"""Tables of runs (the CLI's output, metrics.md, adaptive.md, summary.md, compare.md): human
headers with units, numbers to 3 significant digits.

The JSON files keep the metrics' own keys in SI units (``sbtwr.results.metrics.METRICS``); a table
column (``Col``) names a key, the header a reader sees, the unit it is shown in and the
factor from the key's unit to it (position errors in mm).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Col:
    """A table column: the row key, its header and unit, the factor from the key's unit, and
    how values are written (``"num"``: 3 significant digits; ``"text"``; ``"percent"``;
    ``"int"``; ``"targets"``: met / missed / fell)."""

    key: str
    header: str
    unit: str = ""
    scale: float = 1.0
    kind: str = "num"
    missing: str = ""  # shown where a row has no value

    @property
    def title(self) -> str:
        return f"{self.header} [{self.unit}]" if self.unit else self.header

    def cell(self, row: Mapping[str, Any]) -> str:
        if self.kind == "targets":
            return targets_cell(row)
        v = row.get(self.key)
        if v is None or v == "":
            return self.missing
        if isinstance(v, bool):
            return "yes" if v else "no"
        if self.kind == "text" or isinstance(v, str):
            return str(v)
        if self.kind == "int":
            return str(int(v))
        if self.kind == "percent":
            return f"{100 * float(v):.1f}"
        return sig(float(v) * self.scale)


def sig(v: float, digits: int = 3) -> str:
    """``v`` to ``digits`` significant digits: fixed point from 0.001 to 99,999, scientific
    outside (0.000150 -> "1.50e-04", 0.0123 -> "0.0123", 23.42 -> "23.4", 1234 -> "1230")."""
    if not math.isfinite(v):
        return str(v)
    if v == 0:
        return "0"
    mag = math.floor(math.log10(abs(v)))
    if -3 <= mag < 5:
        rounded = round(v, digits - 1 - mag)
        mag = math.floor(math.log10(abs(rounded))) if rounded else mag
        decimals = max(0, digits - 1 - mag)
        return f"{rounded:.{decimals}f}"
    return f"{v:.{digits - 1}e}"


#: Columns of the metrics (``sbtwr.results.metrics.METRICS`` and the adaptive drift), by key.
METRIC_COLS: dict[str, Col] = {c.key: c for c in (
    Col("rms_position_error_m", "RMS distance to ref", "mm", 1e3),
    Col("rms_position_error_last10s_m", "RMS distance, last 10 s", "mm", 1e3),
    Col("final_position_error_m", "final distance to ref", "mm", 1e3),
    Col("final_heading_error_rad", "final heading error", "rad"),
    Col("max_abs_alpha_rad", "max abs tilt", "rad"),
    Col("max_abs_torque_nm", "max abs torque", "N m"),
    Col("control_effort_n2m2s", "effort (integral of tau^2)", "N² m² s"),
    Col("weights_max_abs_change", "largest weight change", "N m"),
    Col("peak_current_a", "peak motor current", "A"),
    Col("peak_voltage_v", "peak motor voltage", "V"),
    Col("peak_duty", "peak PWM duty", "%", 1e2),
    Col("saturated_fraction", "time at a motor limit", "%", 1e2),
    Col("electrical_energy_j", "electrical energy", "J"),
    Col("duration_s", "simulated", "s"),
    Col("torque_rms_nm", "RMS torque", "N m"),
    Col("torque_chattering_rms_nm", "torque above 10 Hz (RMS)", "N m"),
    Col("estimation_rms_alpha_rad", "RMS tilt estimation error", "rad"),
    Col("estimation_max_abs_alpha_error_rad", "max abs tilt estimation error", "rad"),
    Col("estimation_rms_position_m", "RMS position estimation error", "mm", 1e3),
    Col("estimation_final_position_m", "final position estimation error (odometry)", "mm",
        1e3),
    Col("estimation_rms_heading_rad", "RMS heading estimation error", "rad"),
    Col("estimation_rms_omega_alpha_rad_s", "RMS pitch-rate estimation error", "rad/s"),
    Col("estimation_rms_v_m_s", "RMS speed estimation error", "m/s"),
    Col("estimation_rms_omega_rad_s", "RMS yaw-rate estimation error", "rad/s"),
)}

SCENARIO = Col("scenario", "scenario", kind="text")
CONTROLLER = Col("controller", "controller", kind="text")
OPTIONS = Col("options", "options", kind="text")
STATUS = Col("status", "status", kind="text")
TARGETS = Col("targets", "targets", kind="targets")
GAIN_SET = Col("gain_set", "gains", kind="text")


def metric(key: str) -> Col:
    """The column of a metric."""
    return METRIC_COLS[key]


#: One run of a scenario (``Result.summary()`` rows).
RUN_COLUMNS: tuple[Col, ...] = (
    SCENARIO, CONTROLLER, OPTIONS, GAIN_SET, STATUS, metric("rms_position_error_m"),
    metric("final_position_error_m"), metric("max_abs_alpha_rad"),
    metric("max_abs_torque_nm"), metric("control_effort_n2m2s"), TARGETS,
)


def targets_cell(row: Mapping[str, Any]) -> str:
    """``met`` / ``missed: a, b`` / ``fell`` / ``-`` (no targets) for a run's row."""
    if not row.get("targets"):
        return "-" if row.get("status") == "completed" else str(row.get("status", ""))
    return str(row.get("verdict", ""))


def table(rows: Sequence[Mapping[str, Any]], cols: Sequence[Col]) -> str:
    """A Markdown table: one row per mapping, a header per column (with its unit); a missing
    value is left empty."""
    head = "| " + " | ".join(c.title for c in cols) + " |"
    sep = "|" + "|".join("---" if c.kind in ("text", "targets") else "--:" for c in cols) + "|"
    body = ["| " + " | ".join(c.cell(r) for c in cols) + " |" for r in rows]
    return "\n".join([head, sep, *body])


#: Terminal tables fit this many columns (the files keep the whole Markdown table).
TERMINAL_WIDTH = 100


def terminal(rows: Sequence[Mapping[str, Any]], cols: Sequence[Col],
             width: int = TERMINAL_WIDTH) -> str:
    """The table for a terminal: columns aligned, and, where it is wider than ``width``,
    split into blocks of columns that fit, each repeating the leading text columns (the
    row's name)."""
    cells = [[c.title for c in cols]] + [[c.cell(r) for c in cols] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(cols))]
    keys = []
    for i, c in enumerate(cols[:2]):
        if c.kind != "text":
            break
        keys.append(i)
    blocks: list[list[int]] = []
    used = sum(widths[i] + 2 for i in keys)
    for i in range(len(cols)):
        if i in keys:
            continue
        if not blocks or (used + widths[i] + 2 > width and len(blocks[-1]) > len(keys)):
            blocks.append(list(keys))
            used = sum(widths[k] + 2 for k in keys)
        blocks[-1].append(i)
        used += widths[i] + 2
    out = []
    for block in blocks or [keys]:
        for r, row in enumerate(cells):
            line = "  ".join(row[i].ljust(widths[i]) if cols[i].kind in ("text", "targets")
                             else row[i].rjust(widths[i]) for i in block)
            out.append(line.rstrip())
            if r == 0:
                out.append("  ".join("-" * widths[i] for i in block))
        out.append("")
    return "\n".join(out).rstrip("\n")

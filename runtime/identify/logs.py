"""The sensor log: a CSV with a header row, one row per control period, SI units.

```
t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z,enc_r,enc_l,voltage_r,voltage_l,current_r,current_l
```

* ``t`` [s], a uniform period (jitter above 1 % of the period on under 1 % of the rows is a
  warning naming them; on more, an error; never resampled);
* ``gyro_*`` [rad/s], ``accel_*`` [m/s^2] (specific force) at the IMU's mount in body axes (x
  forward, y left along the axle, z up the body), sampled at ``t``;
* ``enc_r``, ``enc_l``: cumulative integer counts of each wheel's angle relative to the body,
  sampled at ``t``, positive when the wheel turns forward;
* ``voltage_r``, ``voltage_l`` [V]: the voltage applied from ``t`` to the next row's ``t`` (after
  any clipping); a torque-driven robot logs ``torque_r``, ``torque_l`` [N m] instead;
* ``current_r``, ``current_l`` [A], optional: sampled at ``t`` just after the row's voltage;
* an empty cell is a missing sample (a dropout), never a zero.

``read`` checks the file (one-line ``LogError``: the file, the row or column, the value, what
is allowed) and returns a ``SensorLog``; ``write`` writes one; ``from_result`` turns a measured
simulation into one (what ``sbtwr simulate --sensor-log`` writes).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import InputError, describe
from ..estimation.sensors import draw_errors
from ..sim.result import reading_names
from .simlog import applied_drive, currents_at_rows

IMU_COLUMNS = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")
ENCODER_COLUMNS = ("enc_r", "enc_l")
VOLTAGE_COLUMNS = ("voltage_r", "voltage_l")
TORQUE_COLUMNS = ("torque_r", "torque_l")
CURRENT_COLUMNS = ("current_r", "current_l")
COLUMNS = ("t", *IMU_COLUMNS, *ENCODER_COLUMNS, *VOLTAGE_COLUMNS, *CURRENT_COLUMNS)
#: Jitter of t beyond this fraction of the period marks a row irregular ...
JITTER = 0.01
#: ... and irregular rows on more than this fraction of the rows are an error.
JITTER_ROWS = 0.01
#: A gyro beyond this full scale [rad/s] (2000 deg/s, the largest common range) is degrees.
GYRO_FULL_SCALE = math.radians(2000.0)


class LogError(InputError):
    """A sensor log is unusable; the message names the file, the row or column and the
    value."""


@dataclass(frozen=True)
class SensorLog:
    """A checked log: ``t`` (n,), ``imu`` (n, 6) gyro and accel, ``enc`` (n, 2) counts,
    ``drive`` (n, 2) voltages (``drive_kind`` "voltage") or torques ("torque"), ``current``
    (n, 2) or None; NaN marks a missing sample. ``warnings``: one line each, naming rows."""

    t: np.ndarray
    imu: np.ndarray
    enc: np.ndarray
    drive: np.ndarray
    drive_kind: str
    current: np.ndarray | None
    source: str = "log"
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def n(self) -> int:
        return int(self.t.size)

    @property
    def dt(self) -> float:
        """The period [s] (the median step)."""
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else 0.0

    def rows(self, start: int, stop: int) -> SensorLog:
        """Rows [start, stop) as a log of their own."""
        cut = slice(start, stop)
        return replace(self, t=self.t[cut], imu=self.imu[cut], enc=self.enc[cut],
                       drive=self.drive[cut],
                       current=None if self.current is None else self.current[cut])


def rows_text(rows: Sequence[int], limit: int = 8) -> str:
    """"rows 3, 17, 40 (and 12 more)": data rows as numbered in the file (header = row 1)."""
    shown = ", ".join(str(r + 2) for r in rows[:limit])
    more = f" (and {len(rows) - limit} more)" if len(rows) > limit else ""
    return f"row{'s' if len(rows) > 1 else ''} {shown}{more}"


def _header(path: str, header: list[str]) -> tuple[str, bool]:
    """(drive kind, has currents); LogError naming a missing or unknown column."""
    have = [h.strip() for h in header]
    kind = "torque" if set(TORQUE_COLUMNS) <= set(have) else "voltage"
    drive = TORQUE_COLUMNS if kind == "torque" else VOLTAGE_COLUMNS
    need = ("t", *IMU_COLUMNS, *ENCODER_COLUMNS, *drive)
    allowed = ", ".join(("t", *IMU_COLUMNS, *ENCODER_COLUMNS)) + (
        ", voltage_r, voltage_l (or torque_r, torque_l), [current_r, current_l]")
    for col in need:
        if col not in have:
            raise LogError(describe(path, "column", col, f"is missing; the header must have "
                                    f"{allowed}"))
    known = set(COLUMNS) | set(TORQUE_COLUMNS)
    for col in have:
        if col not in known:
            raise LogError(describe(path, "column", col, f"unknown; columns: {allowed}"))
    if len(set(have)) != len(have):
        dup = next(c for c in have if have.count(c) > 1)
        raise LogError(describe(path, "column", dup, "appears twice"))
    cur = set(CURRENT_COLUMNS) & set(have)
    if cur and cur != set(CURRENT_COLUMNS):
        raise LogError(describe(path, "column", sorted(set(CURRENT_COLUMNS) - cur)[0],
                                "is missing: give both current columns or neither"))
    return kind, bool(cur)


def _number(path: str, row: int, col: str, text: str) -> float:
    text = text.strip()
    if text == "":
        return math.nan
    try:
        v = float(text)
    except ValueError:
        raise LogError(describe(path, f"{rows_text([row])}, column {col}", text,
                                "must be a number (an empty cell is a missing sample)")) from None
    if not math.isfinite(v):
        raise LogError(describe(path, f"{rows_text([row])}, column {col}", text,
                                "must be finite; leave the cell empty for a missing sample"))
    return v


def read(path: str | Path) -> SensorLog:
    """Read and check a log (module docstring); ``LogError`` on an unusable file."""
    where = str(path)
    try:
        with Path(path).open(newline="") as fh:
            table = list(csv.reader(fh))
    except OSError as err:
        raise LogError(f"{where}: cannot be read: {err.strerror}") from None
    except UnicodeDecodeError:
        raise LogError(f"{where}: not a text CSV file") from None
    if not table:
        raise LogError(f"{where}: empty; expected a header row {','.join(COLUMNS)}")
    kind, has_cur = _header(where, table[0])
    head = [h.strip() for h in table[0]]
    body = [r for r in table[1:] if any(c.strip() for c in r)]
    data = np.empty((len(body), len(head)))
    for i, row in enumerate(body):
        if len(row) != len(head):
            raise LogError(describe(where, rows_text([i]), f"{len(row)} cells",
                                    f"must have {len(head)} cells, as the header"))
        for j, col in enumerate(head):
            data[i, j] = _number(where, i, col, row[j])

    def cols(names: Sequence[str]) -> np.ndarray:
        return data[:, [head.index(c) for c in names]]

    drive_cols = TORQUE_COLUMNS if kind == "torque" else VOLTAGE_COLUMNS
    log = SensorLog(t=cols(["t"])[:, 0], imu=cols(IMU_COLUMNS), enc=cols(ENCODER_COLUMNS),
                    drive=cols(drive_cols), drive_kind=kind,
                    current=cols(CURRENT_COLUMNS) if has_cur else None, source=where)
    return check(log)


def check(log: SensorLog) -> SensorLog:
    """The checks that need no robot: time, required cells, units, integer counts. Returns
    the log with the warnings it earned."""
    where, warn = log.source, list(log.warnings)
    if log.n < 2:
        raise LogError(f"{where}: {log.n} data rows; a log needs many periods")
    for name, arr in (("t", log.t[:, None]), ("voltage/torque", log.drive)):
        bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
        if bad.size:
            raise LogError(f"{where}: {rows_text(list(bad))}: column {name} is empty; the time "
                           "and the drive of every row are required")
    dt = np.diff(log.t)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        now, before = float(log.t[back[0] + 1]), float(log.t[back[0]])
        raise LogError(f"{where}: {rows_text(list(back + 1))}: t = {now!r} does not increase "
                       f"(previous row t = {before!r}); t must be strictly increasing")
    period = float(np.median(dt))
    odd = np.flatnonzero(np.abs(dt - period) > JITTER * period) + 1
    if odd.size > JITTER_ROWS * dt.size:
        raise LogError(f"{where}: t is irregular on {odd.size} of {dt.size} steps "
                       f"({rows_text(list(odd))}; period {period:g} s); at most "
                       f"{JITTER_ROWS:.0%} of the steps may deviate by more than {JITTER:.0%}, "
                       "and the log is never resampled")
    if odd.size:
        warn.append(f"t jitters by more than {JITTER:.0%} of the period {period:g} s at "
                    f"{rows_text(list(odd))}")
    gyro = log.imu[:, :3]
    fast = np.flatnonzero(np.nanmax(np.abs(gyro), axis=1) > GYRO_FULL_SCALE)
    if fast.size:
        k = int(fast[0])
        top = float(np.nanmax(np.abs(gyro[k])))
        raise LogError(f"{where}: {rows_text(list(fast))}: gyro = {top!r} "
                       f"beyond a gyro's full scale {GYRO_FULL_SCALE:.3g} rad/s: degrees per "
                       "second? the log is in rad/s")
    frac = log.enc[np.isfinite(log.enc)]
    if frac.size and np.any(frac != np.round(frac)):
        k = int(np.flatnonzero(np.any(np.isfinite(log.enc) & (log.enc != np.round(log.enc)),
                                      axis=1))[0])
        raise LogError(describe(where, f"{rows_text([k])}, column enc", log.enc[k].tolist(),
                                "encoder counts must be integers"))
    return replace(log, warnings=tuple(warn))


def check_robot(log: SensorLog, max_wheel_rate: float, counts_per_rev: int,
                voltage_max: float | None) -> SensorLog:
    """The checks that need the robot: encoder jumps beyond what a wheel can turn in a period
    (``max_wheel_rate`` [rad/s] relative to the body), a mostly saturated drive."""
    where, warn = log.source, list(log.warnings)
    limit = max_wheel_rate * log.dt * counts_per_rev / (2 * math.pi)
    jumps = np.flatnonzero(np.nanmax(np.abs(np.diff(log.enc, axis=0)), axis=1,
                                     initial=0.0) > max(limit, 1.0)) + 1
    if jumps.size:
        k = int(jumps[0])
        raise LogError(f"{where}: {rows_text(list(jumps))}: the encoder counts jump by "
                       f"{np.nanmax(np.abs(log.enc[k] - log.enc[k - 1])):g} in one period, more "
                       f"than a wheel can turn ({limit:.3g} counts at {max_wheel_rate:.3g} "
                       "rad/s): a glitch, an overflow, or the wrong counts_per_rev?")
    if voltage_max is not None and log.drive_kind == "voltage":
        sat = np.any(np.abs(log.drive) >= voltage_max * (1 - 1e-6), axis=1)
        if sat.mean() > 0.5:
            raise LogError(f"{where}: the voltage is at the supply limit +-{voltage_max:g} V on "
                           f"{sat.mean():.0%} of the rows: mostly saturated, the log shows the "
                           "supply, not the robot")
        if sat.any():
            warn.append(f"the voltage is at the supply limit on {int(sat.sum())} rows "
                        f"({rows_text(list(np.flatnonzero(sat)))}); fitted as logged")
    return replace(log, warnings=tuple(warn))


def _cell(v: float, integer: bool = False) -> str:
    if not math.isfinite(v):
        return ""
    return str(int(v)) if integer else f"{v:.9g}"


def write(path: str | Path, log: SensorLog) -> Path:
    """Write ``log`` as the CSV contract (empty cells for missing samples)."""
    path = Path(path)
    drive = TORQUE_COLUMNS if log.drive_kind == "torque" else VOLTAGE_COLUMNS
    head = ["t", *IMU_COLUMNS, *ENCODER_COLUMNS, *drive]
    parts = [log.t[:, None], log.imu, log.enc, log.drive]
    if log.current is not None:
        head += CURRENT_COLUMNS
        parts.append(log.current)
    table = np.hstack(parts)
    ints = {head.index(c) for c in ENCODER_COLUMNS}
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for row in table:
            w.writerow([_cell(v, j in ints) for j, v in enumerate(row)])
    tmp.replace(path)
    return path


def loggable(sc: Any) -> int:
    """The delay of a scenario that can write a sensor log, in control periods; LogError if
    it has no [sensors] or its delay is not a whole number of periods."""
    if sc is None or sc.sensors is None:
        raise LogError(f"{getattr(sc, 'source', 'scenario')}: a sensor log needs a scenario "
                       "with [sensors] (the readings are those of its sensors)")
    dt, delay = sc.sim.dt, sc.sensors.delay
    steps = delay / dt
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
        raise LogError(describe(sc.origins.get("sensors", sc.source), "sensors.delay", delay,
                                f"must be a whole number of control periods dt = {dt:g} s "
                                "for a sensor log (the log's voltage acts from t to the next t)"))
    return round(steps)


def from_result(res: Any) -> SensorLog:
    """The log of a measured simulation (``sbtwr.Result`` of a scenario with [sensors]): the
    readings the estimator got (errors included; a dropout an empty cell), the encoders'
    counts, and the drive in effect over each period: the voltages (or torques) computed at
    t_k applied ``delay`` later, so row k holds the command of row k - delay / dt (the delay
    must be a whole number of periods; zero before the first command arrives)."""
    sc = res.scenario
    steps = loggable(sc)
    if res.sim.readings is None:
        raise LogError(f"{res.name}: a sensor log needs a measured run")
    spec, dt = sc.sensors, sc.sim.dt
    n = res.sim.readings.shape[0]
    rd = res.sim.readings
    err = draw_errors(spec, n, dt)
    imu = np.where(err.imu_valid[:, None] > 0.5, rd[:, :6], np.nan)
    enc = np.where(err.enc_valid[:, None] > 0.5, rd[:, 6:8], np.nan)
    drive, kind = applied_drive(res, steps)
    current = currents_at_rows(res, drive) if kind == "voltage" else None
    if spec.current is not None:  # a current sensor: its readings (noise included)
        names = [nm for nm, _ in reading_names()]
        cols = [names.index(c) for c in ("current_r", "current_l")]
        current = np.where(err.column("valid_current")[:, None] > 0.5, rd[:, cols], np.nan)
    return SensorLog(t=res.t[:n].copy(), imu=imu, enc=enc, drive=drive, drive_kind=kind,
                     current=current, source=f"{res.name} (simulated)")

"""Faults in the loop: a scenario's ``[[faults]]`` tables and their injection.

Each fault has a ``kind``, a start ``t`` and a ``duration`` [s]; a control period k is hit
when t <= k dt < t + duration. The kinds and their values:

* ``imu_spike``: ``gyro`` [rad/s] and ``accel`` [m/s^2] vectors added to the IMU samples.
* ``imu_stuck``: the IMU repeats the sample it gave when the fault began (marked new).
* ``imu_missing``: no IMU sample (the sample flag cleared).
* ``encoder_stuck``: the ``wheel``'s ("right" or "left") count stays at its value when the
  fault began.
* ``reset``: a watchdog holds the firmware in reset (outputs zero); it boots when the fault
  ends and starts from the sensors.
* ``overrun``: each period's work takes ``factor`` (> 1) times the period: its output misses
  its slot, the actuators keep the last one.

Every backend acts out every kind the same way (docs/firmware.md): the firmware backends
(``sil``, ``pil``) with the samples changed on the host by the ``Injector`` and the firmware's
own handling of the reset and overrun flags; the ``host`` backend (the compiled loop, or
CasADi's VM) with the fault columns of its per-period input (``host_errors``) and the step's
fault stage (``sbtwr.sim.step``, ``LoopShape.faults``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.schema import Array, Choice, Loc, Number, Table, TableList
from .step import sens_columns

#: [simulation] backend: the compiled CasADi loop, or the firmware (pil_app.c) on the host or
#: on the emulated Cortex-M4F (sbtwr.target.pil_loop)
BACKENDS = ("host", "sil", "pil")
BACKEND_HELP = ("'host': the compiled loop; 'sil': the firmware's C on the host; 'pil': the "
                "firmware on the emulated Cortex-M4F (QEMU; docs/firmware.md)")
KINDS = ("imu_spike", "imu_stuck", "imu_missing", "encoder_stuck", "reset", "overrun")
WHEELS = ("right", "left")  # the order of u and of the encoders


def spec() -> TableList:
    """The ``[[faults]]`` tables of a scenario."""
    vec = {"gyro": ("rad/s", "added to the gyro sample"),
           "accel": ("m/s^2", "added to the accelerometer sample")}
    return TableList(Table({
        "kind": Choice(KINDS, help="what goes wrong"),
        "t": Number("s", ge=0.0, help="when it begins"),
        "duration": Number("s", gt=0.0, help="how long it lasts"),
        **{k: Array(Number(unit), length=3, default=[0.0, 0.0, 0.0], help=f"imu_spike: {h}")
           for k, (unit, h) in vec.items()},
        "wheel": Choice(WHEELS, default=None, help="encoder_stuck: the stuck encoder"),
        "factor": Number("1", gt=1.0, default=None,
                         help="overrun: the period's work in periods (> 1)"),
    }), help="faults injected into the loop (runtime/sim/faults.py)")


@dataclass(frozen=True)
class Fault:
    """One checked ``[[faults]]`` table."""

    kind: str
    t: float
    duration: float
    gyro: tuple[float, ...] = (0.0, 0.0, 0.0)
    accel: tuple[float, ...] = (0.0, 0.0, 0.0)
    wheel: str | None = None
    factor: float | None = None

    def periods(self, dt: float) -> tuple[int, int]:
        """The first and one past the last control period it hits."""
        first = int(np.ceil(self.t / dt - 1e-9))
        return first, max(first + 1, int(np.ceil((self.t + self.duration) / dt - 1e-9)))


def build(rows: Sequence[Mapping[str, Any]], loc: Loc) -> tuple[Fault, ...]:
    """Faults from the checked tables; one-line errors for a value the kind needs."""
    out = []
    for i, r in enumerate(rows):
        here = loc.child(i)
        if r["kind"] == "encoder_stuck" and r["wheel"] is None:
            raise here.child("wheel").error(None, "encoder_stuck needs wheel = 'right' or "
                                                  "'left'")
        if r["kind"] == "overrun" and r["factor"] is None:
            raise here.child("factor").error(None, "overrun needs factor > 1 (the work in "
                                                   "periods)")
        if r["kind"] == "imu_spike" and not any(r["gyro"]) and not any(r["accel"]):
            raise here.child("gyro").error(r["gyro"], "imu_spike needs a non-zero gyro or "
                                                      "accel vector")
        out.append(Fault(r["kind"], r["t"], r["duration"], tuple(r["gyro"]),
                         tuple(r["accel"]), r["wheel"], r["factor"]))
    return tuple(out)


class Injector:
    """Applies faults to one run's samples, period by period (``apply``), in order."""

    def __init__(self, faults: Sequence[Fault], dt: float) -> None:
        self.faults = tuple(faults)
        self.windows = [f.periods(dt) for f in self.faults]
        self._held: dict[int, tuple[np.ndarray, ...]] = {}

    def active(self, k: int) -> list[Fault]:
        """The faults that hit period k."""
        return [f for f, (a, b) in zip(self.faults, self.windows, strict=True) if a <= k < b]

    def apply(self, k: int, gyro: np.ndarray, accel: np.ndarray, counts: np.ndarray
              ) -> tuple[bool, bool, float | None]:
        """Change period k's samples in place; returns (imu sample new, reset, overrun
        factor or None). A hold wins over a spike in the same period (the step's order)."""
        imu_new, reset, factor = True, False, None
        hit = []
        for j, (f, (a, b)) in enumerate(zip(self.faults, self.windows, strict=True)):
            if not a <= k < b:
                self._held.pop(j, None)
                continue
            hit.append((j, f))
            if f.kind == "imu_spike":
                gyro += f.gyro
                accel += f.accel
            elif f.kind == "imu_missing":
                imu_new = False
            elif f.kind == "reset":
                reset = True
            elif f.kind == "overrun":
                factor = max(factor or 0.0, f.factor or 0.0)
        for j, f in hit:
            if f.kind == "imu_stuck":
                held = self._held.setdefault(j, (gyro.copy(), accel.copy()))
                gyro[:], accel[:] = held
            elif f.kind == "encoder_stuck":
                w = WHEELS.index(f.wheel or "right")
                counts[w] = self._held.setdefault(j, (counts[w].copy(),))[0]
        return imu_new, reset, factor


def host_errors(faults: Sequence[Fault], table: np.ndarray, dt: float) -> np.ndarray:
    """The host backend's faults: the sensor-error table (``SensorErrors.table``: gyro(3),
    accel(3), imu_valid, enc_valid per period) with the spikes added, the missing IMU samples
    cleared and the fault columns appended (``sbtwr.sim.step.sens_columns(faults=True)``:
    imu_hold and enc_hold from the period after the fault's first, as the ``Injector`` holds
    the first period's sample; overrun and reset over the window; boot in the first period
    after a reset). The step with ``LoopShape.faults`` acts them out as the firmware does."""
    cols = sens_columns(True)
    n = table.shape[0]
    out = np.zeros((n, list(cols.values())[-1].stop))
    out[:, :table.shape[1]] = table
    for f in faults:
        a, b = f.periods(dt)
        a, b = min(a, n), min(b, n)
        if f.kind == "imu_spike":
            out[a:b, cols["gyro"]] += f.gyro
            out[a:b, cols["accel"]] += f.accel
        elif f.kind == "imu_missing":
            out[a:b, cols["valid_imu"]] = 0.0
        elif f.kind == "imu_stuck":
            out[a + 1:b, cols["imu_hold"]] = 1.0
        elif f.kind == "encoder_stuck":
            out[a + 1:b, cols["enc_hold"].start + WHEELS.index(f.wheel or "right")] = 1.0
        else:
            out[a:b, cols[f.kind]] = 1.0
    reset = out[:, cols["reset"].start] > 0.5
    out[1:, cols["boot"].start] = reset[:-1] & ~reset[1:]
    return out

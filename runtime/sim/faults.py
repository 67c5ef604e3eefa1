"""Faults in the loop: a scenario's ``[[faults]]`` tables and their injection.

Each fault has a ``kind``, a start ``t`` and a ``duration`` [s]; a control period k is hit
when t <= k dt < t + duration. The kinds and their values:

* ``imu_spike``: ``gyro`` [rad/s] and ``accel`` [m/s^2] vectors added to the IMU samples.
* ``<group>_stuck`` for every sample group of the measurement registry (``imu_stuck``,
  ``encoders_stuck``, ``current_stuck``, ...: ``sbtwr.estimation.measurement.groups``): the
  group's samples repeat what they were when the fault began (marked new); with ``wheel``
  ("right" or "left", a group whose entries are one per wheel) only that wheel's.
  ``encoder_stuck`` (the name kept for scenario files) is ``encoders_stuck`` of one ``wheel``.
* ``<group>_missing``: no sample of the group (its valid flag cleared).
* ``reset``: a watchdog holds the firmware in reset (outputs zero); it boots when the fault
  ends and starts from the sensors.
* ``overrun``: each period's work takes ``factor`` (> 1) times the period: its output misses
  its slot, the actuators keep the last one.

A group added to the registry gets its stuck and missing faults with no change here.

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
from ..estimation import measurement
from .step import sens_columns

#: [simulation] backend: the compiled CasADi loop, or the firmware (pil_app.c) on the host or
#: on the emulated Cortex-M4F (sbtwr.target.pil_loop)
BACKENDS = ("host", "sil", "pil")
BACKEND_HELP = ("'host': the compiled loop; 'sil': the firmware's C on the host; 'pil': the "
                "firmware on the emulated Cortex-M4F (QEMU; docs/firmware.md)")
SPIKE = "imu_spike"
#: what a fault of a sample group does (``<group>_<action>``)
ACTIONS = ("stuck", "missing")
#: kind names scenario files use beside the generic ones: name -> (group, action, needs wheel)
ALIASES = {"encoder_stuck": ("encoders", "stuck", True)}
WHEELS = ("right", "left")  # the order of u and of a per-wheel entry's components


def kinds() -> tuple[str, ...]:
    """Every fault kind (module docstring): the spike, each sample group's stuck and missing
    (from the generated layout), the aliases, reset and overrun."""
    per_group = (f"{g.name}_{a}" for g in measurement.groups() for a in ACTIONS)
    return (SPIKE, *per_group, *ALIASES, "reset", "overrun")


def spec() -> TableList:
    """The ``[[faults]]`` tables of a scenario."""
    vec = {"gyro": ("rad/s", "added to the gyro sample"),
           "accel": ("m/s^2", "added to the accelerometer sample")}
    return TableList(Table({
        "kind": Choice(kinds(), help="what goes wrong"),
        "t": Number("s", ge=0.0, help="when it begins"),
        "duration": Number("s", gt=0.0, help="how long it lasts"),
        **{k: Array(Number(unit), length=3, default=[0.0, 0.0, 0.0], help=f"imu_spike: {h}")
           for k, (unit, h) in vec.items()},
        "wheel": Choice(WHEELS, default=None,
                        help="<group>_stuck: only this wheel's samples (encoder_stuck: the "
                             "stuck encoder)"),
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

    @property
    def target(self) -> tuple[str, str] | None:
        """(sample group, action) of a group's fault, else None."""
        if self.kind in ALIASES:
            return ALIASES[self.kind][:2]
        name, _, action = self.kind.rpartition("_")
        groups = {g.name for g in measurement.groups()}
        return (name, action) if action in ACTIONS and name in groups else None

    def components(self) -> tuple[int, ...]:
        """The indices in z a stuck fault holds (a counter's components: its counts): every
        component of the group's entries, or with ``wheel`` each entry's component of it."""
        assert self.target is not None
        out: list[int] = []
        for e in measurement.z_entries():
            if e.group == self.target[0]:
                first = e.slice.start
                out += ([first + WHEELS.index(self.wheel)] if self.wheel is not None
                        else list(range(first, e.slice.stop)))
        return tuple(out)


def _per_wheel(group: str) -> bool:
    """Whether every entry of the group has one component per wheel."""
    return all(e.size == len(WHEELS) for e in measurement.z_entries() if e.group == group)


def _check(r: Mapping[str, Any], here: Loc) -> None:
    """One-line errors for a value the kind needs or cannot take."""
    kind = r["kind"]
    if kind in ALIASES and ALIASES[kind][2] and r["wheel"] is None:
        raise here.child("wheel").error(None, f"{kind} needs wheel = 'right' or 'left'")
    if kind == "overrun" and r["factor"] is None:
        raise here.child("factor").error(None, "overrun needs factor > 1 (the work in "
                                               "periods)")
    if kind == SPIKE and not any(r["gyro"]) and not any(r["accel"]):
        raise here.child("gyro").error(r["gyro"], "imu_spike needs a non-zero gyro or "
                                                  "accel vector")
    target = Fault(kind, 0.0, 1.0).target
    if r["wheel"] is not None and target is not None and (
            target[1] != "stuck" or not _per_wheel(target[0])):
        wheeled = [g.name for g in measurement.groups() if _per_wheel(g.name)]
        raise here.child("wheel").error(r["wheel"], f"{kind} acts on the whole "
                                        f"{target[0]} group (wheel applies to "
                                        f"{' or '.join(f'{g}_stuck' for g in wheeled)})")


def build(rows: Sequence[Mapping[str, Any]], loc: Loc) -> tuple[Fault, ...]:
    """Faults from the checked tables; one-line errors for a value the kind needs."""
    out = []
    for i, r in enumerate(rows):
        _check(r, loc.child(i))
        out.append(Fault(r["kind"], r["t"], r["duration"], tuple(r["gyro"]),
                         tuple(r["accel"]), r["wheel"], r["factor"]))
    return tuple(out)


class Injector:
    """Applies faults to one run's samples, period by period (``apply``), in order."""

    def __init__(self, faults: Sequence[Fault], dt: float) -> None:
        self.faults = tuple(faults)
        self.windows = [f.periods(dt) for f in self.faults]
        self._held: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # a z component's index among the counts (-1: not a counter's)
        self._count = np.full(measurement.n_z(), -1)
        k = 0
        for e in measurement.counters():
            self._count[e.slice] = np.arange(k, k + e.size)
            k += e.size

    def active(self, k: int) -> list[Fault]:
        """The faults that hit period k."""
        return [f for f, (a, b) in zip(self.faults, self.windows, strict=True) if a <= k < b]

    def apply(self, k: int, z: np.ndarray, counts: np.ndarray) -> tuple[int, bool, float | None]:
        """Change period k's samples in place: z (n_z,) the measurement vector's readings (a
        counter's entries unused), counts (n_counts,) every counter's counts in z's order.
        Returns (the ``SBTWR_SAMPLE_*`` bits of the groups missing, reset, overrun factor or
        None). A hold wins over a spike in the same period (the step's order)."""
        missing, reset, factor = 0, False, None
        bits = {g.name: g.bit for g in measurement.groups()}
        hit = []
        for j, (f, (a, b)) in enumerate(zip(self.faults, self.windows, strict=True)):
            if not a <= k < b:
                self._held.pop(j, None)
                continue
            hit.append((j, f))
            target = f.target
            if f.kind == SPIKE:
                z[measurement.entry("gyro").slice] += f.gyro
                z[measurement.entry("accel").slice] += f.accel
            elif target is not None and target[1] == "missing":
                missing |= bits[target[0]]
            elif f.kind == "reset":
                reset = True
            elif f.kind == "overrun":
                factor = max(factor or 0.0, f.factor or 0.0)
        for j, f in hit:
            if f.target is not None and f.target[1] == "stuck":
                idx = np.array(f.components())
                at_z, at_c = idx[self._count[idx] < 0], self._count[idx[self._count[idx] >= 0]]
                held = self._held.setdefault(j, (z[at_z].copy(), counts[at_c].copy()))
                z[at_z], counts[at_c] = held
        return missing, reset, factor


def host_errors(faults: Sequence[Fault], table: np.ndarray, dt: float) -> np.ndarray:
    """The host backend's faults: the sensor-error table (``SensorErrors.table``,
    ``measurement.error_columns``) with the spikes added, the missing groups' valid flags
    cleared and the fault columns appended (``sbtwr.sim.step.sens_columns(faults=True)``:
    hold per component of z from the period after the fault's first, as the ``Injector``
    holds the first period's sample; overrun and reset over the window; boot in the first
    period after a reset). The step with ``LoopShape.faults`` acts them out as the firmware
    does."""
    cols = sens_columns(True)
    n = table.shape[0]
    out = np.zeros((n, list(cols.values())[-1].stop))
    out[:, :table.shape[1]] = table
    for f in faults:
        a, b = f.periods(dt)
        a, b = min(a, n), min(b, n)
        target = f.target
        if f.kind == SPIKE:
            out[a:b, cols["gyro"]] += f.gyro
            out[a:b, cols["accel"]] += f.accel
        elif target is not None and target[1] == "missing":
            out[a:b, cols[f"valid_{target[0]}"]] = 0.0
        elif target is not None:
            for j in f.components():
                out[a + 1:b, cols["hold"].start + j] = 1.0
        else:
            out[a:b, cols[f.kind]] = 1.0
    reset = out[:, cols["reset"].start] > 0.5
    out[1:, cols["boot"].start] = reset[:-1] & ~reset[1:]
    return out

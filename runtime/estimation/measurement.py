"""The measurement vector z and its sample groups as the generated layout gives them
(``generated/estimators.json`` 'z' and 'valid', from the registry
``derive/estimation/measurements.py``): what the loops, the bindings and the sensor-error
table read instead of naming a sensor.

* an entry of z (``ZEntry``): a name (``gyro``), its indices in z, its group, whether it is a
  counter (an encoder: z holds the increment of its counts times one count; the plant reading
  is the angle it counts);
* a sample group (``GroupEntry``): its bit of the C step's mask and its index in the CasADi
  step's ``valid`` vector;
* the per-period sensor-error table (``error_columns``): per group, the additive error of
  each of its entries that is not a counter, then the group's valid flag.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from ..core import artifacts


@dataclass(frozen=True)
class ZEntry:
    """An entry of z (module docstring)."""

    name: str
    slice: slice  # its indices in z
    entries: tuple[str, ...]
    group: str
    counter: bool
    unit: str

    @property
    def size(self) -> int:
        return self.slice.stop - self.slice.start


@dataclass(frozen=True)
class GroupEntry:
    """A sample group (module docstring)."""

    name: str
    index: int
    bit: int
    motors: bool  # its measurements read the motor voltages and parameters


def _layout() -> dict:
    est = artifacts.load_json("estimators.json")
    return next(iter(est.values()))  # every estimator takes the same z


@cache
def z_entries() -> tuple[ZEntry, ...]:
    """The entries of z, in order."""
    return tuple(ZEntry(str(r["name"]), slice(int(r["index"]), int(r["index"]) + int(r["size"])),
                        tuple(r["entries"]), str(r["group"]), bool(r["counter"]), str(r["unit"]))
                 for r in _layout()["z"])


@cache
def groups() -> tuple[GroupEntry, ...]:
    """The sample groups, in the order of ``valid``."""
    return tuple(GroupEntry(str(r["name"]), int(r["index"]), int(r["bit"]), bool(r["motors"]))
                 for r in _layout()["valid"])


def n_z() -> int:
    return sum(e.size for e in z_entries())


def entry(name: str) -> ZEntry:
    """The entry of z by name."""
    return next(e for e in z_entries() if e.name == name)


@cache
def error_columns() -> dict[str, slice]:
    """The columns of the sensor-error table (module docstring), group after group in the
    registry's order: the group's non-counter entries of z by name, then its flag
    ``valid_<group>``. (A group added to the registry appends its columns, so the table of the
    groups before it keeps its layout and its random draws.)"""
    out, k = {}, 0
    for g in groups():
        for e in z_entries():
            if e.group == g.name and not e.counter:
                out[e.name] = slice(k, k + e.size)
                k += e.size
        out[f"valid_{g.name}"] = slice(k, k + 1)
        k += 1
    return out


def n_errors() -> int:
    """The width of the sensor-error table."""
    return max(s.stop for s in error_columns().values())


def counters() -> tuple[ZEntry, ...]:
    """The counter entries (the encoders), in z's order."""
    return tuple(e for e in z_entries() if e.counter)


def n_counts() -> int:
    return sum(e.size for e in counters())

"""The prior: a robot file with what the builder knows, its sensors and what to identify.

```toml
[parameters]  ...  [motors]  ...           # as runtime/robot/robots/*.toml
[sensors]                                  # the same keys as a scenario's [sensors]
delay = 0.001
imu = { mount = [0.0, 0.0, 0.06], gyro_bias = 0.0, accel_bias = 0.0 }
encoders = { counts_per_rev = 1632 }
[identify]
free = ["cz", "Iyy", "rotor_inertia", "viscous", "coulomb", "imu.mount", "imu.gyro_bias"]
bounds = { cz = [0.005, 0.5] }             # optional; physical bounds always apply
```

``free`` names entries of ``[parameters]`` and ``[motors]`` (by name), or the IMU's ``mount``,
``gyro_bias``, ``accel_bias`` (all three axes; ``imu.mount.z`` one of them) and
``pitch_offset`` (a misalignment about the axle, rad). The rest is held at the prior.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import InputError, describe, did_you_mean
from ..core.schema import Array, Loc, Map, Number, Table, Text
from ..estimation import sensors as sensors_mod
from ..robot import files as robot_files
from ..robot import motors as motors_mod
from ..robot import params as params_mod
from .model import IMU_ENTRIES, motor_names, q_names, q_vector

AXES = ("x", "y", "z")
#: The scale of a free entry whose prior is 0 (its unit's typical size on a small robot).
ZERO_SCALE = {"viscous": 1e-3, "coulomb": 1e-2, "inductance": 1e-3, "imu.mount": 0.01,
              "imu.gyro_bias": 0.01, "imu.accel_bias": 0.1, "imu.pitch_offset": 0.01}
#: The fraction of a positive prior a positive entry may shrink to (its physical bound > 0).
POSITIVE_FLOOR = 1e-3


def identify_spec() -> Table:
    """The ``[identify]`` section."""
    return Table({
        "free": Array(Text(), min_length=1, help="what to identify (names of [parameters], "
                      "[motors], imu.mount, imu.gyro_bias, imu.accel_bias, imu.pitch_offset)"),
        "bounds": Map(Array(Number(), length=2), default={},
                      what="name -> [lower, upper] in the entry's unit"),
        "segments": Number(default=4, ge=1, integer=True,
                           help="segments of the log the fit uses (the most excited)"),
        "segment_seconds": Number("s", default=2.0, gt=0.0, help="length of a segment"),
        "interval": Number("s", default=0.02, gt=0.0,
                           help="multiple-shooting interval (short: the plant is unstable)"),
        "current_noise": Number("A", default=0.02, gt=0.0,
                                help="standard deviation of a logged current sample"),
    }, default=None, help="what to identify")


@dataclass(frozen=True)
class Prior:
    """A checked prior: the robot, its sensors, and q's free entries with scales and bounds."""

    source: str
    robot: params_mod.ParameterSet
    sensors: sensors_mod.SensorSpec
    free: tuple[str, ...]  # entries of q (``model.q_names``)
    bounds: Mapping[str, tuple[float, float]]
    settings: Mapping[str, Any]

    @property
    def q0(self) -> np.ndarray:
        imu = self.sensors.imu
        m = (self.robot.motors.vector() if self.robot.motors is not None
             else np.zeros(len(motor_names())))
        return q_vector(self.robot.vector(), m, np.asarray(imu.mount),
                        np.asarray(imu.gyro_bias), np.asarray(imu.accel_bias), imu.pitch_offset)

    def free_index(self) -> tuple[int, ...]:
        names = q_names()
        return tuple(names.index(f) for f in self.free)

    def scales(self) -> np.ndarray:
        q0, out = self.q0, []
        for i, name in zip(self.free_index(), self.free, strict=True):
            out.append(abs(q0[i]) if q0[i] != 0 else ZERO_SCALE.get(_group(name), 1.0))
        return np.asarray(out)

    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of the free entries: the user's bounds within the physical ones."""
        positive, nonneg = _constraints()
        q0, lo, hi = self.q0, [], []
        for i, name in zip(self.free_index(), self.free, strict=True):
            low = (POSITIVE_FLOOR * abs(q0[i]) if name in positive
                   else 0.0 if name in nonneg else -np.inf)
            b = self.bounds.get(name, self.bounds.get(_group(name), (-np.inf, np.inf)))
            lo.append(max(low, b[0]))
            hi.append(b[1])
        return np.asarray(lo), np.asarray(hi)


def _group(name: str) -> str:
    return name.split("[", 1)[0]


def _constraints() -> tuple[set[str], set[str]]:
    """(positive, nonnegative) entries of p and m (the generated layouts)."""
    pos = {str(r["name"]) for r in params_mod.layout_records() if r["positive"]}
    non = {str(r["name"]) for r in params_mod.layout_records() if r.get("nonnegative")}
    for r in motors_mod.layout():
        (pos if r["constraint"] == "positive" else non).add(str(r["name"]))
    non.add("rotor_inertia")
    return pos, non


def expand_free(names: list[str], where: str) -> tuple[str, ...]:
    """q's entries of the ``free`` list: a vector (imu.mount) stands for its three axes."""
    known = q_names()
    sizes = dict(IMU_ENTRIES)
    groups = [*params_mod.names(), *motor_names(), *sizes]
    out: list[str] = []
    for i, name in enumerate(names):
        base, _, axis = name.rpartition(".") if name.count(".") == 2 else (name, "", "")
        if base in sizes and sizes[base] == 3 and axis in AXES:
            entries = [f"{base}[{AXES.index(axis)}]"]
        elif name in sizes:
            entries = [name] if sizes[name] == 1 else [f"{name}[{k}]" for k in range(3)]
        elif name in known:
            entries = [name]
        else:
            raise InputError(describe(where, f"identify.free[{i}]", name, (
                f"unknown; {did_you_mean(name, groups)}allowed: {', '.join(groups)} "
                "(and imu.mount.x/y/z, ...)")))
        if name in ("coulomb_speed", "voltage_max", "current_max"):
            raise InputError(describe(where, f"identify.free[{i}]", name,
                                      "a setting of the drive or the model, not identifiable"))
        out += [e for e in entries if e not in out]
    return tuple(out)


def load(path: str | Path) -> Prior:
    """Read a prior robot file (module docstring); InputError naming the file and field."""
    where = str(path)
    robot = params_mod.load(path)
    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:  # params.load has read it already
        raise InputError(f"{where}: {err}") from None
    loc = Loc(where, "", InputError, robot_files.origins(Path(path)))  # file:line
    if "sensors" not in data:
        raise InputError(describe(where, "sensors", None, "is missing: a prior needs the "
                                  "logged robot's [sensors] (imu mount, encoders' "
                                  "counts_per_rev, ...), as a scenario's"))
    spec = sensors_mod.build(sensors_mod.sensors_spec().check(data["sensors"],
                                                              loc.child("sensors")))
    if "identify" not in data:
        raise InputError(describe(where, "identify", None, "is missing: give [identify] free "
                                  "= [names of what to identify]"))
    ident = identify_spec().check(data["identify"], loc.child("identify"))
    free = expand_free(list(ident["free"]), where)
    bounds: dict[str, tuple[float, float]] = {}
    for name, (lo, hi) in ident["bounds"].items():
        if lo >= hi:
            raise InputError(describe(where, f"identify.bounds.{name}", [lo, hi],
                                      "must be [lower, upper] with lower < upper"))
        if not any(f == name or _group(f) == name for f in free):
            raise InputError(describe(where, f"identify.bounds.{name}", [lo, hi],
                                      f"bounds an entry that is not free; free: "
                                      f"{', '.join(free)}"))
        bounds[name] = (lo, hi)
    if robot.motors is None and any(f in motor_names() for f in free):
        bad = next(f for f in free if f in motor_names())
        raise InputError(describe(where, "identify.free", bad, "a [motors] entry, but the "
                                  "file has no [motors] table"))
    return Prior(where, robot, spec, free, bounds,
                 {k: v for k, v in ident.items() if k not in ("free", "bounds")})

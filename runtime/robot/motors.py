"""Motor tables: the ``[motors]`` table of a parameter file, validated.

A parameter file may carry, beside its ``[parameters]``, a ``[motors]`` table (the same DC motor
and gearbox on both wheels); without one the robot is torque-actuated, as before.
``sbtwr.robot.params.load`` reads it: the mechanical keys (``gear_ratio``, ``rotor_inertia``) become
entries of the parameter vector p (so the plant and every controller's model have the rotors),
the rest is the motor vector m (``MotorSet.vector()``) of the generated motor functions
(``dynamics_motors``, ``output_stage``, ...). The keys, their units, constraints, defaults and
the vector each fills are ``generated/motors.json`` ``table``; m's order is its
``parameters``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.artifacts import load_json
from ..core.errors import InputError, describe, did_you_mean, key
from ..core.schema import Loc, Number
from . import files

ROBOT_DIR = files.ROBOT_DIR


class MotorError(InputError):
    """A [motors] table is invalid; the message names the file, every bad key and its value."""


@dataclass(frozen=True)
class MotorSet:
    """A validated motor table (SI units): ``values`` the motor vector m in the order of
    ``generated/motors.json`` ``parameters``, ``rotor`` the table's p entries (gear_ratio,
    rotor_inertia)."""

    values: tuple[tuple[str, float], ...]
    rotor: tuple[tuple[str, float], ...] = ()

    def __getitem__(self, name: str) -> float:
        return {**dict(self.values), **dict(self.rotor)}[name]

    def as_dict(self) -> dict[str, float]:
        """Every entry, m's and the rotor's."""
        return {**dict(self.values), **dict(self.rotor)}

    def table(self) -> dict[str, float]:
        """The [motors] keys and their values (what a parameter file writes)."""
        d = self.as_dict()
        return {k: d[k] for k in keys()}

    def vector(self) -> np.ndarray:
        """m, shape (n_motor,), the generated motor functions' order."""
        return np.array([v for _, v in self.values], dtype=float)

    def with_rotor(self, **rotor: float) -> MotorSet:
        """The same motors with the rotor entries replaced (kept equal to p's)."""
        return MotorSet(self.values, tuple((k, float(rotor.get(k, v))) for k, v in self.rotor))

    @property
    def inductive(self) -> bool:
        """True: the currents are states (``dynamics_motors``); False: L = 0
        (``dynamics_motors_l0``)."""
        return self["inductance"] > 0

    def stall_torque(self, voltage: float | None = None) -> float:
        """Wheel torque at rest and full voltage, within the current limit, less the Coulomb
        friction [N m]."""
        v = self["voltage_max"] if voltage is None else voltage
        i = min(v / self["resistance"], self["current_max"])
        # the wheel-side gear factor |N| (derive.model.actuators' N_e: signs at the wheel)
        return abs(self["gear_ratio"]) * self["torque_constant"] * i - self["coulomb"]

    def no_load_speed(self, voltage: float | None = None) -> float:
        """Relative wheel rate at which the motor's torque just balances the gearbox friction
        [rad/s] (the no-load speed, from the linear model)."""
        v = self["voltage_max"] if voltage is None else voltage
        n, kt, ke, r = (self[k] for k in ("gear_ratio", "torque_constant", "back_emf_constant",
                                          "resistance"))
        n = abs(n)  # the wheel-side gear factor (stall_torque)
        # n kt (v - ke n w)/r = c_v w + c_c (tanh ~ 1 at speed)
        return (n * kt * v / r - self["coulomb"]) / (n * n * kt * ke / r + self["viscous"])


def layout() -> list[dict[str, object]]:
    """The motor-vector (m) records of ``generated/motors.json`` (name, unit, constraint,
    ...)."""
    return list(load_json("motors.json")["parameters"])


def table_layout() -> list[dict[str, object]]:
    """The [motors] keys of ``generated/motors.json`` ``table`` (name, vector "m" or "p",
    unit, constraint, default)."""
    return list(load_json("motors.json")["table"])


def keys() -> tuple[str, ...]:
    """The keys a [motors] table may have, in the issue's order."""
    return tuple(str(r["name"]) for r in table_layout())


def _number(rec: Mapping[str, object]) -> Number:
    """The check of one [motors] value from its record's constraint and unit."""
    c = rec["constraint"]
    bound: dict[str, object] = ({"gt": 0.0} if c == "positive" else {"nonzero": True}
                             if c == "nonzero" else {"ge": 0.0})
    return Number(str(rec["unit"]), **bound)


def _allowed(rec: Mapping[str, object]) -> str:
    return _number(rec).allowed()


def validate(raw: Mapping[str, object], where: str = "[motors]", *,
             coulomb_speed: float | None = None,
             places: Mapping[str, str] | None = None) -> MotorSet:
    """Check a [motors] mapping; MotorError names every problem at once, one line each.

    ``where``: the file (or other source) for the message; ``places``: the ``file:line`` of
    each key (``files.origins``). ``coulomb_speed``: the tanh smoothing speed of the Coulomb
    friction (a simulation setting, not a motor datum; default from motors.json).
    """
    if not isinstance(raw, Mapping):
        raise MotorError(describe((places or {}).get("motors", where), "motors", raw,
                                  "must be a table of key -> value"))
    table = table_layout()
    allowed_keys = keys()
    found = []
    for k in sorted(set(raw) - set(allowed_keys)):
        found.append((f"motors.{key(k)}", describe(
            None, f"motors.{key(k)}", raw[k], f"unknown key; {did_you_mean(str(k), allowed_keys)}"
            "allowed: " + ", ".join(allowed_keys))))
    vals: dict[str, float] = {}
    for rec in table:
        name = str(rec["name"])
        if name not in raw:
            if rec["default"] is None:
                found.append((f"motors.{name}",
                              f"motors.{name} is missing: required, {_allowed(rec)}"))
            continue
        try:
            vals[name] = float(_number(rec).check(raw[name], Loc(None, f"motors.{name}",
                                                                 MotorError)))
        except MotorError as err:
            found.append((f"motors.{name}", str(err)))
    if found:
        raise files.problems(MotorError, where, found, places)
    for rec in table:
        name, default = str(rec["name"]), rec["default"]
        if name not in vals:
            vals[name] = vals[default] if isinstance(default, str) else float(default)
    speed = next(r for r in layout() if r["name"] == "coulomb_speed")
    if coulomb_speed is None:
        vals["coulomb_speed"] = float(speed["default"])  # type: ignore[arg-type]
    elif not (math.isfinite(coulomb_speed) and coulomb_speed > 0):
        raise MotorError(describe(where, "coulomb_speed", coulomb_speed, _allowed(speed)))
    else:
        vals["coulomb_speed"] = float(coulomb_speed)
    m = tuple((str(r["name"]), vals[str(r["name"])]) for r in layout())
    rotor = tuple((str(r["name"]), vals[str(r["name"])]) for r in table if r["vector"] == "p")
    return MotorSet(m, rotor)


def load(source: str | Path, *, coulomb_speed: float | None = None) -> MotorSet | None:
    """The [motors] table of a parameter file (a path, or the name of a bundled robot in
    ``runtime/robot/robots/``), validated; None if the file has none (torque actuation)."""
    path, data = files.read(source, MotorError)
    if "motors" not in data:
        return None
    table, places = data["motors"], files.origins(path)
    if not isinstance(table, Mapping):
        raise MotorError(describe(places.get("motors", str(path)), "motors", table,
                                  "must be a table"))
    return validate(table, str(path), coulomb_speed=coulomb_speed, places=places)

"""Parameter sets: Table I by default or a TOML file, validated with one clear error.

A parameter set is the vector p of every generated function, in the order of
``generated/parameters.json`` (which gives each parameter's name, unit, Table I value and
whether it must be positive): Ixx, Iyy, Izz, R, cz, Iwa, Iwd, Mb, Mw, b, g, rotor_inertia,
gear_ratio (SI units). The last two are the motors' rotors: a file's ``[motors]``
table sets them (``sbtwr.robot.motors``; the set then carries its ``motors``); without one they
default to 0 and 1, the paper's model (a file without [motors] may give them in
[parameters], for torque actuators with known rotors). A file's ``[odometry]``
(``sbtwr.robot.odometry``) rides along as ``ParameterSet.odometry``: the estimators' odometry
uses it; p keeps the body's R and b.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from ..core import layout
from ..core.artifacts import load_json
from ..core.errors import MISSING, InputError, combined, describe, did_you_mean, key
from ..core.schema import REQUIRED, Loc, Number
from . import files
from . import motors as motors_mod
from . import odometry as odometry_mod

# Table I's wheel (Iwa = 0.1563, Iwd = 0.0781) sits at the thin-disk limit Iwa = 2 Iwd; 0.0781 is
# printed to 4 digits and 2 * 0.07815 = 0.1563, so the check allows the printed rounding (0.1 %).
WHEEL_TRIANGLE_RTOL = 1e-3
#: The entries of p a [motors] table sets (defaults: the paper's model, no rotors).
ROTOR = ("rotor_inertia", "gear_ratio")


class ParameterError(InputError):
    """A parameter set is invalid; the message names the file, every bad field and its value."""


@dataclass(frozen=True)
class ParameterSet:
    """A validated parameter set (SI units), ordered as the generated functions expect."""

    values: tuple[tuple[str, float], ...]
    #: the file's [motors] table (its rotor entries equal p's), None: torque actuation
    motors: motors_mod.MotorSet | None = None
    #: the file's [odometry] (calibrated radii and half-track), None: p's R and b
    odometry: odometry_mod.Odometry | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.values)

    def __getitem__(self, name: str) -> float:
        return dict(self.values)[name]

    def as_dict(self) -> dict[str, float]:
        return dict(self.values)

    def vector(self) -> np.ndarray:
        """p, shape (n_params,), in the generated functions' order."""
        return np.array([v for _, v in self.values], dtype=float)

    def replace(self, **changes: float) -> ParameterSet:
        """A new validated set with some values replaced (the motors' rotor entries follow)."""
        return self._with_motors(validate({**self.as_dict(), **changes}))

    def with_motors(self, motors: motors_mod.MotorSet | None) -> ParameterSet:
        """This set with other motors (their rotor entries replace p's), or none."""
        if motors is None:
            return ParameterSet(self.values, None, self.odometry)
        return validate({**self.as_dict(), **dict(motors.rotor)}).with_motors_unchecked(
            motors, self.odometry)

    def with_motors_unchecked(self, motors: motors_mod.MotorSet | None,
                              odometry: odometry_mod.Odometry | None = None) -> ParameterSet:
        return ParameterSet(self.values, motors, odometry)

    def with_odometry(self, odometry: odometry_mod.Odometry | None) -> ParameterSet:
        """This set with another [odometry] (or none)."""
        return ParameterSet(self.values, self.motors, odometry)

    def _with_motors(self, new: ParameterSet) -> ParameterSet:
        if self.motors is None:
            return new.with_odometry(self.odometry)
        rotor = {k: new[k] for k, _ in self.motors.rotor}
        return ParameterSet(new.values, self.motors.with_rotor(**rotor), self.odometry)

    def scaled(self, factors: Mapping[str, float], where: str | None = None,
               field: str = "scale") -> ParameterSet:
        """A new validated set with some values multiplied by factors (``where``/``field``
        name the factors' place in errors)."""
        d = self.as_dict()
        for k, f in factors.items():
            if k not in d:
                raise ParameterError(describe(
                    where, f"{field}.{key(k)}", f, f"unknown parameter; {did_you_mean(k, d)}"
                    f"parameters: {', '.join(d)}"))
        return self._with_motors(
            validate({k: v * float(factors.get(k, 1.0)) for k, v in d.items()},
                     where=where, prefix=f"{field}: scaled set: "))


def layout_records() -> list[dict[str, object]]:
    """The parameter records of ``generated/parameters.json`` (name, unit, value, ...)."""
    return list(load_json("parameters.json")["parameters"])


def names() -> tuple[str, ...]:
    return layout.parameters().names


def index(name: str) -> int:
    """Position of parameter ``name`` in p."""
    return layout.parameters().index(name)


@cache
def specs() -> dict[str, Number]:
    """Per parameter, its check: a finite number in its unit, > 0 where the layout says so."""
    return {str(p["name"]): Number(str(p["unit"]), gt=0.0 if p["positive"] else None,
                                   ge=0.0 if p.get("nonnegative") else None,
                                   nonzero=bool(p.get("nonzero")),
                                   default=float(p["value"]) if str(p["name"]) in ROTOR  # type: ignore[arg-type]
                                   else REQUIRED, help=str(p["description"]))
            for p in layout_records()}


@cache
def table_i() -> ParameterSet:
    """Table I of the paper (g = 9.81 m/s^2)."""
    return validate({str(p["name"]): float(p["value"]) for p in layout_records()})  # type: ignore[arg-type]


def _triangle(vals: dict[str, float]) -> list[tuple[str, str]]:
    """Physical-body checks: a rigid body's principal inertias satisfy the triangle
    inequality; a wheel (a body of revolution) has Iwa <= 2 Iwd. (parameter, what is wrong)
    for each violation."""
    problems = []
    if all(k in vals for k in ("Ixx", "Iyy", "Izz")):
        for n1, n2, n3 in (("Ixx", "Iyy", "Izz"), ("Iyy", "Izz", "Ixx"), ("Izz", "Ixx", "Iyy")):
            if vals[n1] + vals[n2] < vals[n3]:
                problems.append((n3, (
                    f"body inertia violates the triangle inequality: {n1} + {n2} = "
                    f"{vals[n1] + vals[n2]!r} < {n3} = {vals[n3]!r}")))
    if "Iwa" in vals and "Iwd" in vals:
        if 2 * vals["Iwd"] < vals["Iwa"] * (1 - WHEEL_TRIANGLE_RTOL):
            problems.append(("Iwa", (
                f"wheel inertia violates the triangle inequality: 2 Iwd = "
                f"{2 * vals['Iwd']!r} < Iwa = {vals['Iwa']!r}")))
    return problems


def validate(raw: Mapping[str, object], where: str | None = None, prefix: str = "",
             table: str = "", places: Mapping[str, str] | None = None) -> ParameterSet:
    """Check a mapping name -> value; raise ParameterError naming every problem at once, each
    as ``<place>: <prefix><field> = <value>: <what is allowed>``. ``table``: the table of the
    file the values are in (``parameters``: the fields are ``parameters.<name>``); ``places``:
    the ``file:line`` of each field (``files.origins``), else ``where`` (the file)."""
    spec = specs()
    found: list[tuple[str, str]] = []
    if not isinstance(raw, Mapping):
        raise ParameterError(describe(where, table or "parameters", raw, "must be a table of "
                                      "name -> value"))

    def field(name: object) -> str:
        return f"{table}.{key(name)}" if table else key(name)

    for k, v in raw.items():
        if k not in spec:
            found.append((field(k), describe(None, field(k), v, (
                f"unknown parameter; {did_you_mean(k, spec)}parameters: {', '.join(spec)}"))))
    vals: dict[str, float] = {}
    for name, s in spec.items():
        try:
            vals[name] = s.check(raw.get(name, MISSING), Loc(None, field(name), ParameterError))
        except ParameterError as err:
            found.append((field(name), str(err)))
    found += [(field(n), describe(None, field(n), vals[n], text)) for n, text in _triangle(vals)]
    if found:
        raise files.problems(ParameterError, where, found, places, prefix)
    return ParameterSet(tuple((n, vals[n]) for n in spec))


def load(source: str | Path | Mapping[str, object] | None = None) -> ParameterSet:
    """Table I (None or "table1"), a bundled robot's name (``runtime/robot/robots/``, e.g.
    "hobby"), a TOML file (a [parameters] table or top-level keys, and an optional [motors]
    table, ``sbtwr.robot.motors``), or a mapping name -> value."""
    if source is None or (isinstance(source, str) and source == "table1"):
        return table_i()
    if isinstance(source, Mapping):
        return validate(source)
    path, data = files.read(source, ParameterError)
    where, places = str(path), files.origins(path)
    table = data.get("parameters", data)
    if not isinstance(table, Mapping):
        raise ParameterError(describe(places.get("parameters", where), "parameters", table,
                                      "must be a table of name -> value"))
    name = "parameters" if "parameters" in data else ""
    if not name:  # top-level keys: the other tables are not parameters
        table = {k: v for k, v in table.items() if not isinstance(v, Mapping)}
    found: list[InputError] = []
    motors = odometry = None
    if "motors" in data:
        found += [ParameterError(describe(places.get(f"parameters.{k}", where),
                                          f"parameters.{k}", table[k],
                                          f"set it in [motors] ({k}), not in [parameters]: "
                                          "the file has a [motors] table"))
                  for k in ROTOR if k in table]
        try:
            motors = motors_mod.validate(data["motors"], where, places=places)
            table = {**table, **dict(motors.rotor)}
        except motors_mod.MotorError as err:
            found.append(err)
    if "odometry" in data:
        try:
            odometry = odometry_mod.validate(data["odometry"], where, places)
        except odometry_mod.OdometryError as err:
            found.append(err)
    try:
        pset = validate(table, where, table=name, places=places)
    except ParameterError as err:
        found.append(err)
    if found:  # every table's problems at once, as ParameterError
        raise combined([ParameterError(str(e)) for err in found
                        for e in getattr(err, "errors", [err])])
    return pset.with_motors_unchecked(motors, odometry)

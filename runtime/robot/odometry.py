"""A robot file's ``[odometry]``: the geometry the estimator's odometry uses when it differs from
the body's R and b (calibrated: ``sbtwr calibrate``, ``runtime/calibration``).

    [odometry]
    radius_right = 0.04012  # m
    radius_left = 0.03991   # m
    half_track = 0.1013     # m

The estimators (``generated/estimators.json``) take it as the differences from p's R and b in
their config (``d_radius_right``, ``d_radius_left``, ``d_half_track``; 0 = p's); the controllers
keep p's one R and b.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError, describe
from ..core.schema import Loc, Number, Table

#: [odometry] key -> the estimators' config setting and the parameter it differs from.
SETTINGS = {"radius_right": ("d_radius_right", "R"), "radius_left": ("d_radius_left", "R"),
            "half_track": ("d_half_track", "b")}


class OdometryError(InputError):
    """A bad [odometry] table (names the file, the field and the value)."""


@dataclass(frozen=True)
class Odometry:
    """The odometry's wheel radii and half-track [m]."""

    radius_right: float
    radius_left: float
    half_track: float

    def as_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in SETTINGS}

    def overrides(self, names: tuple[str, ...], p: np.ndarray) -> dict[str, float]:
        """The estimators' config settings for this odometry on the body p (``names``:
        p's layout): setting -> value [m]."""
        return {setting: getattr(self, k) - float(p[names.index(param)])
                for k, (setting, param) in SETTINGS.items()}


def spec() -> Table:
    return Table({k: Number("m", gt=0.0, help=f"the odometry's {k.replace('_', ' ')}")
                  for k in SETTINGS}, help="the estimator's odometry (calibrated)")


def validate(raw: object, where: str | None = None,
             places: Mapping[str, str] | None = None) -> Odometry:
    """An [odometry] table, every key required and > 0; OdometryError otherwise (every
    problem, each at ``places[key]``, ``file:line``, where given)."""
    places = dict(places or {})
    if not isinstance(raw, Mapping):
        raise OdometryError(describe(places.get("odometry", where), "odometry", raw,
                                     "must be a table with keys " + ", ".join(SETTINGS)))
    vals = spec().check(dict(raw), Loc(places.get("odometry", where), "odometry",
                                       OdometryError, places))
    return Odometry(**{k: float(v) for k, v in vals.items()})

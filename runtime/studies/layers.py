"""Boundary-layer and learning-rate variations shared by the studies: a study's
``boundary_layer`` (a number [rad/s] or ``"default"``), the gains it sets, and the adaptive
controller's learning rates scaled by a multiplier."""

from __future__ import annotations

import dataclasses
from typing import Any

from ..control import controllers
from ..core.errors import MISSING
from ..core.schema import Loc, Number, Spec

#: The gains a boundary layer sets (both sliding surfaces).
LAYER_GAINS = ("phi_s", "phi_eta")


@dataclasses.dataclass(frozen=True)
class Layer(Spec):
    """A boundary layer: a number > 0 [rad/s] or ``"default"`` (the controllers' own)."""

    default: Any = "default"
    help: str = "boundary layer phi_s = phi_eta"

    def allowed(self) -> str:
        return "must be a number > 0 [rad/s] or 'default'"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            return self._missing(loc)
        if value == "default":
            return "default"
        if isinstance(value, str):
            raise loc.error(value, self.allowed())
        return Number("rad/s", gt=0.0).check(value, loc)


def layer_value(layer: str | float) -> float:
    """The boundary layer [rad/s] that ``layer`` sets ("default": the generated default)."""
    if layer != "default":
        return float(layer)
    defaults = {g["name"]: g["default"] for g in controllers.spec(controllers.DEFAULT)["gains"]}
    return float(defaults[LAYER_GAINS[0]])


def layer_gains(layer: str | float | None, controller: str | None = None) -> dict[str, float]:
    """The gain overrides of a boundary layer (none for "default" or None, and none for a
    ``controller`` without a boundary layer: the LQR)."""
    if layer in ("default", None):
        return {}
    if controller is not None and not has_layer(controller):
        return {}
    return dict.fromkeys(LAYER_GAINS, float(layer))


def has_layer(controller: str) -> bool:
    """The controller (generated name or kind) has the boundary-layer gains."""
    return all(g in controllers.gain_names(controller) for g in LAYER_GAINS)


def rates(multiplier: float, controller: str = "fbfn") -> dict[str, float]:
    """The controller's learning rates (its generated defaults, the paper's) times
    ``multiplier``."""
    return {k: v * multiplier for k, v in controllers.load(controller).learning_rates().items()}

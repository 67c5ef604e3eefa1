"""The controllers the simulator can drive, behind one interface.

A controller maps (x, ref, p, gains, theta) -> (u, theta_next, diag), with theta its adaptive
state (empty for the sliding-mode controller). ``Controller.step_sx`` gives that map as CasADi
expressions (what the compiled closed loop inlines); ``Controller.step`` evaluates it once
numerically. Layouts of gains, diag and theta are read from ``generated/controllers.json``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import casadi as ca
import numpy as np

from ..core import artifacts
from ..core.errors import InputError, describe, did_you_mean, key, one_of
from ..core.schema import Loc, Number
from ..robot.params import table_i
from . import gain_rules, lqr

#: The gain of the adaptive controllers that is the period their update laws are discretised
#: at (controllers.json: "must equal the sampling period"). It is always set from the
#: simulation's dt, never given by hand.
PERIOD_GAIN = "dt"
#: The controller of a scenario that names none: the sliding-mode controller of Section III.
DEFAULT = "smc"


class GainError(InputError):
    """A gain vector is invalid; the message names every bad gain and value."""


def specs() -> dict[str, Any]:
    """The controllers' layouts by name: the generated ones (``controllers.json``) and the
    runtime's LQR baseline (``runtime/lqr.py``)."""

    return {**artifacts.load_json("controllers.json"), lqr.NAME: lqr.spec()}


def spec(name: str) -> dict[str, Any]:
    """One controller's layout; InputError naming the generated ones."""
    have = specs()
    if name not in have:
        raise InputError(describe(None, "controller", name, f"no generated controller of that "
                                  f"name; {did_you_mean(name, have)}generated: {one_of(have)}"))
    return have[name]


def kinds() -> tuple[str, ...]:
    """The controllers a scenario can name (``[controller] kind``): the generated ones without
    their rule-count variants."""
    return tuple(n for n, s in specs().items()
                 if not any(n != m and n.startswith(m + "_") for m in specs()))


def with_rules(kind: str, rules: int | None) -> str:
    """The generated name of controller ``kind`` with ``rules`` rules per network (``None``:
    ``kind`` itself); InputError listing the generated rule counts."""
    if rules is None:
        return kind
    family = {int(s["n_rules"]): n for n, s in specs().items()
              if (n == kind or n.startswith(kind + "_r")) and "n_rules" in s}
    if rules not in family:
        counts = ", ".join(map(str, sorted(family))) or f"none ({kind} has no rules)"
        raise InputError(describe(None, "rules", rules, f"{kind} is generated with {counts} "
                                  "rules per network"))
    return family[rules]


def gain_names(name: str) -> tuple[str, ...]:
    return tuple(g["name"] for g in spec(name)["gains"])


def check_gains(name: str, overrides: Mapping[str, Any], where: str | None = None,
                field: str = "gains") -> dict[str, float]:
    """Named gain overrides of controller ``name`` checked against its layout: known names,
    finite numbers, positive where the layout says so, no ``PERIOD_GAIN``. Returns them as
    floats; GainError names ``where``, the field, the value and the valid gains."""
    return _check(name, spec(name)["gains"], overrides, where, field)


def check_relations(name: str, overrides: Mapping[str, float], where: str | None = None,
                    field: str = "gains") -> None:
    """The relations between gains (``controllers.json`` ``gain_rules``, the ones the C init
    checks) for the defaults with ``overrides``; GainError naming ``where`` and ``field``."""
    full = {g["name"]: float(g["default"]) for g in spec(name)["gains"]} | dict(overrides)
    problems = gain_rules.check(name, full)
    if problems:
        raise GainError((f"{where}: " if where else "") + f"{field}: " + "; ".join(problems))


def _check(name: str, records: Sequence[Mapping[str, Any]], overrides: Mapping[str, Any],
           where: str | None, field: str) -> dict[str, float]:
    layout = {g["name"]: g for g in records}
    problems = []
    out = {}
    for k, v in overrides.items():
        f = f"{field}.{key(k)}"
        g = layout.get(k)
        if g is None:
            problems.append(describe(None, f, v, f"not a gain of {name}; {did_you_mean(k, layout)}"
                                     f"gains: {', '.join(layout)}"))
        elif g.get("derived"):
            problems.append(describe(None, f, v, f"{name} computes it from its weights and "
                                     "model; set those instead"))
        elif k == PERIOD_GAIN:
            problems.append(describe(None, f, v, f"{name}'s update period is the simulation's "
                                     "control period: set simulation.dt instead"))
        else:
            num = Number(str(g["unit"]), gt=0.0 if g["positive"] else None)
            try:
                out[k] = num.check(v, Loc(None, f, GainError))
            except GainError as err:
                problems.append(str(err))
    if problems:
        raise GainError((f"{where}: " if where else "") + "; ".join(problems))
    return out


@dataclass(frozen=True)
class Controller:
    """A generated controller: its CasADi function and layouts."""

    name: str  # as generated: "smc" (sliding mode), "fbfn" (adaptive), "fbfn_r9", ...
    function: ca.Function
    gain_names: tuple[str, ...]
    gain_defaults: tuple[float, ...]
    gain_positive: tuple[str, ...]
    diag_names: tuple[str, ...]
    n_theta: int
    theta_names: tuple[str, ...] = ()
    gain_units: tuple[str, ...] = ()
    #: gains computed from the others and the model parameters p (the LQR's K): (values, p)
    #: -> {name: value}
    design: Callable[[Mapping[str, float], np.ndarray], Mapping[str, float]] | None = None
    derived_gains: tuple[str, ...] = ()

    @property
    def adaptive(self) -> bool:
        return self.n_theta > 0

    def theta_index(self, group: str) -> np.ndarray:
        """Positions in theta of one group of adaptive parameters (``W_p``, ``c_p``, ...,
        ``controllers.json`` ``theta_names``)."""
        idx = [i for i, n in enumerate(self.theta_names) if n.split("[", 1)[0] == group]
        if not idx:
            groups = sorted({n.split("[", 1)[0] for n in self.theta_names})
            raise KeyError(f"{self.name} has no theta group {group!r}; groups: {groups}")
        return np.array(idx)

    def step_sx(self, x: Any, ref: Any, p: Any, gains: Any, theta: Any) -> tuple[Any, Any, Any]:
        """(u, theta_next, diag) as CasADi expressions of the arguments."""
        if self.adaptive:
            u, theta_next, diag = self.function(x, ref, p, gains, theta)
            return u, theta_next, diag
        u, diag = self.function(x, ref, p, gains)
        return u, theta, diag

    def step(self, x: np.ndarray, ref: np.ndarray, p: np.ndarray, gains: np.ndarray,
             theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One numeric evaluation: (u (n_input,), theta_next (n_theta,), diag (n_diag,))."""
        th = np.zeros(0) if theta is None else np.asarray(theta, dtype=float)
        out = self.step_sx(x, ref, p, gains, th)
        return tuple(np.asarray(o, dtype=float).ravel() for o in out)  # type: ignore[return-value]

    def gains(self, overrides: Mapping[str, float] | None = None,
              dt: float | None = None, p: np.ndarray | None = None) -> np.ndarray:
        """The default gains (the paper's where it gives them) with named overrides; ``dt``
        [s], the control period, sets ``PERIOD_GAIN`` of an adaptive controller; ``p`` (the
        controller's model parameters, default Table I) those a controller designs (the
        LQR's K)."""
        vals = dict(zip(self.gain_names, self.gain_defaults, strict=True))
        units = self.gain_units or ("",) * len(self.gain_names)
        records = [{"name": n, "unit": u, "positive": n in self.gain_positive,
                    "derived": n in self.derived_gains}
                   for n, u in zip(self.gain_names, units, strict=True)]
        vals.update(_check(self.name, records, overrides or {}, None, "gains"))
        if dt is not None and PERIOD_GAIN in vals:
            vals[PERIOD_GAIN] = float(dt)
        if self.design is not None:
            try:
                with np.errstate(all="ignore"):
                    designed = self.design(vals, table_i().vector() if p is None
                                           else np.asarray(p))
            except np.linalg.LinAlgError:  # e.g. weights of 1e29: no finite solution
                designed = {}
            if not designed or not np.all(np.isfinite(list(designed.values()))):
                raise GainError(f"{self.name} gains: its design has no stabilising solution "
                                "with these weights and model parameters")
            vals.update(designed)
        problems = gain_rules.check(self.name, vals)  # relations, as the C init checks them
        if problems:
            raise GainError(f"{self.name} gains: " + "; ".join(problems))
        return np.array([vals[n] for n in self.gain_names])

    def learning_rates(self) -> dict[str, float]:
        """The update laws' learning rates (gains ``lambda_*``) at their defaults."""
        return {n: v for n, v in zip(self.gain_names, self.gain_defaults, strict=True)
                if n.startswith("lambda_")}


def initial_theta(ctl: Controller) -> np.ndarray:
    """The adaptive controller's initial parameters, as generated (controllers.json)."""
    return np.asarray(spec(ctl.name)["theta0"], dtype=float)


@cache
def load(name: str = DEFAULT) -> Controller:
    """A controller by name: "smc", "fbfn" (or a rule-count variant "fbfn_r9"), "lqr"."""
    s = spec(name)

    runtime = name == lqr.NAME
    return Controller(
        name=name,
        function=lqr.function() if runtime else artifacts.function(name),
        gain_names=tuple(g["name"] for g in s["gains"]),
        gain_defaults=tuple(float(g["default"]) for g in s["gains"]),
        gain_positive=tuple(g["name"] for g in s["gains"] if g["positive"]),
        diag_names=tuple(s["diag"]),
        n_theta=int(s.get("n_theta", 0)),
        theta_names=tuple(s.get("theta_names", ())),
        gain_units=tuple(str(g["unit"]) for g in s["gains"]),
        design=lqr.design if runtime else None,
        derived_gains=tuple(g["name"] for g in s["gains"] if g.get("derived")),
    )

"""Running a scenario: the closed loop it describes, with the controller it names, or a
variant of it (options of the one controller: its model, its gains, its rule count).

A variant is written ``<controller>[:<option>=<value>,...]`` everywhere (study files, the
CLI, result tables): ``smc``, ``smc:model=plant`` (the controller told the plant's true
parameters, payload events included), ``fbfn:nominal_weight=1`` (a gain), ``fbfn:rules=9`` (the
generated rule-count variant), ``:gains=paper`` (the scenario's own controller with the
generated default gains instead of the scenario's), ``fbfn:rates=invariant`` (the
robot-invariant learning rates, the scenario's ``rho``). An empty controller name is the
scenario's.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .control import controllers
from .core import artifacts
from .core.errors import InputError, describe, did_you_mean, one_of
from .core.schema import Loc, Number
from .estimation.sensors import SensorErrors, draw_errors
from .results import metrics
from .results.result import Result, RunInfo
from .scenario import feasibility
from .scenario.scenarios import Scenario
from .scenario.scenarios import load as load_scenario
from .sim import faults
from .sim.dither import Dither
from .sim.loop import THETA_EVERY, ClosedLoop, Sensing
from .target.pil_loop import FirmwareLoop

MODELS = ("nominal", "plant")
OPTIONS = ("model", "rules", "gains", "rates")  # and any gain name
RATE_CHOICES = ("printed", "invariant")


def parse_value(text: str) -> Any:
    """A TOML value (``1e-3``, ``true``, ``"x"``, ``[1, 2]``); a bare word is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text and all(c.isalnum() or c in "_-./" for c in text):
            return text
        raise InputError(f"{text!r} is not a TOML value (a number, true/false, \"text\", "
                         "[list] or {table})") from None


#: Options of a variant that take one of a few values: option -> (field, the values).
_CHOICES: dict[str, tuple[str, tuple[str, ...]]] = {
    "model": ("model", MODELS),
    "rates": ("rates", RATE_CHOICES),
}


@dataclass(frozen=True)
class Variant:
    """A controller configuration: the one controller name with options."""

    controller: str | None = None  # None: the scenario's [controller] kind
    model: str = "nominal"  # "nominal": the scenario's controller.parameters; "plant": the truth
    rules: int | None = None  # rules per network (a generated variant); None: as generated
    paper_gains: bool = False  # ignore the scenario's gain overrides
    gains: tuple[tuple[str, float], ...] = ()  # gain overrides on top
    rates: str | None = None  # an adaptive controller's rates; None: the scenario's

    @property
    def options(self) -> str:
        """``"model=plant,nominal_weight=1"``: the options as written."""
        opts = [f"model={self.model}"] if self.model != "nominal" else []
        opts += [f"rules={self.rules}"] if self.rules is not None else []
        opts += ["gains=paper"] if self.paper_gains else []
        opts += [f"rates={self.rates}"] if self.rates is not None else []
        opts += [f"{k}={_number(v)}" for k, v in self.gains]
        return ",".join(opts)

    @property
    def label(self) -> str:
        """``"<controller>[:<options>]"``, the one way a variant is written."""
        return (self.controller or "") + (f":{self.options}" if self.options else "")

    @classmethod
    def parse(cls, text: str, where: str | None = None, field: str = "variant") -> Variant:
        """A variant from its label; InputError naming ``where``/``field`` otherwise."""
        if isinstance(text, Variant):
            return text
        if not isinstance(text, str):
            raise InputError(describe(where, field, text, "must be a string "
                                      "'<controller>[:<option>=<value>,...]'"))
        name, _, rest = text.partition(":")
        kinds = controllers.kinds()
        if name and name not in kinds:
            raise InputError(describe(where, field, text, (
                f"unknown controller {name!r}; {did_you_mean(name, kinds)}"
                f"controllers: {one_of(kinds)}")))
        kw: dict[str, Any] = {"controller": name or None}
        gains: dict[str, float] = {}
        for item in filter(None, rest.split(",")):
            key, eq, raw = item.partition("=")
            if not eq or not key:
                raise InputError(describe(where, field, text, (
                    f"option {item!r} is not <option>=<value>; options: {', '.join(OPTIONS)} "
                    "or a gain name")))
            try:
                value = parse_value(raw)
            except InputError as err:
                raise InputError(describe(where, field, text, str(err))) from None
            if key in _CHOICES:
                attr, choices = _CHOICES[key]
                if value not in choices:
                    raise InputError(describe(where, field, text,
                                              f"{key} must be {one_of(choices)}"))
                kw[attr] = value
            elif key == "rules":
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise InputError(describe(where, field, text,
                                              "rules must be a positive integer"))
                kw["rules"] = value
            elif key == "gains":
                if value != "paper":
                    raise InputError(describe(where, field, text, "gains must be 'paper'"))
                kw["paper_gains"] = True
            else:
                gains[key] = value
        if gains:
            try:
                if name:
                    gains = controllers.check_gains(name, gains)
                else:  # the scenario's controller: its gain names are checked when run
                    gains = {k: Number().check(g, Loc(None, f"gains.{k}"))
                             for k, g in gains.items()}
            except InputError as err:
                raise InputError(describe(where, field, text, str(err))) from None
        if kw.get("rules") is not None:
            try:
                controllers.with_rules(name or controllers.DEFAULT, kw["rules"])
            except InputError as err:
                raise InputError(describe(where, field, text, str(err))) from None
        return cls(**kw, gains=tuple(sorted(gains.items())))


def _number(v: float) -> str:
    """The shortest text that reads back as ``v``."""
    text = f"{v:g}"
    return text if float(text) == v else repr(v)


def _variant(v: Variant | str | None) -> Variant:
    return Variant() if v is None else Variant.parse(v) if isinstance(v, str) else v


def resolve(sc: Scenario, variant: Variant | str | None = None) -> tuple[str, str]:
    """(generated controller name, kind) that ``variant`` runs on ``sc``."""
    v = _variant(variant)
    kind = v.controller or sc.controller_kind
    return controllers.with_rules(kind, v.rules), kind


def gains_for(sc: Scenario, variant: Variant | str | None = None,
              extra: Mapping[str, float] | None = None) -> np.ndarray:
    """The gain vector of a run: the generated defaults (the paper's), the scenario's
    overrides unless ``paper_gains`` (for a controller of another kind, those of its gains it
    has: the kinematic gains), the variant's, then ``extra``; the adaptive controllers' update
    period is the scenario's dt; a designed controller (the LQR) is designed on the
    controller's model (the plant's for ``model=plant``)."""
    v = _variant(variant)
    name, kind = resolve(sc, v)
    ctl = controllers.load(name)
    own = {} if v.paper_gains else dict(sc.gains)
    if kind != sc.controller_kind:
        own = {k: g for k, g in own.items() if k in ctl.gain_names}
    overrides = {**own, **dict(v.gains), **(extra or {})}
    p = sc.plant.vector() if v.model == "plant" else sc.controller_params.vector()
    g = ctl.gains(overrides, dt=sc.sim.dt, p=p)
    if ctl.adaptive and (v.rates or sc.rates) == "invariant":
        g = invariant_rates(ctl, g, p, sc.rho, keep=set(overrides))[0]
    return g


def invariant_rates(ctl: controllers.Controller, g: np.ndarray, p: np.ndarray, rho: float,
                    keep: set[str] | frozenset[str] = frozenset()
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(gains, theta0) of the robot-invariant learning rates: the six lambda from
    rho (1/s^2) by the generated ``fbfn_rates`` on the controller's model p (lambda_W = rho /
    Delta_0^2, lambda_c = lambda_omega = rho / a^2), and the initial weights in units of the
    networks' output scale F = a / |Delta_0| (``learning_rates.json`` proposal: the paper's W0
    on Table I's robot). Gains named in ``keep`` (given explicitly) stay as they are."""
    rates = artifacts.load_json("learning_rates.json")
    lambdas = rates["lambda_names"]
    lam, scales = (np.asarray(o).ravel() for o in
                   artifacts.function("fbfn_rates")(p, g, np.full(len(lambdas), rho)))
    g = g.copy()
    for name, value in zip(lambdas, lam, strict=True):
        if name not in keep:
            g[ctl.gain_names.index(name)] = value
    in_f = rates["proposal"]["initial_weights_in_F"]
    scale = dict(zip(rates["scale_names"], scales, strict=True))
    theta0 = controllers.initial_theta(ctl).copy()
    for net in ("p", "y"):
        f = scale[f"F_{net}"]
        idx = ctl.theta_index(f"W_{net}")
        theta0[idx] = float(in_f[net]) * f * np.sign(theta0[idx])
    return g, theta0


def check_feasible(sc: Scenario, ref: np.ndarray | None = None) -> None:
    """Refuse (``feasibility.FeasibilityError``) a scenario whose reference needs more steady
    tilt or wheel torque than its plant has (``runtime.feasibility``)."""
    ref = sc.reference_samples() if ref is None else ref
    sched = sc.plant_schedule()
    p = sched if sched.ndim == 1 else sched[0]
    feasibility.check(ref, sc.times(), p, sc.sim.torque_limit,
                      where=f"{sc.origins.get('reference', sc.source)}: reference",
                      locate=lambda k: sc.reference.locate(ref[k]))


def _adaptation(res: Any, ctl: controllers.Controller) -> dict[str, float]:
    """How far the adaptive parameters moved: all of them and the weights (``W_*``)."""
    d = res.theta[-1] - res.theta[0]
    groups = dict.fromkeys(n.split("[", 1)[0] for n in ctl.theta_names)
    w = np.concatenate([ctl.theta_index(g) for g in groups if g.startswith("W_")])
    return {"theta_max_abs_change": float(np.max(np.abs(d))),
            "weights_max_abs_change": float(np.max(np.abs(d[w])))}


def sensing_for(sc: Scenario) -> Sensing | None:
    """The measured loop of a scenario (its [sensors] and [estimator]), or None when it has
    no [sensors] (the controller sees the true state)."""
    if sc.sensors is None:
        return None
    odo = sc.controller_params.odometry
    track = bool((sc.settings.get("estimator") or {}).get("track", False))
    if odo is None or sc.estimator == "ideal":
        return Sensing(sc.sensors, sc.estimator, track=track)
    # the controller's robot file has [odometry]: the estimator's odometry uses it
    p = sc.controller_params
    return Sensing(sc.sensors, sc.estimator,
                   tuple(sorted(odo.overrides(p.names, p.vector()).items())), track=track)


def _dither(sc: Scenario) -> Dither | None:
    """The torque dither stage's block of the scenario's reference ([reference] dither, the
    multisine's), or None; every backend has the stage (``sbtwr.sim.dither``)."""
    if not getattr(sc.reference, "has_dither", False):
        return None
    return sc.reference.dither_stage(sc.sim.dt)


def _loop(sc: Scenario, ctl: controllers.Controller, inputs: tuple[Any, ...],
          theta_every: int, backend: str, xhat0: np.ndarray | None,
          errors: SensorErrors | None) -> tuple[Any, Any]:
    """(SimResult, the firmware's run or None) of the scenario on ``backend``; inputs =
    (ref, p_ctrl, gains, theta0). Every backend takes every fault: the host backend as the
    fault columns of its errors (``faults.host_errors``), the firmware backends (sil, pil)
    as changed samples and flags (``faults.Injector``)."""
    ref, pc, g, theta0 = inputs
    sensing = sensing_for(sc)
    if sc.faults and sensing is None:
        raise InputError(f"{sc.source}: [[faults]] act on the sensors and the firmware: the "
                         "scenario needs a [sensors] section")
    if sc.faults and backend == "host" and sensing is not None:
        drawn = errors or draw_errors(sensing.spec, len(ref) - 1, sc.sim.dt)
        errors = SensorErrors(faults.host_errors(sc.faults, drawn.table, sc.sim.dt))
    measured = {} if sensing is None else {"xhat0": xhat0, "errors": errors}
    dither = _dither(sc)
    if backend == "host":
        return ClosedLoop(ctl, sc.sim, sensing, faults=bool(sc.faults),
                          dither=dither is not None).run(
            sc.x0, ref, sc.plant_schedule(), pc, g, theta0, theta_every=theta_every,
            drive=sc.drive, wheels=sc.wheels, dither=dither, **measured), None
    if sensing is not None and sensing.track:  # the firmware has no track stage (yet)
        raise InputError(f"{sc.source}: estimator.track = true runs on the host backend only "
                         f"(and in sbtwr.host_c.sil.SilLoop); backend = {backend!r}")
    if sc.wheels is not None:
        raise InputError(f"{sc.source}: plant.wheels: unequal wheels run on the host backend "
                         f"only (the firmware loops' C plant has equal wheels); backend = "
                         f"{backend!r}")
    run = FirmwareLoop(ctl.name, sc.sim, sensing, backend, sc.faults,
                       dither=dither is not None).run_firmware(
        sc.x0, ref, sc.plant_schedule(), pc, g, theta0, theta_every, drive=sc.drive,
        dither=dither, **measured)
    return run.sim, run


def run_scenario(scenario: Scenario | str | Path | Mapping[str, Any],
                 variant: Variant | str | None = None, *,
                 gains: Mapping[str, float] | None = None, theta_every: int = THETA_EVERY,
                 allow_infeasible: bool = False, xhat0: np.ndarray | None = None,
                 errors: SensorErrors | None = None,
                 reference: np.ndarray | None = None, backend: str | None = None) -> Result:
    """Simulate a scenario.

    Parameters
    ----------
    scenario : Scenario, str, Path or mapping
        A loaded scenario, or what ``sbtwr.load_scenario`` takes.
    variant : Variant or str, optional
        The controller and its options (``"fbfn"``, ``"fbfn:nominal_weight=1"``,
        ``"smc:model=plant"``, ``":gains=paper"``); default: the scenario's controller as the
        scenario configures it.
    gains : mapping, optional
        Gain overrides on top of everything else (name -> value, in the gains' units).
    theta_every : int
        Log the adaptive parameters every this many control periods.
    allow_infeasible : bool
        Run even if the reference needs more steady tilt or torque than the plant has
        (``check_feasible``; also ``[reference] allow_infeasible = true``).
    xhat0 : ndarray, optional
        A scenario with [sensors]: the estimator's initial estimate (n_state,), default x0.
    errors : SensorErrors, optional
        A scenario with [sensors]: the run's sensor errors, default drawn from its seed.
    reference : ndarray, optional
        ``scenario.reference_samples()`` if the caller has it already (a batch of runs of one
        scenario samples its reference once, ``studies.batch``); default: sampled here.
    backend : str, optional
        "host", "sil" or "pil" (``sbtwr.sim.faults.BACKENDS``); default the scenario's
        [simulation] backend. "sil" and "pil" run the firmware (``sbtwr.target.pil_loop``);
        its run (profile, events) is ``Result.firmware``.

    Raises
    ------
    InputError
        A bad variant or gain; ``feasibility.FeasibilityError`` for an infeasible reference.

    Returns
    -------
    Result
        Time series ``t`` (n+1,) [s], ``x`` (n+1, n_state), ``u`` (n, n_input) [N m], ``ref``
        (n+1, n_ref), ``diag`` (n, n_diag); ``metrics``, ``targets``, ``verdict``.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    v = _variant(variant)
    name, _ = resolve(sc, v)
    ctl = controllers.load(name)
    g = gains_for(sc, v, gains)
    pc = sc.plant_schedule() if v.model == "plant" else sc.controller_params.vector()
    theta0 = controllers.initial_theta(ctl) if ctl.adaptive else None
    if ctl.adaptive and (v.rates or sc.rates) == "invariant":
        theta0 = invariant_rates(ctl, g, pc if pc.ndim == 1 else pc[0], sc.rho)[1]
    ref = sc.reference_samples() if reference is None else reference
    if not (allow_infeasible or sc.reference.allow_infeasible):
        check_feasible(sc, ref)
    res, firmware = _loop(sc, ctl, (ref, pc, g, theta0), theta_every, backend or sc.backend,
                          xhat0, errors)
    m = metrics.metrics(res, sc.sim.dt)
    if res.theta is not None:
        m.update(_adaptation(res, ctl))
    checked = metrics.check_targets(m, dict(sc.targets))
    overridden = bool(sc.gains) and not v.paper_gains and bool(
        set(dict(sc.gains)) & set(ctl.gain_names))
    label = v.label if v.controller else (sc.controller_kind + v.label)
    return Result(scenario=sc, controller=name, variant=label,
                  gains=dict(zip(ctl.gain_names, map(float, g), strict=True)),
                  gain_set="scenario" if overridden else "paper" if ctl.design is None
                  else "default", metrics=m, targets=checked,
                  verdict=metrics.verdict(m, checked), sim=res,
                  info=RunInfo.of(sc, ctl.theta_names), firmware=firmware)

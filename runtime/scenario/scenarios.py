"""Scenarios are data: TOML files (``runtime/scenario/bundled/*.toml`` or a user's own) or mappings.

A scenario gives the reference, the duration, the initial state, the plant (parameter set,
scalings, friction, timed parameter events), the controller (kind, its nominal model, gain
overrides), the simulation settings and the targets a run must meet. ``load`` checks all of it
against ``spec()`` (a declarative ``schema.Table``; a new section is a new entry there) with
errors that name the file, the field, the value and what is allowed. A scenario may name a
``base`` scenario that it changes, and ``load(..., changes={"simulation.dt": 0.002})`` (the
CLI's ``--set``) changes fields before the check. See ``runtime/scenario/bundled/README.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..control import controllers
from ..core import layout
from ..core.errors import InputError, combined, describe, one_line
from ..core.schema import (
    Loc,
    path_kind,
)
from ..core.toml_lines import file_of
from ..estimation import sensors as sensing
from ..results import metrics
from ..robot import motors as motor_tables
from ..robot import odometry as odometry_mod
from ..robot import params
from ..robot.params import ParameterError, ParameterSet
from ..sim import faults
from ..sim.loop import MotorDrive, SimConfig
from .documents import (
    SCENARIO_DIR,
    ScenarioError,
    apply_changes,
    available,
    read_document,
    resolve,
    with_base,
)
from .references import Reference, ReferenceSpecError, make_reference
from .spec import DEFAULT_RATES, LOG_ALL_UP_TO, LOG_EVERY_LONG, rho_default, spec

#: The longest run a scenario may ask for, in control periods (the time series of one run are
#: held in memory: about 200 bytes per period with the adaptive controller's diagnostics).
MAX_STEPS = 5_000_000
#: Where values given by ``load(changes=...)`` come from, in error messages.
CHANGES = "changes"

#: Loading and resolving scenarios, and the names kept from before the split into documents.py
#: and spec.py (callers use them as ``scenarios.<name>``).
__all__ = ["SCENARIO_DIR", "Event", "Scenario", "ScenarioError", "available", "load", "resolve",
           "spec"]


@dataclass(frozen=True)
class Event:
    """From time ``t`` [s] on, the plant's parameters are the base set scaled by ``scale``."""

    t: float
    scale: tuple[tuple[str, float], ...]


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario. Change it with ``updated`` (checked like the file) or, for
    already-validated objects, ``with_changes``."""

    name: str
    description: str
    source: str
    duration: float  # [s]
    reference: Reference
    x0: np.ndarray  # (n_state,)
    plant: ParameterSet
    plant_events: tuple[Event, ...]
    controller_kind: str
    controller_params: ParameterSet
    gains: tuple[tuple[str, float], ...]
    sim: SimConfig
    targets: tuple[tuple[str, float], ...] = ()
    #: voltage output (``sim.output``): the plant's and the controller's motors, the supply
    drive: MotorDrive | None = None
    #: fbfn's learning rates: "printed" or "invariant" (with ``rho``, 1/s^2)
    rates: str = DEFAULT_RATES
    rho: float = field(default_factory=lambda: rho_default())
    #: every section as checked by ``spec()`` (defaults filled in)
    settings: Mapping[str, Any] = field(default_factory=dict)
    #: the document it was loaded from (``base`` merged in) and where each field came from
    document: Mapping[str, Any] = field(default_factory=dict, repr=False)
    origins: Mapping[str, str] = field(default_factory=dict, repr=False)
    #: [sensors] (``runtime.sensing``); None: the controller sees the true state at once
    sensors: sensing.SensorSpec | None = None
    #: [estimator] kind (``sensing.ESTIMATOR_KINDS``): "ideal" without [sensors]
    estimator: str = "ideal"
    #: [plant] wheels: the plant's radii (R_right, R_left) [m] when they differ (``sim.wheels``
    #: is then set); None: both the plant's R
    wheels: tuple[float, float] | None = None
    #: [[faults]] (``sbtwr.sim.faults``) and [simulation] backend
    faults: tuple[faults.Fault, ...] = ()
    backend: str = "host"

    @property
    def friction(self) -> float:
        """Viscous friction per wheel [N m s/rad] (``sim.friction``)."""
        return self.sim.friction

    @property
    def log_every(self) -> int:
        """The stored series keep every N-th sample: ``[simulation] log_every``, by default 1
        up to ``LOG_ALL_UP_TO`` s of simulated time and ``LOG_EVERY_LONG`` beyond."""
        given = self.settings.get("simulation", {}).get("log_every")
        if given is not None:
            return int(given)
        return 1 if self.duration <= LOG_ALL_UP_TO else LOG_EVERY_LONG

    @property
    def steps(self) -> int:
        return round(self.duration / self.sim.dt)

    def times(self) -> np.ndarray:
        """Sample times t_k = k dt, k = 0..steps [s]."""
        return np.arange(self.steps + 1) * self.sim.dt

    def reference_samples(self) -> np.ndarray:
        """(steps + 1, n_ref) reference rows; ScenarioError if the reference is not finite."""
        t = self.times()
        with np.errstate(all="ignore"):
            ref = self.reference.sample(t)
        bad = ~np.all(np.isfinite(ref), axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            raise ScenarioError(describe(self.origins.get("reference", self.source),
                                         "reference", dict(self.reference.spec),
                                         f"is not finite at t = {t[k]:g} s"))
        return ref

    def plant_schedule(self) -> np.ndarray:
        """(n_params,) if the plant never changes, else (steps, n_params): p_plant over each
        period."""
        base = self.plant.vector()
        if not self.plant_events:
            return base
        t = self.times()[:-1]
        out = np.tile(base, (t.size, 1))
        for ev in sorted(self.plant_events, key=lambda e: e.t):
            changed = self.plant.scaled(dict(ev.scale)).vector()
            out[t >= ev.t - 1e-12] = changed
        return out

    def with_changes(self, **changes: Any) -> Scenario:
        """A copy with fields of this object replaced (e.g. ``plant=ParameterSet``); the
        duration and dt are checked again. To change what the file says, use ``updated``."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d.update(changes)
        out = Scenario(**d)
        _check_steps(out.duration, out.sim.dt, Loc("with_changes()", "", ScenarioError),
                     blame="dt" if "sim" in changes and "duration" not in changes
                     else "duration")
        return out

    def updated(self, changes: Mapping[str, Any], origin: str = CHANGES) -> Scenario:
        """This scenario's document with ``changes`` (dotted keys, ``{"simulation.dt": 0.002,
        "controller.gains.k1": 1.0}``, or nested tables), checked again like a file; errors
        name ``origin`` for the changed fields."""
        return _build(dict(self.document), dict(self.origins), self.source, changes, origin)


def _check_steps(duration: float, dt: float, root: Loc, blame: str) -> None:
    """dt divides the duration into whole periods, and not too many of them; ``blame``
    ("dt" or "duration") is the field an error names."""
    steps = duration / dt
    if not steps <= MAX_STEPS:  # also inf
        raise root.child("duration").error(duration, (
            f"too long: {steps:.3g} control periods of {dt:g} s; at most {MAX_STEPS:,}"))
    if not abs(steps - round(steps)) <= 1e-9 * max(1.0, steps) or round(steps) < 1:
        if blame == "dt":
            raise root.child("simulation").child("dt").error(dt, (
                f"must divide duration = {duration:g} s into whole control periods "
                f"(it gives {steps:.6g})"))
        raise root.child("duration").error(duration, (
            f"must be a whole number of control periods, simulation.dt = {dt:g} s "
            f"(it gives {steps:.6g})"))


def _param_set(loc: Loc, spec_: str) -> ParameterSet:
    if spec_ == "table1":
        return params.table_i()
    path = Path(spec_)
    where = file_of(loc.source) if loc.source else None  # the file, without its line
    if not path.is_absolute() and where and path_kind(where) == "file":
        path = Path(where).parent / path
    if path_kind(path) != "file" and path_kind(motor_tables.ROBOT_DIR / f"{spec_}.toml") == "file":
        path = Path(spec_)  # a bundled robot's name (runtime/robot/robots/)
    try:
        return params.load(path)
    except ParameterError as err:  # each of the file's problems on its own line
        raise combined([ScenarioError(describe(loc.source, loc.field, spec_, str(e)))
                        for e in getattr(err, "errors", [err])]) from None


def _drive(ct: Mapping[str, Any], pl: Mapping[str, Any], plant: ParameterSet,
           cparams: ParameterSet, coulomb_speed: float, ct_loc: Loc, pl_loc: Loc
           ) -> MotorDrive | None:
    """The motors of a voltage-output scenario (None for torque output); one-line errors when
    a parameter file has no [motors] or the plant's friction is given outside them."""
    if ct["output"] != "voltage":
        return None
    for what, pset in (("plant", plant), ("controller", cparams)):
        if pset.motors is None:
            raise ct_loc.child("output").error("voltage", (
                f"needs a [motors] table in {what}.parameters = "
                f"{(pl if what == 'plant' else ct)['parameters']!r} (sbtwr.robot.motors; e.g. "
                "'hobby'), or output = 'torque'"))
    if pl["friction"]:
        raise pl_loc.child("friction").error(pl["friction"], (
            "with controller.output = 'voltage' the gearbox friction is the plant's [motors] "
            "viscous and coulomb"))
    assert plant.motors is not None and cparams.motors is not None
    mp = plant.motors.vector()
    mc = cparams.motors.vector()
    names = [str(r["name"]) for r in motor_tables.layout()]
    k = names.index("coulomb_speed")
    mp[k] = mc[k] = coulomb_speed
    supply = ct["supply"] if ct["supply"] is not None else plant.motors["voltage_max"]
    return MotorDrive(mp, mc, float(supply), float(ct["friction_compensation"]))


def _offset_state(off: Mapping[str, float], reference: Reference, loc: Loc) -> np.ndarray:
    """At rest, displaced from the reference's initial pose: along its heading, to its left
    (lateral > 0) and turned by ``heading`` (counter-clockwise > 0)."""
    s, r = layout.state(), layout.reference()
    with np.errstate(all="ignore"):
        ref0 = reference.sample(0.0)
        xr, yr, thr = (ref0[r.index(k)] for k in ("x_r", "y_r", "theta_r"))
        c, s_ = np.cos(thr), np.sin(thr)
        x0 = np.zeros(len(s))
        x0[s.index("x")] = xr + off["along"] * c - off["lateral"] * s_
        x0[s.index("y")] = yr + off["along"] * s_ + off["lateral"] * c
        x0[s.index("theta")] = thr + off["heading"]
    if not np.all(np.isfinite(x0)):
        raise loc.error(dict(off), "gives a non-finite initial state (the reference's start "
                                   "or the offset is too large)")
    return x0


def _reference(raw: Mapping[str, Any], loc: Loc, base_dir: Path,
               model: ParameterSet) -> Reference:
    try:
        with np.errstate(all="ignore"):
            return make_reference(raw, base_dir=base_dir, params=model.vector())
    except ReferenceSpecError as err:
        text = one_line(str(err))
        # the origin of the key the message names ("reference: radius = -2 ..."): the user's
        # file, --set, or the base it was inherited from; else the table's
        words = text.removeprefix("reference: ").split(" ")
        named = words[2].rstrip(",") if words[:2] == ["unknown", "key(s)"] else words[0]
        where = loc.child(named).source if named in raw else loc.source
        raise ScenarioError(f"{where}: {text}") from None
    except (TypeError, ValueError, ArithmeticError) as err:
        # a value references.py / paths.py does not expect (found by the property test):
        # still one line, naming the table
        raise loc.error(raw, one_line(f"invalid ({type(err).__name__}: {err})")) from None


def _scaled(base: ParameterSet, factors: Mapping[str, float], loc: Loc) -> ParameterSet:
    try:
        return base.scaled(factors, where=loc.source, field=loc.field)
    except ParameterError as err:
        raise ScenarioError(str(err)) from None


def _plant_geometry(plant: ParameterSet, pl: Mapping[str, Any], loc: Loc
                    ) -> tuple[ParameterSet, tuple[float, float] | None]:
    """[plant] wheels and half_track over the (scaled) parameters: b = half_track, R = the
    wheels' mean; the radii (right, left) when they differ (the plant then rolls on them,
    ``derive/model/wheels.py``), else None."""
    changes = {}
    if pl["half_track"] is not None:
        changes["b"] = pl["half_track"]
    w = pl["wheels"]
    if w is not None:
        changes["R"] = (w["right"] + w["left"]) / 2
    if changes:
        try:
            plant = plant.replace(**changes)
        except ParameterError as err:
            raise ScenarioError(f"{loc.source}: [{loc.field}]: {one_line(str(err))}") from None
    if w is None or w["right"] == w["left"]:
        return plant, None
    return plant, (float(w["right"]), float(w["left"]))


def _initial_state(ini: Mapping[str, Any], raw: Any, loc: Loc, reference: Reference
                   ) -> np.ndarray:
    """x0 from ``[initial]``: the state as given, or at rest offset from the reference start."""
    if ini["state"] is not None and ini["offset"] is not None:
        raise loc.error(raw, "give state or offset, not both")
    if ini["state"] is not None:
        return np.array(ini["state"], dtype=float)
    off = ini["offset"] or {"along": 0.0, "lateral": 0.0, "heading": 0.0}
    return _offset_state(off, reference, loc.child("offset"))


def _checked_gains(kind: str, given: Mapping[str, Any], loc: Loc) -> dict[str, float]:
    """The gain overrides, each checked where it came from, then their relations."""
    gains: dict[str, float] = {}
    for k, v in given.items():  # one by one: each names where it came from
        try:
            gains.update(controllers.check_gains(kind, {k: v}, loc.child(k).source, loc.field))
        except InputError as err:
            raise ScenarioError(str(err)) from None
    try:
        controllers.check_relations(kind, gains, loc.source, loc.field)
    except InputError as err:
        raise ScenarioError(str(err)) from None
    return gains


def _build(doc: dict[str, Any], origins: dict[str, str], source: str,
           changes: Mapping[str, Any] | None, origin: str) -> Scenario:
    if changes:
        apply_changes(doc, origins, changes, origin)
    root = Loc(source, "", ScenarioError, origins)
    s = spec().check(doc, root)
    pl, ct = s["plant"], s["controller"]

    pl_loc = root.child("plant")
    plant = _scaled(_param_set(pl_loc.child("parameters"), pl["parameters"]), pl["scale"],
                    pl_loc.child("scale"))
    plant, wheels = _plant_geometry(plant, pl, pl_loc)
    events = []
    for i, ev in enumerate(pl["events"]):
        ev_loc = pl_loc.child("events").child(i)
        _scaled(plant, ev["scale"], ev_loc.child("scale"))  # checks the changed set now
        events.append(Event(ev["t"], tuple(sorted(ev["scale"].items()))))

    ct_loc = root.child("controller")
    kind = ct["kind"]
    cparams = _scaled(_param_set(ct_loc.child("parameters"), ct["parameters"]), ct["scale"],
                      ct_loc.child("scale"))
    if ct["odometry"] is not None:  # over the parameter file's [odometry]
        cparams = cparams.with_odometry(odometry_mod.Odometry(**ct["odometry"]))
    # after the parameters: a waypoint path's default a_max follows from the model; a path's
    # file is found beside the scenario file being loaded
    base_dir = Path(source).parent if path_kind(source) == "file" else Path.cwd()
    reference = _reference(s["reference"], root.child("reference"), base_dir, cparams)

    x0 = _initial_state(s["initial"], doc.get("initial"), root.child("initial"), reference)
    gains = _checked_gains(kind, ct["gains"], ct_loc.child("gains"))

    sm = s["simulation"]
    drive = _drive(ct, pl, plant, cparams, sm["coulomb_speed"], ct_loc, pl_loc)
    sim = SimConfig(dt=sm["dt"], substeps=sm["substeps"], torque_limit=sm["torque_limit"],
                    fall_angle=sm["fall_angle"], friction=pl["friction"],
                    output=ct["output"],
                    inductive=drive is not None and plant.motors is not None
                    and plant.motors.inductive, wheels=wheels is not None)
    dt_given = "simulation.dt" in origins
    changed_duration = changes is not None and "duration" in changes
    _check_steps(s["duration"], sim.dt, root,
                 "dt" if dt_given and not changed_duration else "duration")
    sensors = sensing.build(s["sensors"])
    sensing.check_section(sensors, sim.dt, sim.substeps, sim.voltage, root.child("sensors"))
    estimator = sensing.estimator_kind(s["estimator"], sensors, root.child("estimator"))
    if sensors is None:
        for k in s["targets"]:
            if k in metrics.MEASURED_METRICS:
                raise root.child("targets").child(k).error(
                    s["targets"][k], "a metric of the estimate: needs a [sensors] section")
    name = s["name"] if s["name"] is not None else (
        Path(source).stem if Path(source).suffix == ".toml" else "scenario")
    return Scenario(
        name=name,
        description=s["description"],
        source=source,
        duration=s["duration"],
        reference=reference,
        x0=x0,
        plant=plant,
        plant_events=tuple(events),
        controller_kind=kind,
        controller_params=cparams,
        gains=tuple(sorted(gains.items())),
        sim=sim,
        targets=tuple(sorted(s["targets"].items())),
        drive=drive,
        rates=ct["rates"],
        rho=ct["rho"],
        settings=s,
        document=doc,
        origins=origins,
        sensors=sensors,
        estimator=estimator,
        wheels=wheels,
        faults=faults.build(s["faults"], root.child("faults")),
        backend=sm["backend"],
    )


def load(source: str | Path | Mapping[str, Any] | Scenario,
         changes: Mapping[str, Any] | None = None, *, origin: str = CHANGES) -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    source : str, Path, mapping or Scenario
        A bundled scenario's name (``sbtwr.scenario.scenarios.available()``), a TOML file, a mapping
        with the same content as a file (it may name a ``base``), or a loaded scenario.
    changes : mapping, optional
        Fields to change before the check, as dotted keys (``{"duration": 10.0,
        "simulation.dt": 0.002, "controller.gains.k1": 1.0}``) or nested tables.
    origin : str
        How errors name where ``changes`` came from (the CLI passes ``"--set"``).

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        (an ``InputError``) naming the file or origin, the field, the value and what is
        allowed.
    """
    if isinstance(source, Scenario):
        return source.updated(changes or {}, origin)
    if isinstance(source, Mapping):
        label = "<scenario mapping>"
        doc, origins = with_base(dict(source), label, Path.cwd(), ())
    else:
        path = resolve(source)
        label = str(path)
        doc, lines = read_document(path)
        doc, origins = with_base(doc, label, path.parent, (path.resolve(),), lines)
    return _build(doc, origins, label, changes, origin)


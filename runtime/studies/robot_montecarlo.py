"""The whole-robot Monte Carlo: sensors, estimator, motors and parameter spread together.

A study file (``runtime/studies/designs/robot.toml``, ``robot_spec()``) names measured
voltage-output
scenarios (a robot with [motors], [sensors], [estimator]), the controller variants and what is
drawn per run:

* every plant parameter of p (but those in ``montecarlo.EXCLUDED``: g, the gear ratio) scaled
  by an independent factor uniform in [1 - spread, 1 + spread] (the rotor inertia included; a
  draw that is no physical body is redrawn), or with its own spread (``spread_of``: a
  parameter the builder measures, e.g. the wheel radius); the controller and its estimator
  keep the scenario's nominal model;
* the IMU mount: the scenario's plus an offset uniform in +-``mount_offset`` per axis [m];
* the gyro and accelerometer biases: uniform in +-``gyro_bias`` [rad/s] and +-``accel_bias``
  [m/s^2] per axis;
* the sensor noise seed (white noise, bias walks, dropouts of the run).

Draw i of a study comes from ``numpy.random.default_rng([seed, i])``: the same for every
scenario and variant, independent of the number of runs and of the workers. A draw is a set of
scenario changes (``plant.scale``, ``sensors.seed``, ``sensors.imu.mount``, ...): the run loads
the scenario with them, and a failed draw is written as a scenario TOML with the same changes
over ``base`` = the scenario, so ``sbtwr simulate --scenario <file>`` replays it exactly.

Success: no fall and final true position error below ``success_error``. The rate is reported
with its Wilson score interval at 95 %; failures are classified (fell, non-finite, off track)
with the drawn values furthest from nominal. Runs go to local processes or, given a scheduler
address, to a Dask cluster (as ``runtime.montecarlo``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..calibration import simulated
from ..core import defaults
from ..core.errors import InputError
from ..core.schema import Array, Choice, Integer, Map, Number, Table, Text
from ..results import tables as report
from ..robot import params
from ..robot.params import ParameterError
from ..run import run_scenario
from ..scenario import scenarios
from ..scenario.feasibility import FeasibilityError
from . import study as study_files
from .batch import Shared, map_batches
from .montecarlo import EXCLUDED

#: z of the two-sided 95 % interval.
Z95 = 1.959963984540054


def robot_spec() -> Table:
    """What a whole-robot study file holds (``runtime/studies/designs/robot.toml``)."""
    return Table({
        "description": Text(default=""),
        "scenarios": Array(Text(nonempty=True), min_length=1,
                           help="measured voltage-output scenarios ([motors], [sensors])"),
        "variants": Array(Text(nonempty=True), min_length=1, help="controller variants"),
        "n": Integer(ge=1, help="draws per scenario (each run by every variant)"),
        "seed": Integer(default=0, ge=0, help="of the draws"),
        "success_error": Number("m", default=0.05, gt=0.0,
                                help="a run succeeds if it does not fall and ends closer"),
        "duration": Number("s", default=None, gt=0.0,
                           help="simulated time (default: each scenario's)"),
        "draw": Table({
            "spread": Number("1", default=0.3, ge=0.0, lt=1.0,
                             help="relative spread of every plant parameter"),
            "spread_of": Map(Number("1", ge=0.0, lt=1.0), keys=params.names,
                             what="parameter -> relative spread",
                             help="parameters drawn with another spread (e.g. a measured "
                                  "wheel radius)"),
            "mount_offset": Array(Number("m", ge=0.0), length=3, default=[0.0, 0.0, 0.0],
                                  help="IMU mount offset per body axis, uniform in +-"),
            "gyro_bias": Number("rad/s", default=0.0, ge=0.0,
                                help="gyro bias per axis, uniform in +-"),
            "accel_bias": Number("m/s^2", default=0.0, ge=0.0,
                                 help="accelerometer bias per axis, uniform in +-"),
            "wheels": Number("1", default=0.0, ge=0.0, lt=1.0,
                             help="unequal wheels: each wheel's radius the drawn R times a "
                                  "factor uniform in 1 +- wheels ([plant] wheels)"),
        }, help="what is drawn per run"),
        "calibration": Table({
            "runs": Integer(default=5, ge=1, help="UMBmark runs each way"),
            "rounds": Integer(default=2, ge=1,
                              help="UMBmark rounds, each driven on the last one's result"),
            "straight_runs": Integer(default=3, ge=1,
                                     help="straight runs per round, their scales averaged "
                                          "(sbtwr calibrate distance --runs)"),
            "tape": Number("m", default=0.002, ge=0.0,
                           help="standard deviation of a tape reading per coordinate"),
            "side": Number("m", default=2.0, gt=0.0, help="UMBmark's square"),
            "length": Number("m", default=2.0, gt=0.0, help="the straight run"),
            "gyro": Choice(("on", "off"), default="on",
                           help="fuse the gyro's track estimate over the squares"),
        }, default=None, help="each draw calibrates its odometry first, as a builder "
                              "would (runtime/calibration/simulated.py); absent: none"),
    })


@dataclass(frozen=True)
class Study:
    """A checked whole-robot study."""

    scenarios: tuple[str, ...]
    variants: tuple[str, ...]
    n: int
    seed: int = defaults.get("robot_montecarlo.seed")
    success_error: float = defaults.get("robot_montecarlo.success_error")
    duration: float | None = None  # [s]; None: the scenario's
    spread: float = defaults.get("robot_montecarlo.spread")
    spread_of: tuple[tuple[str, float], ...] = ()  # per-parameter spreads
    mount_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_bias: float = 0.0
    accel_bias: float = 0.0
    wheels: float = 0.0  # relative spread of each wheel's radius around the drawn R
    #: [calibration] (runs, tape, side, length, gyro) as sorted pairs; () none
    calibration: tuple[tuple[str, Any], ...] = ()
    description: str = ""
    source: str = ""


def load(name_or_file: str | Path = "robot", **overrides: Any) -> Study:
    """A study file (bundled name or TOML file) checked against ``robot_spec()``; scenarios
    and variants resolved; ``overrides`` replace fields (``n=20``)."""

    d = study_files.load(name_or_file, robot_spec())
    dr = d["draw"]
    out = Study(scenarios=tuple(str(s) for s in d["scenarios"]),
                variants=tuple(v.label for v in d["variants"]), n=int(d["n"]),
                seed=int(d["seed"]), success_error=float(d["success_error"]),
                duration=None if d["duration"] is None else float(d["duration"]),
                spread=float(dr["spread"]),
                spread_of=tuple(sorted((k, float(v)) for k, v in dr["spread_of"].items())),
                mount_offset=tuple(dr["mount_offset"]),
                gyro_bias=float(dr["gyro_bias"]), accel_bias=float(dr["accel_bias"]),
                wheels=float(dr["wheels"]),
                calibration=tuple(sorted((d["calibration"] or {}).items())),
                description=str(d["description"]), source=str(d["source"]))
    out = Study(**{**out.__dict__, **overrides})
    for sc in out.scenarios:
        loaded = scenarios.load(sc)
        if loaded.sensors is None or loaded.drive is None:
            raise InputError(f"{out.source}: scenarios: {sc!r} must have [sensors] and "
                             "controller.output = 'voltage' (the whole robot)")
    return out


def draw(sc: scenarios.Scenario, study: Study, index: int) -> dict[str, Any]:
    """The scenario changes of draw ``index`` (module docstring): the plant's scale factors
    (composed with the scenario's own), the IMU mount, the biases, the noise seed."""
    rng = np.random.default_rng([study.seed, index])
    names = params.names()
    own = dict(sc.settings["plant"]["scale"])
    half = np.array([dict(study.spread_of).get(k, study.spread) for k in names])
    while True:
        f = 1.0 + half * rng.uniform(-1.0, 1.0, len(names))
        drawn = {k: 1.0 if k in EXCLUDED else float(fk) for k, fk in zip(names, f, strict=True)}
        try:
            sc.plant.scaled(drawn)  # a physical body (the run applies own x drawn)
            break
        except ParameterError:
            continue
    factors = {k: float(own.get(k, 1.0)) * drawn[k] for k in names}
    spec = sc.sensors
    assert spec is not None
    mount = [float(m + rng.uniform(-o, o)) for m, o in
             zip(spec.imu.mount, study.mount_offset, strict=True)]
    gyro = [float(v) for v in rng.uniform(-study.gyro_bias, study.gyro_bias, 3)]
    accel = [float(v) for v in rng.uniform(-study.accel_bias, study.accel_bias, 3)]
    seed = int(rng.integers(0, 2**31 - 1))
    out: dict[str, Any] = {"plant.scale": factors, "sensors.seed": seed,
                           "sensors.imu.mount": mount, "sensors.imu.gyro_bias": gyro,
                           "sensors.imu.accel_bias": accel}
    if study.wheels:  # drawn after the rest: the other draws stay those of a study without
        R = sc.plant["R"] * drawn["R"]
        u = rng.uniform(-study.wheels, study.wheels, 2)
        out["plant.wheels"] = {"right": float(R * (1 + u[0])), "left": float(R * (1 + u[1]))}
    if study.duration is not None:
        out["duration"] = float(study.duration)
    return out


def _real_robot(sc: scenarios.Scenario, changes: Mapping[str, Any]) -> dict[str, Any]:
    """The changes that make a calibration run's robot the draw's: its plant and its sensors
    (the scenario's [sensors] with the draw's mount and biases)."""
    sens = json.loads(json.dumps(sc.document.get("sensors", {})))
    imu = sens.setdefault("imu", {})
    for k in ("mount", "gyro_bias", "accel_bias"):
        imu[k] = changes[f"sensors.imu.{k}"]
    out = {k: v for k, v in changes.items() if k.startswith("plant.")}
    return {**out, "sensors": sens}


def calibrate_draw(robot: str, real: Mapping[str, Any], seed: int,
                   settings: Mapping[str, Any]) -> dict[str, float]:
    """The [odometry] a builder finds on the draw's robot (``calibration.simulated``); empty
    if the robot fell in a calibration run (the draw then fails: ``run_task``)."""
    try:
        found = simulated.calibrated(robot, real, seed, length=float(settings["length"]),
                                     side=float(settings["side"]), runs=int(settings["runs"]),
                                     tape=float(settings["tape"]),
                                     gyro=settings["gyro"] == "on",
                                     rounds=int(settings["rounds"]),
                                     straight_runs=int(settings["straight_runs"]))
    except simulated.CalibrationRunError:
        return {}
    return (found["fused"] if "fused" in found else found["umbmark"]).as_dict()


def calibrate_batch(batch: list[tuple[str, dict[str, Any], int, dict[str, Any]]]
                    ) -> list[dict[str, float]]:
    """``calibrate_draw`` over a batch (``studies.batch``)."""
    return [calibrate_draw(*job) for job in batch]


def _calibrations(study: Study, draws: dict[str, list[dict[str, Any]]],
                  workers: int | None, scheduler: str | None = None) -> None:
    """Add ``controller.odometry`` to every draw: its calibration (one per distinct robot)."""
    settings = dict(study.calibration)
    jobs: dict[str, tuple[str, dict[str, Any], int]] = {}
    for name, ds in draws.items():
        sc = scenarios.load(name)
        robot = str(sc.settings["controller"]["parameters"])
        for i, d in enumerate(ds):
            real = _real_robot(sc, d)
            jobs.setdefault(json.dumps([robot, real], sort_keys=True),
                            (robot, real, int(np.random.default_rng([study.seed, i, 1])
                                              .integers(2**31 - 1))))
    keys = list(jobs)
    args = [(*jobs[k], settings) for k in keys]
    found = map_batches(calibrate_batch, args, f"calibrations ({len(args)})", workers=workers,
                        scheduler=scheduler)
    by_key = dict(zip(keys, found, strict=True))
    for name, ds in draws.items():
        sc = scenarios.load(name)
        robot = str(sc.settings["controller"]["parameters"])
        for d in ds:
            d["controller.odometry"] = by_key[json.dumps([robot, _real_robot(sc, d)],
                                                         sort_keys=True)]


@dataclass(frozen=True)
class Task:
    """One run: a scenario, a variant, a draw (picklable, for local processes and Dask)."""

    scenario: str
    variant: str
    index: int
    changes: tuple[tuple[str, Any], ...]
    success_error: float


def _failed(task: Task, changes: dict[str, Any], mode: str, message: str) -> dict[str, Any]:
    """The row of a draw that failed before its run could finish (``mode``: the reason)."""
    return {"scenario": task.scenario, "variant": task.variant, "index": task.index,
            "success": False, "mode": mode, "changes": changes, "status": mode,
            "message": message, "final_position_error_m": math.inf,
            "max_abs_alpha_rad": math.inf}


def run_task(task: Task, shared: Shared | None = None) -> dict[str, Any]:
    """Run one task; its metrics, success flag, failure mode and draw. ``shared``: what the
    batch's runs share (``studies.batch.Shared``; default: this run's own)."""
    changes = dict(task.changes)
    if changes.get("controller.odometry") == {}:  # the robot fell in its calibration
        return _failed(task, changes, "fell", "fell in a calibration run; ")
    shared = shared or Shared()
    sc = shared.scenario(task.scenario, changes, origin="draw")
    try:
        res = run_scenario(sc, task.variant, reference=shared.reference(sc))
    except FeasibilityError as err:  # this draw's robot cannot follow the path: a failure
        return _failed(task, changes, "infeasible", str(err))
    m = res.metrics
    ok = (not m["fell"]) and m["final_position_error_m"] < task.success_error
    mode = ("ok" if ok else m["status"] if m["status"] != "completed" else "off track")
    keep = ("status", "message", "duration_s", "final_position_error_m", "rms_position_error_m",
            "max_abs_alpha_rad", "peak_current_a", "peak_voltage_v", "saturated_fraction",
            "estimation_rms_alpha_rad")
    return {"scenario": task.scenario, "variant": res.variant, "index": task.index,
            "success": bool(ok), "mode": mode, "changes": changes,
            **{k: m[k] for k in keep if k in m}}


def tasks(study: Study, workers: int | None = 1, scheduler: str | None = None) -> list[Task]:
    """Every run of a study, scenario by scenario, variant by variant, draw by draw; with
    [calibration] each draw's calibration first (``workers`` processes or ``scheduler``, as
    ``run``)."""
    out = []
    draws = {name: [draw(scenarios.load(name), study, i) for i in range(study.n)]
             for name in study.scenarios}
    if study.calibration:
        _calibrations(study, draws, workers, scheduler)
    for name in study.scenarios:
        for v in study.variants:
            out += [Task(name, v, i, tuple(sorted(d.items())), study.success_error)
                    for i, d in enumerate(draws[name])]
    return out


def run(study: Study, *, workers: int | None = None, scheduler: str | None = None
        ) -> list[dict[str, Any]]:
    """All runs of ``study`` in task order; local processes (default: all cores) or the Dask
    scheduler at ``scheduler`` (``tcp://host:8786``, or a ``dask.distributed`` cluster's
    address)."""
    todo = tasks(study, workers, scheduler)
    desc = f"whole-robot Monte Carlo ({len(todo)} runs)"
    return map_batches(run_tasks, todo, desc, workers=workers, scheduler=scheduler)


def run_tasks(batch: list[Task]) -> list[dict[str, Any]]:
    """``run_task`` over a batch (``studies.batch``: one worker call, one compiled loop, each
    scenario's files read and its reference sampled once)."""
    shared = Shared()
    return [run_task(t, shared) for t in batch]


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (two-sided, ``z``)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def summary(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (scenario, variant): runs, successes, rate, its 95 % Wilson interval, the failures
    by mode."""
    out = []
    keys = dict.fromkeys((r["scenario"], r["variant"]) for r in results)
    for sc, v in keys:
        rs = [r for r in results if r["scenario"] == sc and r["variant"] == v]
        k = sum(r["success"] for r in rs)
        lo, hi = wilson(k, len(rs))
        modes = {m: sum(r["mode"] == m for r in rs) for m in ("fell", "non-finite",
                                                              "off track", "infeasible")}
        fin = np.array([r["final_position_error_m"] for r in rs])
        fin = fin[np.isfinite(fin)]  # not a draw that fell in its calibration (inf)
        out.append({"scenario": sc, "controller": v, "runs": len(rs), "successes": int(k),
                    "success_rate": k / len(rs), "ci_low": lo, "ci_high": hi,
                    "fell": modes["fell"], "nonfinite": modes["non-finite"],
                    "off_track": modes["off track"], "infeasible": modes["infeasible"],
                    "final_median_m": float(np.median(fin)) if fin.size else math.inf,
                    "final_p99_m": float(np.percentile(fin, 99)) if fin.size else math.inf})
    return out


SUMMARY_COLUMNS: tuple[report.Col, ...] = (
    report.SCENARIO, report.CONTROLLER, report.Col("runs", "runs", kind="int"),
    report.Col("successes", "successes", kind="int"),
    report.Col("success_rate", "success", "%", kind="percent"),
    report.Col("ci_low", "95 % CI low", "%", kind="percent"),
    report.Col("ci_high", "95 % CI high", "%", kind="percent"),
    report.Col("fell", "fell", kind="int"), report.Col("off_track", "off track", kind="int"),
    report.Col("nonfinite", "non-finite", kind="int"),
    report.Col("final_median_m", "final distance, median", "mm", 1e3),
    report.Col("final_p99_m", "final distance, 99th percentile", "mm", 1e3),
)


def _deviations(changes: Mapping[str, Any], sc: scenarios.Scenario, top: int = 3) -> str:
    """The drawn plant factors furthest from 1, e.g. ``cz x1.29, Mb x0.72``."""
    own = dict(sc.settings["plant"]["scale"])
    f = {k: v / own.get(k, 1.0) for k, v in changes["plant.scale"].items() if k not in EXCLUDED}
    worst = sorted(f, key=lambda k: -abs(math.log(f[k])))[:top]
    return ", ".join(f"{k} x{f[k]:.2f}" for k in worst)


def failure_toml(r: Mapping[str, Any], scenario_source: str) -> str:
    """A failed draw as a scenario file: ``base`` = the scenario, the draw's changes as
    tables; ``sbtwr simulate`` replays it exactly (same floats: TOML keeps repr)."""
    ch = r["changes"]
    ctrl = r["variant"].partition(":")[0] or None

    name = f"{Path(r['scenario']).stem}_draw{r['index']}"
    desc = f"draw {r['index']} of the whole-robot Monte Carlo ({r['variant']})"

    def arr(v: list[float]) -> str:
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"

    lines = [f"# A failed draw of the whole-robot Monte Carlo: {r['scenario']}, {r['variant']}, "
             f"draw {r['index']} ({r['mode']}: {r.get('message') or ''}"
             f"final error {r['final_position_error_m']:.4g} m).",
             "# Written by sbtwr.studies.robot_montecarlo; "
             "`sbtwr simulate --scenario <this file>` replays it.",
             f"base = {json.dumps(scenario_source)}",
             f"name = {json.dumps(name)}",
             f"description = {json.dumps(desc)}",
             "", "[plant.scale]"]
    lines += [f"{k} = {float(v)!r}" for k, v in ch["plant.scale"].items()]
    if "plant.wheels" in ch:
        w = ch["plant.wheels"]
        lines += ["", "[plant.wheels]", f"right = {float(w['right'])!r}",
                  f"left = {float(w['left'])!r}"]
    lines += ["", "[sensors]", f"seed = {int(ch['sensors.seed'])}", "", "[sensors.imu]",
              f"mount = {arr(ch['sensors.imu.mount'])}",
              f"gyro_bias = {arr(ch['sensors.imu.gyro_bias'])}",
              f"accel_bias = {arr(ch['sensors.imu.accel_bias'])}"]
    if "duration" in ch:
        lines.insert(lines.index("[plant.scale]") - 1, f"duration = {float(ch['duration'])!r}")
    opts = dict(kv.split("=", 1) for kv in r["variant"].partition(":")[2].split(",") if kv)
    odo = ch.get("controller.odometry")
    if ctrl or opts or odo:
        lines += ["", "[controller]"]
        lines += [f"kind = {json.dumps(ctrl)}"] if ctrl else []
        if odo:  # the draw's calibrated odometry
            lines.append("odometry = { " + ", ".join(f"{k} = {float(v)!r}"
                                                     for k, v in odo.items()) + " }")
        if "rates" in opts:
            lines.append(f"rates = {json.dumps(opts.pop('rates'))}")
        if opts:  # gain options of the variant
            lines.append("gains = { " + ", ".join(f"{k} = {v}" for k, v in opts.items())
                         + " }")
    return "\n".join(lines) + "\n"


def write(out: Path, results: list[dict[str, Any]], study: Study) -> list[dict[str, Any]]:
    """robot_mc.json (every run), summary.json, summary.md (the table, the failure modes) and
    ``failures/<scenario>_<controller>_draw<i>.toml`` for every failed run; the summary."""
    out.mkdir(parents=True, exist_ok=True)
    summ = summary(results)
    meta = {k: v for k, v in study.__dict__.items()}
    (out / "robot_mc.json").write_text(json.dumps({"meta": meta, "runs": results}) + "\n")
    (out / "summary.json").write_text(json.dumps({"meta": meta, "summary": summ}, indent=2)
                                      + "\n")
    fail_dir = out / "failures"
    lines = []
    for r in results:
        if r["success"]:
            continue
        fail_dir.mkdir(exist_ok=True)
        src = str(scenarios.resolve(r["scenario"]))
        stem = f"{Path(r['scenario']).stem}_{r['variant'].replace(':', '_')}_draw{r['index']}"
        (fail_dir / f"{stem}.toml").write_text(failure_toml(r, src))
        sc = scenarios.load(r["scenario"])
        lines.append(f"| {r['scenario']} | {r['variant']} | {r['index']} | {r['mode']} | "
                     f"{r['final_position_error_m'] * 1e3:.1f} | {r['max_abs_alpha_rad']:.3f} | "
                     f"{_deviations(r['changes'], sc)} | `failures/{stem}.toml` |")
    fails = ("\n\n## Failures\n\n| scenario | controller | draw | mode | final distance (mm) | "
             "max abs tilt (rad) | plant factors furthest from 1 | replay |\n"
             "|---|---|---|---|---|---|---|---|\n" + "\n".join(lines)) if lines else \
        "\n\nNo run failed."
    d = study
    own = "".join(f"; {k} within +-{v * 100:g} %" for k, v in d.spread_of)
    (out / "summary.md").write_text(
        f"# Whole-robot Monte Carlo: {d.n} draws per scenario, seed {d.seed}\n\n"
        f"{d.description}\n\nDrawn per run: every plant parameter within +-{d.spread:.0%} "
        f"(not {', '.join(EXCLUDED)}{own}), IMU mount offsets within +-{list(d.mount_offset)} m, "
        f"gyro biases within +-{d.gyro_bias:g} rad/s and accelerometer biases within "
        f"+-{d.accel_bias:g} m/s^2 per axis, the noise seed. Success: no fall and final true "
        f"position error below {d.success_error * 1e3:g} mm; 95 % Wilson intervals.\n\n"
        f"{report.table(summ, SUMMARY_COLUMNS)}{fails}\n")
    return summ

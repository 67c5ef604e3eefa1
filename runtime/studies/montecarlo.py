"""Monte Carlo robustness study: N plants drawn within +-spread of Table I, several controllers.

Each draw scales every robot parameter (g excluded: gravity is not a property of the robot)
by an independent factor uniform in [1 - spread, 1 + spread]; a draw that is not a physical
parameter set (an inertia triple violating the triangle inequality) is redrawn, so every run
uses a valid plant. The controllers keep the scenario's nominal model (a ``model=plant``
variant is told the drawn plant). Success: the robot did not fall and ends within
``success_error`` of the reference. Draws are seeded; results do not depend on the number of
workers or on the order they finish in.

Work is spread over local processes (both cores by default) or, given a scheduler address, a
Dask cluster (``dask.distributed``, the optional ``dask`` extra): the same command either way.
Runs go to the workers in batches (``studies.batch``): a worker loads the scenario and samples
its reference once a batch and runs every draw of it through the one compiled loop.
``Settings`` holds every default (the CLI's too).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from ..core import defaults
from ..core.errors import InputError, describe
from ..core.schema import Array, Integer, Loc, Number, Spec, Text
from ..results import plots
from ..results import tables as report
from ..robot import params
from ..robot.params import ParameterError
from ..run import Variant, resolve, run_scenario
from ..scenario import scenarios
from .batch import map_batches
from .layers import has_layer, layer_gains, layer_value

#: Not drawn: gravity is no property of the robot, a gearbox's ratio is exact.
EXCLUDED = ("g", "gear_ratio")
FIGSIZE = (12, 4.6)  # of the distribution figure [in]


@dataclass(frozen=True)
class Settings:
    """A Monte Carlo study; the defaults are ``sbtwr montecarlo``'s."""

    n: int = defaults.get("montecarlo.n")  # parameter draws
    seed: int = defaults.get("montecarlo.seed")
    scenario: str = defaults.get("montecarlo.scenario")
    variants: tuple[str, ...] = tuple(defaults.get("montecarlo.variants"))
    spread: float = defaults.get("montecarlo.spread")  # relative, around Table I
    success_error: float = defaults.get("montecarlo.success_error")  # [m]
    duration: float | None = None  # [s]; None: the scenario's
    boundary_layer: float | None = None  # phi_s = phi_eta [rad/s]; None: the controllers'
    changes: Mapping[str, Any] = field(default_factory=dict)  # of the scenario (--set)


@cache
def settings_spec() -> dict[str, Spec]:
    """Checks of ``Settings``' fields (the CLI's options and a demo file's [[montecarlo]])."""
    d = Settings()
    return {
        "n": Integer(default=d.n, ge=1, help="number of parameter draws"),
        "seed": Integer(default=d.seed, ge=0, help="seed of the draws"),
        "scenario": Text(default=d.scenario, nonempty=True,
                         help="bundled scenario name or TOML file"),
        "variants": Array(Text(nonempty=True), min_length=1, default=list(d.variants),
                          help="controller variants '<controller>[:<option>=<value>,...]'"),
        "spread": Number("1", default=d.spread, ge=0.0, lt=1.0,
                         help="relative spread of every robot parameter around Table I"),
        "success_error": Number("m", default=d.success_error, gt=0.0,
                                help="a run succeeds if it does not fall and ends closer"),
        "duration": Number("s", default=d.duration, gt=0.0,
                           help="simulated time (default: the scenario's)"),
        "boundary_layer": Number("rad/s", default=d.boundary_layer, gt=0.0,
                                 help="phi_s = phi_eta (default: the controllers')"),
    }


def check(s: Settings, where: str | None = None) -> Settings:
    """``s`` with every field checked (InputError naming the field) and variants parsed."""
    for name, spec in settings_spec().items():
        value = getattr(s, name)
        if value is None and spec.default is None:
            continue
        spec.check(list(value) if name == "variants" else value, Loc(where, name))
    for i, v in enumerate(s.variants):
        Variant.parse(v, where, f"variants[{i}]")
    scenarios.load(s.scenario, _changes(s), origin=where or "changes")  # fail early
    return s


@dataclass(frozen=True)
class Task:
    """One closed-loop run: a draw, a variant, the scenario (picklable)."""

    index: int
    plant: tuple[float, ...]
    variant: str
    scenario: str
    changes: tuple[tuple[str, Any], ...]
    success_error: float
    gains: tuple[tuple[str, float], ...] = ()


def draw(n: int, seed: int, spread: float = Settings.spread) -> np.ndarray:
    """n valid parameter vectors (n, n_params), each robot parameter within +-spread of
    Table I."""
    if not (isinstance(spread, int | float) and 0 <= spread < 1):
        raise InputError(describe(None, "spread", spread, "must be a number from 0 to < 1"))
    base = params.table_i()
    names = base.names
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        f = rng.uniform(1 - spread, 1 + spread, len(names))
        factors = {k: (1.0 if k in EXCLUDED else float(fk)) for k, fk in zip(names, f,
                                                                            strict=True)}
        try:
            out.append(base.scaled(factors).vector())
        except ParameterError:
            continue  # not a physical body: redraw
    return np.array(out)


def run_task(task: Task) -> dict[str, Any]:
    """Run one task; returns its metrics and success flag (importable by Dask workers)."""
    return run_tasks([task])[0]


def run_tasks(tasks: list[Task]) -> list[dict[str, Any]]:
    """Run a batch of tasks (``studies.batch``): each scenario loaded and its reference sampled
    once (the drawn plant does not change the reference), then every task through
    ``run_scenario``, the per-run path; results in task order."""
    loaded: dict[tuple[str, tuple[tuple[str, Any], ...]], tuple[Any, np.ndarray]] = {}
    out = []
    for task in tasks:
        key = (task.scenario, task.changes)
        if key not in loaded:
            sc0 = scenarios.load(task.scenario, dict(task.changes))
            ref = sc0.reference_samples()
            ref.flags.writeable = False  # shared by the batch's runs (feasibility keeps its rows)
            loaded[key] = (sc0, ref)
        sc0, ref = loaded[key]
        plant = params.validate(dict(zip(params.names(), task.plant, strict=True)))
        sc = sc0.with_changes(plant=plant, plant_events=())
        gains = dict(task.gains) if has_layer(resolve(sc, task.variant)[0]) else {}
        res = run_scenario(sc, task.variant, gains=gains,
                           theta_every=defaults.get("studies.theta_every"), reference=ref)
        m = res.metrics
        ok = (not m["fell"]) and m["final_position_error_m"] < task.success_error
        out.append({"index": task.index, "variant": res.variant, "success": bool(ok),
                    "plant": list(task.plant), **m})
    return out


def _changes(s: Settings) -> dict[str, Any]:
    return {**dict(s.changes), **({"duration": s.duration} if s.duration else {})}


def run(settings: Settings | None = None, *, workers: int | None = None,
        scheduler: str | None = None, **changes: Any) -> list[dict[str, Any]]:
    """All runs of a study, sorted by (variant, draw index).

    Parameters
    ----------
    settings : Settings, optional
        Default: ``Settings()`` with ``changes`` (its field names as keywords:
        ``run(n=20, variants=("smc",))``).
    workers : int, optional
        Local processes (default: all cores; 1 runs in this process).
    scheduler : str, optional
        A Dask scheduler address (``tcp://host:8786``); then ``workers`` is not used.
    """
    s = dataclasses.replace(settings or Settings(), **changes)
    if isinstance(s.variants, str):
        s = dataclasses.replace(s, variants=(s.variants,))
    check(s)
    labels = [Variant.parse(v).label for v in s.variants]
    plants = draw(s.n, s.seed, s.spread)
    gains = tuple(sorted(layer_gains(s.boundary_layer).items())) if s.boundary_layer else ()
    tasks = [Task(i, tuple(map(float, p)), v, s.scenario, tuple(sorted(_changes(s).items())),
                  s.success_error, gains)
             for v in labels for i, p in enumerate(plants)]
    desc = f"Monte Carlo {s.scenario}, {layer_text(s)}"
    results = map_batches(run_tasks, tasks, desc, workers=workers, scheduler=scheduler)
    order = {lab: k for k, lab in enumerate(labels)}
    return sorted(results, key=lambda r: (order.get(r["variant"], len(order)), r["index"]))


def summary(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per variant: success rate and the distribution of RMS position errors."""
    out = []
    for v in dict.fromkeys(r["variant"] for r in results):
        rs = [r for r in results if r["variant"] == v]
        rms = np.array([r["rms_position_error_m"] for r in rs])
        tail = np.array([r["rms_position_error_last10s_m"] for r in rs])
        fin = np.array([r["final_position_error_m"] for r in rs])
        controller, _, options = v.partition(":")
        out.append({
            "variant": v, "controller": controller, "options": options, "runs": len(rs),
            "success_rate": float(np.mean([r["success"] for r in rs])),
            "fell": int(sum(r["fell"] for r in rs)),
            "rms_median_m": float(np.median(rms)), "rms_p90_m": float(np.percentile(rms, 90)),
            "rms_max_m": float(rms.max()),
            "rms_last10s_median_m": float(np.median(tail)),
            "rms_last10s_p90_m": float(np.percentile(tail, 90)),
            "final_median_m": float(np.median(fin)),
            "final_p90_m": float(np.percentile(fin, 90)),
        })
    return out


def layer_text(s: Settings) -> str:
    """"boundary layer 1 rad/s" or "boundary layer 0.05 rad/s (the controllers' default)"."""
    if s.boundary_layer:
        return f"boundary layer {s.boundary_layer:g} rad/s"
    return f"boundary layer {layer_value('default'):g} rad/s (the controllers' default)"


def file_stem(s: Settings) -> str:
    """``montecarlo_<scenario>_phi<layer>``: the figure's file name says what it shows."""
    phi = s.boundary_layer or layer_value("default")
    return f"montecarlo_{Path(s.scenario).stem}_phi{phi:g}"


#: The distributions drawn, in mm.
PLOTTED = ("rms_position_error_m", "rms_position_error_last10s_m", "final_position_error_m")


def plot(results: list[dict[str, Any]], title: str, fig: Any = None,
         success_error: float | None = None) -> Any:
    """The distribution of each error over the plants, one empirical CDF per variant
    (curves do not hide each other); log axis only where the values span more than a decade;
    falls counted in the legend; the success threshold marked. Returns the Figure."""
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator

    fig = fig or plots.new_figure(FIGSIZE)
    ax = fig.subplots(1, len(PLOTTED))
    variants = list(dict.fromkeys(r["variant"] for r in results))
    styles = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)))
    for a, key in zip(ax, PLOTTED, strict=True):
        col = report.metric(key)
        allv = np.array([r[key] * col.scale for r in results if not r["fell"]])
        allv = allv[np.isfinite(allv) & (allv > 0)]
        if success_error and key == "final_position_error_m":  # the threshold is drawn too
            allv = np.r_[allv, success_error * col.scale]
        log = allv.size > 0 and allv.max() / allv.min() > 10
        for k, v in enumerate(variants):
            sel = [r for r in results if r["variant"] == v]
            vals = np.sort([r[key] * col.scale for r in sel if not r["fell"]])
            n, fell = len(sel), sum(r["fell"] for r in sel)
            rate = np.mean([r["success"] for r in sel])
            if vals.size:
                y = np.arange(1, vals.size + 1) / n
                a.step(np.r_[vals[0], vals], np.r_[0, y], where="post", ls=styles[k % 5],
                       lw=1.6, color=f"C{k}",
                       label=f"{v}: success {rate:.0%}" + (f", {fell} fell" if fell else ""))
        if success_error and key == "final_position_error_m":
            a.axvline(success_error * col.scale, color="0.3", lw=1, ls=":",
                      label=f"success below {success_error * col.scale:g} {col.unit}")
        if log:
            a.set_xscale("log")
            a.xaxis.set_major_locator(LogLocator(numticks=6))
        else:
            a.xaxis.set_major_locator(MaxNLocator(5))
            a.xaxis.set_major_formatter(FuncFormatter(lambda x, _: report.sig(x)))
        a.set(xlabel=col.title, ylabel="fraction of the plants", ylim=(0, 1.02),
              title=col.header)
        a.grid(alpha=0.3, which="both")
    # one legend for the three panels (the same variants), below them: three legends with
    # long variant names did not fit inside and, moved beside each panel, squeezed the panels
    # to nothing (the demo's 4 variants)
    handles = {lab: h for a in ax for h, lab in zip(*a.get_legend_handles_labels(),
                                                    strict=True)}
    for a in ax:
        for line in a.get_lines():
            line.set_label("_nolegend_")
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=min(len(handles), 3), fontsize=8, frameon=False)
    plots.finish_figure(fig, title)
    return fig


SUMMARY_COLUMNS: tuple[report.Col, ...] = (
    report.CONTROLLER, report.OPTIONS, report.Col("runs", "runs", kind="int"),
    report.Col("success_rate", "success", "%", kind="percent"),
    report.Col("fell", "fell", kind="int"),
    report.Col("rms_median_m", "RMS distance, median", "mm", 1e3),
    report.Col("rms_p90_m", "RMS distance, 90th percentile", "mm", 1e3),
    report.Col("rms_last10s_median_m", "RMS last 10 s, median", "mm", 1e3),
    report.Col("rms_last10s_p90_m", "RMS last 10 s, 90th percentile", "mm", 1e3),
    report.Col("final_median_m", "final distance, median", "mm", 1e3),
    report.Col("final_p90_m", "final distance, 90th percentile", "mm", 1e3),
)


def meta(s: Settings) -> dict[str, Any]:
    """The settings as JSON (what montecarlo.json and summary.json record)."""
    return {"n": s.n, "seed": s.seed, "scenario": s.scenario, "spread": s.spread,
            "success_error_m": s.success_error, "duration_s": s.duration,
            "boundary_layer_rad_s": s.boundary_layer, "changes": dict(s.changes),
            "variants": [Variant.parse(v).label for v in s.variants]}


def write(out: Path, results: list[dict[str, Any]], s: Settings) -> list[dict[str, Any]]:
    """montecarlo.json (every run), summary.json, summary.md and the figure
    ``file_stem(s).png``; returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    summ = summary(results)
    m = meta(s)
    (out / "montecarlo.json").write_text(json.dumps({"meta": m, "runs": results}) + "\n")
    (out / "summary.json").write_text(json.dumps({"meta": m, "summary": summ}, indent=2)
                                      + "\n")
    title = (f"{s.n} plants within ±{s.spread:.0%} of Table I, {Path(s.scenario).stem}, "
             f"{layer_text(s)}")
    plots.save(plot(results, title, plots.file_figure(FIGSIZE), s.success_error),
               out / f"{file_stem(s)}.png")
    no_layer = [v for v in m["variants"] if not has_layer(v.partition(":")[0] or "smc")]
    note = (f" {', '.join(no_layer)} has no boundary layer: the setting does not apply to it."
            if no_layer and s.boundary_layer else "")
    (out / "summary.md").write_text(
        f"# Monte Carlo: {title}, seed {s.seed}\n\nSuccess: no fall and final distance to "
        f"the reference below {report.sig(s.success_error * 1e3)} mm.{note} Figure: "
        f"`{file_stem(s)}.png`.\n\n{report.table(summ, SUMMARY_COLUMNS)}\n")
    return summ

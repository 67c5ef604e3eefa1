"""Study files (``runtime/studies/designs/*.toml``), the adaptive-control study and the side-by-side
comparison of the controllers on every bundled scenario.

A study file is data: the scenarios, controller variants, boundary layers, learning-rate
multipliers and rule counts of a study (``runtime/studies/designs/README.md``). ``load`` checks one
against its spec (``adaptive_spec``, ``demo_spec``, ``compare_spec``); ``run_adaptive`` runs the
adaptive study (the parameter-variation comparison, the learning-rate and rule-count sweeps and
their figures, into a results directory with ``adaptive.md``); ``run_compare`` runs every
listed scenario with each controller (``compare.md``, ``compare.json``, ``compare.png``).
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from collections.abc import Mapping, Sequence
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import defaults, progress
from ..core.errors import InputError, describe, did_you_mean
from ..core.schema import Array, Integer, Loc, Number, Table, TableList, Text, path_kind
from ..core.toml_lines import key_lines, located
from ..results import plots
from ..results import tables as report
from ..results.metrics import position_error
from ..results.result import Result
from ..run import Variant, run_scenario
from ..run import resolve as resolve_variant
from ..scenario import scenarios
from ..scenario.scenarios import Scenario
from . import montecarlo
from .layers import LAYER_GAINS, Layer, has_layer, layer_gains, layer_value, rates

if TYPE_CHECKING:
    from matplotlib.figure import Figure

STUDY_DIR = Path(__file__).resolve().parent / "designs"
ERROR_FIGSIZE = (9, 4.5)  # of the position-error figures [in]


class StudyError(InputError):
    """A study file is invalid; names the file, the field and the value."""


def _variants(n: int = 0) -> Array:
    return Array(Text(nonempty=True), min_length=max(n, 1),
                 help="controller variants '<controller>[:<option>=<value>,...]'")


def _scenario_list() -> Array:
    return Array(Text(nonempty=True), min_length=1, help="scenario names or files")


@cache
def adaptive_spec() -> Table:
    """What an adaptive-study file holds (``runtime/studies/designs/adaptive.toml``)."""
    layers = Array(Layer(), min_length=1)
    mults = Array(Number(gt=0.0), min_length=1, help="multipliers of the paper's rates")
    return Table({
        "description": Text(default=""),
        "variants": _variants(),
        "boundary_layers": layers,
        "comparison": Table({"scenarios": _scenario_list()}),
        "rate_sweep": Table({"scenarios": _scenario_list(), "variants": _variants(),
                             "multipliers": mults, "boundary_layers": layers}),
        "rule_sweep": Table({"scenario": Text(nonempty=True), "variant": Text(nonempty=True),
                             "rules": Array(Integer(ge=1), min_length=1),
                             "multipliers": mults, "boundary_layer": Layer()}),
        "error_plots": Table({"scenarios": _scenario_list(), "boundary_layers": layers}),
        "learned_plots": Table({"scenario": Text(nonempty=True),
                                "variant": Text(nonempty=True), "multipliers": mults,
                                "boundary_layer": Layer()}),
    })


@cache
def demo_spec() -> Table:
    """What a demo file holds (``runtime/studies/designs/demo.toml``)."""
    mc = dict(montecarlo.settings_spec())
    mc["out"] = Text(nonempty=True, help="folder of the results directory")
    return Table({
        "description": Text(default=""),
        "tracking": Table({"scenarios": _scenario_list(),
                           "variants": Array(Text(), min_length=1),
                           "judged": Array(Text(), default=[]),
                           "animate": Array(Text(), default=[],
                                            help="variants whose folders get animation.gif"),
                           "log_every": Integer(default=1, ge=1, help="timeseries.npz keeps "
                                                "every log_every-th sample"),
                           "theta_every": Integer(default=10, ge=1, help="the adaptive "
                                                  "parameters logged every this many "
                                                  "periods")}),
        "compare": Table({"study": Text(default=None, help="a study file, or none")}),
        "adaptive": Table({"study": Text(default=None, help="a study file, or none")}),
        "montecarlo": TableList(Table(mc)),
    })


@cache
def compare_spec() -> Table:
    """What a comparison file holds (``runtime/studies/designs/compare.toml``)."""
    return Table({
        "description": Text(default=""),
        "variants": _variants(2),
        "scenarios": _scenario_list(),
    })


def resolve(name_or_file: str | Path, where: str | None = None,
            field: str = "--study") -> Path:
    """A bundled study by name or a TOML file; StudyError naming ``where``/``field``."""
    path = Path(name_or_file)
    kind = path_kind(path)
    if kind == "file":
        return path
    bundled = STUDY_DIR / f"{name_or_file}.toml"
    if "/" not in str(name_or_file) and path_kind(bundled) == "file":
        return bundled
    names = sorted(p.stem for p in STUDY_DIR.glob("*.toml"))
    what = "is a directory" if kind == "dir" else "no bundled study or file of that name"
    raise StudyError(describe(where, field, str(name_or_file), (
        f"{what}; {did_you_mean(str(name_or_file), names)}bundled: {', '.join(names)}")))


def _check_scenarios(names: Sequence[str], loc: Loc) -> None:
    for i, name in enumerate(names):
        sub = loc.child(i)
        scenarios.resolve(name, sub.source, sub.field)


def _check_variants(items: Sequence[str], loc: Loc) -> list[Variant]:
    out = []
    for i, text in enumerate(items):
        sub = loc.child(i)
        out.append(Variant.parse(text, sub.source, sub.field) if text else Variant())
    return out


def load(name_or_file: str | Path, spec: Table, field: str = "--study") -> dict[str, Any]:
    """A study file checked against ``spec``: scenario names resolved, variants parsed
    (``Variant``), boundary layers numbers or "default". Adds ``source`` (the file)."""
    path = resolve(name_or_file, None, field)
    where = str(path)
    try:
        text = path.read_text()
        raw = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise StudyError(f"{where}: not valid TOML: {err}") from None
    except OSError as err:
        raise StudyError(f"{where}: cannot be read: {err.strerror}") from None
    root = Loc(where, "", StudyError, located(where, [], key_lines(text)))  # file:line
    data = spec.check(raw, root)
    try:
        _resolve_names(data, raw, root)
    except InputError as err:
        raise StudyError(str(err)) from None
    return {**data, "source": where}


def _resolve_names(data: dict[str, Any], raw: Mapping[str, Any], root: Loc) -> None:
    """In place: every ``scenarios``/``scenario`` checked, every ``variants``/``variant``/
    ``judged`` parsed, wherever they are in the study."""
    def walk(d: dict[str, Any], loc: Loc) -> None:
        for k, v in d.items():
            sub = loc.child(k)
            if k == "scenarios" and isinstance(v, list):
                _check_scenarios(v, sub)
            elif k == "scenario" and isinstance(v, str):
                scenarios.resolve(v, sub.source, sub.field)
            elif k in ("variants", "judged", "animate") and isinstance(v, list):
                d[k] = _check_variants(v, sub)
            elif k == "variant" and isinstance(v, str):
                d[k] = _check_variants([v], sub)[0]
            elif isinstance(v, dict):
                walk(v, sub)
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for i, x in enumerate(v):
                    walk(x, sub.child(i))

    walk(data, root)


def run_variant(sc: Scenario, variant: Variant | str, gains: Mapping[str, float] | None = None
                ) -> Result:
    """One study run: ``run_scenario`` with the adaptive parameters logged every
    ``studies.theta_every`` periods (``sbtwr.core.defaults``)."""
    return run_scenario(sc, variant, gains=gains,
                        theta_every=defaults.get("studies.theta_every"))


def row(res: Result, **extra: Any) -> dict[str, Any]:
    """A table row of a run: scenario, controller, options, the extra columns, metrics."""
    controller, _, options = res.variant.partition(":")
    return {"scenario": res.scenario.name, **extra, "controller": controller,
            "options": options, "variant": res.variant, **res.metrics}


def bundled_adaptive() -> dict[str, Any]:
    """The bundled adaptive study (``runtime/studies/designs/adaptive.toml``), checked."""
    return load("adaptive", adaptive_spec())


def comparison(names: Sequence[str] | None = None,
               variants: Sequence[Variant | str] | None = None,
               layers: Sequence[str | float] | None = None) -> list[dict[str, Any]]:
    """Rows for every (scenario, boundary layer, variant); defaults from the bundled study."""
    st = bundled_adaptive() if None in (names, variants, layers) else {}
    names = names or st["comparison"]["scenarios"]
    variants = variants or st["variants"]
    layers = layers or st["boundary_layers"]
    runs = [(name, layer, v) for name in names for k, layer in enumerate(layers)
            for v in variants if k == 0 or has_layer(run_variant_controller(name, v))]
    rows = []
    for name, layer, v in progress.track(runs, "adaptive study: comparison"):
        sc = scenarios.load(name)
        ctl = run_variant_controller(sc, v)
        rows.append(row(run_variant(sc, v, layer_gains(layer, ctl)),
                        phi=layer_value(layer) if has_layer(ctl) else None))
    return rows


def rate_sweep(name: str, variants: Sequence[Variant | str], multipliers: Sequence[float],
               layer: str | float) -> list[dict[str, Any]]:
    """The learning rates times each multiplier, at boundary layer ``layer``."""
    sc = scenarios.load(name)
    rows = []
    runs = [(v, mult) for v in variants for mult in multipliers]
    for v, mult in progress.track(runs, f"adaptive study: rates on {sc.name}"):
        ctl = run_variant_controller(sc, v)
        res = run_variant(sc, v, {**layer_gains(layer), **rates(mult, ctl)})
        rows.append(row(res, phi=layer_value(layer), rate_multiplier=mult))
    return rows


def run_variant_controller(sc: Scenario | str, v: Variant | str) -> str:
    """The controller (generated name, or ``lqr``) a variant runs on ``sc``."""

    return resolve_variant(scenarios.load(sc) if isinstance(sc, str) else sc, v)[0]


def rule_sweep(name: str, variant: Variant | str, rule_counts: Sequence[int],
               multiplier: float, layer: str | float) -> list[dict[str, Any]]:
    """The same study over the generated rule-count variants of an adaptive controller."""
    sc = scenarios.load(name)
    base = Variant.parse(variant) if isinstance(variant, str) else variant
    rows = []
    for n in progress.track(rule_counts, f"adaptive study: rules on {sc.name}"):
        v = dataclasses.replace(base, rules=n)
        res = run_variant(sc, v, {**layer_gains(layer),
                                  **rates(multiplier, run_variant_controller(sc, v))})
        rows.append(row(res, phi=layer_value(layer), rules=n, rate_multiplier=multiplier))
    return rows


def error_plot(sc: Scenario, variants: Sequence[Variant | str], gains: Mapping[str, float],
               title: str, fig: Figure | None = None) -> Figure:
    """Position error over time, one line per variant (log scale)."""
    fig = fig or plots.new_figure(ERROR_FIGSIZE)
    a = fig.subplots()
    styles = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)))
    res = None
    for k, v in enumerate(variants):
        ctl = run_variant_controller(sc, v)
        extra = {kk: g for kk, g in gains.items() if kk not in LAYER_GAINS or has_layer(ctl)}
        res = run_variant(sc, v, extra)
        a.semilogy(res.t, np.maximum(position_error(res.sim), 1e-6), ls=styles[k % 5],
                   lw=1.4, label=res.variant + (f" (fell at {res.t[-1]:.1f} s)" if res.fell
                                                else ""))
    if res is not None:
        plots.events(a, res)
    a.set(xlabel="t [s]", ylabel="distance to the reference $|p - p_r|$ [m]", title=title)
    a.grid(alpha=0.3, which="both")
    a.legend(loc="best", fontsize=8)
    return fig


def write_json(path: Path, rows: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rows, indent=2) + "\n")


_PHI = report.Col("phi", "boundary layer", "rad/s", missing="none")
_MULT = report.Col("rate_multiplier", "rates x the paper's")
STUDY_COLUMNS: tuple[report.Col, ...] = (
    report.SCENARIO, _PHI, report.CONTROLLER, report.OPTIONS, report.STATUS,
    *map(report.metric, ("rms_position_error_m", "rms_position_error_last10s_m",
                         "final_position_error_m", "max_abs_alpha_rad", "control_effort_n2m2s",
                         "weights_max_abs_change")),
)
SWEEP_COLUMNS: tuple[report.Col, ...] = (
    report.SCENARIO, _PHI, report.CONTROLLER, report.OPTIONS, _MULT, report.STATUS,
    *map(report.metric, ("rms_position_error_last10s_m", "final_position_error_m",
                         "control_effort_n2m2s", "weights_max_abs_change")),
)
RULE_COLUMNS: tuple[report.Col, ...] = (
    report.Col("rules", "rules per network", kind="int"), _MULT, report.STATUS,
    *map(report.metric, ("rms_position_error_last10s_m", "final_position_error_m",
                         "weights_max_abs_change")),
)


def run_adaptive(st: Mapping[str, Any], out: Path,
                 names: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Run an adaptive study (``load(..., adaptive_spec())``) into ``out``: comparison.json,
    rate_sweep.json, rule_sweep.json, errors_*.png, learned_*.png, adaptive.md. ``names``
    replaces the comparison's scenarios. Returns the comparison rows."""
    rows = comparison(names or st["comparison"]["scenarios"], st["variants"],
                      st["boundary_layers"])
    write_json(out / "comparison.json", rows)
    rs = st["rate_sweep"]
    sweep = [r for name in rs["scenarios"] for layer in rs["boundary_layers"]
             for r in rate_sweep(name, rs["variants"], rs["multipliers"], layer)]
    write_json(out / "rate_sweep.json", sweep)
    ru = st["rule_sweep"]
    rules = [r for mult in ru["multipliers"]
             for r in rule_sweep(ru["scenario"], ru["variant"], ru["rules"], mult,
                                 ru["boundary_layer"])]
    write_json(out / "rule_sweep.json", rules)
    ep = st["error_plots"]
    for name, layer in progress.track([(n, la) for n in ep["scenarios"]
                                       for la in ep["boundary_layers"]],
                                      "adaptive study: figures", unit="figure"):
        sc = scenarios.load(name)
        phi = layer_value(layer)
        fig = error_plot(sc, st["variants"], layer_gains(layer),
                         f"{sc.name}: {sc.description}\nboundary layer {phi:g} rad/s "
                         "(lqr: none)", plots.file_figure(ERROR_FIGSIZE))
        plots.save(fig, out / f"errors_{sc.name}_phi{phi:g}.png")
    lp = st["learned_plots"]
    sc = scenarios.load(lp["scenario"])
    phi = layer_value(lp["boundary_layer"])
    for mult in lp["multipliers"]:
        res = run_variant(sc, lp["variant"], {
            **layer_gains(lp["boundary_layer"]),
            **rates(mult, run_variant_controller(sc, lp["variant"]))})
        fig = plots.learned(res, f"{sc.name}, {res.variant}, learning rates x{mult:g} the "
                            f"paper's, boundary layer {phi:g} rad/s",
                            plots.file_figure(plots.SIZES["learned"]))
        plots.save(fig, out / f"learned_{sc.name}_x{mult:g}.png")
    text = [f"# Adaptive tracking under parameter variations (`sbtwr adaptive`, "
            f"{Path(st['source']).name})", "", st["description"], "",
            "## Comparison", "", report.table(rows, STUDY_COLUMNS), "",
            "## Learning-rate sweep (the paper's rates times the multiplier)", "",
            report.table(sweep, SWEEP_COLUMNS), "",
            f"## Rule-count sweep ({ru['scenario']}, {ru['variant'].label}, "
            f"phi = {layer_value(ru['boundary_layer']):g} rad/s)", "",
            report.table(rules, RULE_COLUMNS), "",
            "Figures: `errors_<scenario>_phi<w>.png` (distance to the reference of every "
            "variant at boundary layer w), `learned_*.png` (the networks' parameters over "
            "time, the learned terms against the nominal model's). A controller without a "
            "boundary layer (lqr) runs once per scenario (boundary layer: none)."]
    (out / "adaptive.md").write_text("\n".join(text) + "\n")
    return rows


def compare(names: Sequence[str], variants: Sequence[Variant | str]) -> list[dict[str, Any]]:
    """One row per (scenario, variant): every listed scenario with each controller as the
    scenario configures it (its gains where the controller has them)."""
    runs = [(n, v) for n in names for v in variants]
    rows = []
    for name, v in progress.track(runs, "controllers side by side"):
        sc = scenarios.load(name)
        res = run_scenario(sc, v)
        rows.append({**row(res), "description": sc.description, "verdict": res.verdict,
                     "targets": res.targets})
    return rows


#: The metrics compared side by side (lower is better for each).
COMPARED = ("final_position_error_m", "rms_position_error_last10s_m", "max_abs_alpha_rad",
            "max_abs_torque_nm", "control_effort_n2m2s")


def pivot(rows: Sequence[Mapping[str, Any]], metrics: Sequence[str] = COMPARED
          ) -> tuple[list[dict[str, Any]], list[report.Col]]:
    """The comparison as one row per scenario, a column per (metric, variant)."""
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        d = out.setdefault(r["scenario"], {"scenario": r["scenario"]})
        for m in metrics:
            d[f"{m}:{r['variant']}"] = r[m] if r["status"] == "completed" else None
    cols = [report.SCENARIO]
    for m in metrics:
        base = report.metric(m)
        for v in variants:
            cols.append(report.Col(f"{m}:{v}", f"{base.header}, {v}", base.unit, base.scale,
                                   missing="fell"))
    return list(out.values()), cols


def wins(rows: Sequence[Mapping[str, Any]], baseline: str, metric: str
         ) -> dict[str, tuple[int, int, int]]:
    """Per other variant: (scenarios where it is lower than ``baseline`` by more than 10 %,
    within 10 %, higher by more than 10 %) in ``metric``; a fall counts as higher."""
    by = {(r["scenario"], r["variant"]): r for r in rows}
    names = list(dict.fromkeys(r["scenario"] for r in rows))
    out: dict[str, tuple[int, int, int]] = {}
    for v in dict.fromkeys(r["variant"] for r in rows):
        if v == baseline:
            continue
        better = same = worse = 0
        for n in names:
            a, b = by.get((n, v)), by.get((n, baseline))
            if a is None or b is None:
                continue
            va = np.inf if a["status"] != "completed" else a[metric]
            vb = np.inf if b["status"] != "completed" else b[metric]
            if va < 0.9 * vb:
                better += 1
            elif va > 1.1 * vb or (np.isinf(va) and not np.isinf(vb)):
                worse += 1
            else:
                same += 1
        out[v] = (better, same, worse)
    return out


def compare_plot(rows: Sequence[Mapping[str, Any]], title: str, fig: Figure | None = None
                 ) -> Figure:
    """Final distance and RMS distance over the last 10 s per scenario, one marker per
    variant (log scale: markers, not bars, whose length on a log axis has no origin; a fall
    marked), and the scenario's target where it sets one (a grey bar)."""
    names = list(dict.fromkeys(r["scenario"] for r in rows))
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    fig = fig or plots.new_figure(COMPARE_FIGSIZE)
    ax = fig.subplots(1, 2, sharey=True)
    by = {(r["scenario"], r["variant"]): r for r in rows}
    h = 0.8 / len(variants)
    y = np.arange(len(names))
    markers = "osD^vP*X"
    for a, key in zip(ax, ("final_position_error_m", "rms_position_error_last10s_m"),
                      strict=True):
        col = report.metric(key)
        _targets(a, names, rows, key, col.scale)
        for k, v in enumerate(variants):
            vals = []
            for n in names:
                r = by.get((n, v))
                ok = r is not None and r["status"] == "completed"
                vals.append(max(r[key] * col.scale, 1e-4) if ok else np.nan)
            pos = y - 0.4 + h * (k + 0.5)
            a.plot(vals, pos, markers[k % len(markers)], ms=5, ls="none", label=v,
                   color=f"C{k}", zorder=4)
            for p_, val in zip(pos, vals, strict=True):
                if not np.isfinite(val):
                    a.annotate("fell", (1.0, p_), xycoords=("axes fraction", "data"),
                               ha="right", va="center", fontsize=7, color=f"C{k}")
        a.set_xscale("log")
        a.set(xlabel=col.title, title=col.header)
        a.grid(alpha=0.3, axis="x", which="both")
    ax[0].set_yticks(y, names, fontsize=8)
    ax[0].invert_yaxis()
    plots.finish_figure(fig, title)
    return fig


def _targets(a: Any, names: Sequence[str], rows: Sequence[Mapping[str, Any]], key: str,
             scale: float) -> None:
    """Each scenario's ``[targets]`` limit on ``key`` as a short grey bar across its row."""
    limits = {}
    for r in rows:
        t = (r.get("targets") or {}).get(key)
        if isinstance(t, Mapping) and t.get("limit") is not None:
            limits[r["scenario"]] = float(t["limit"]) * scale
    for i, n in enumerate(names):
        if n in limits:
            a.plot([limits[n]] * 2, [i - 0.45, i + 0.45], color="0.45", lw=2.2, zorder=2,
                   solid_capstyle="butt", label="target" if not a.get_legend_handles_labels()[0]
                   else "_nolegend_")


COMPARE_FIGSIZE = (11, 9)


def run_compare(st: Mapping[str, Any], out: Path, names: Sequence[str] | None = None
                ) -> list[dict[str, Any]]:
    """Run a comparison study (``load(..., compare_spec())``) into ``out``: compare.json,
    compare.md, compare.png. Returns the rows."""
    names = list(names or st["scenarios"])
    rows = compare(names, st["variants"])
    write_json(out / "compare.json", rows)
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    title = f"{len(names)} scenarios, each with {', '.join(variants)}"
    plots.save(compare_plot(rows, title, plots.file_figure(COMPARE_FIGSIZE)),
               out / "compare.png")
    table, cols = pivot(rows)
    text = [f"# The controllers side by side (`sbtwr compare`, {Path(st['source']).name})", "",
            st["description"], ""]
    if "lqr" in variants:
        text += ["## Against the LQR baseline", "",
                 "Scenarios where each controller is more than 10 % lower (better), within "
                 "10 %, or more than 10 % higher than `lqr` (a fall counts as higher):", ""]
        for m in ("final_position_error_m", "rms_position_error_last10s_m",
                  "max_abs_alpha_rad", "control_effort_n2m2s"):
            counts = wins(rows, "lqr", m)
            text.append(f"* {report.metric(m).header}: " + "; ".join(
                f"`{v}` {b} lower, {s} within 10 %, {w} higher" for v, (b, s, w) in
                counts.items()))
        text.append("")
    text += ["## Every scenario", "", report.table(table, cols), "",
             "## Runs", "", report.table(rows, (report.SCENARIO, report.CONTROLLER,
                                                 report.OPTIONS, report.STATUS,
                                                 *map(report.metric, COMPARED),
                                                 report.TARGETS)), "",
             "Figure: `compare.png` (final distance and RMS distance over the last 10 s, "
             "log scale)."]
    (out / "compare.md").write_text("\n".join(text) + "\n")
    return rows

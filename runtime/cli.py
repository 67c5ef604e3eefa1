"""The ``sbtwr`` command: simulate a scenario, run the demo and the studies, print the audit.

Exit status: 0 when every run completed and met its scenario's [targets]; 1 when a run fell or
missed a target (metrics.json says which); 2 for a user error (one line on stderr,
``sbtwr: error: ...``; ``--debug`` adds the traceback); 3 for an internal error (a bug: the
traceback is printed). The experiment design is data (``runtime/studies/designs/*.toml``); every
option's default is that of the module that owns it.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import traceback
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, NoReturn

from .core.errors import EXIT, Error, InputError, describe, one_line
from .core.schema import Loc, Number, Spec
from .identify import commands as identify_commands

_out = sys.stdout  # human-readable output: stderr when --json owns stdout


def say(*parts: object) -> None:
    print(*parts, file=_out)


def audit_records() -> list[dict[str, Any]]:
    from .core.artifacts import load_json

    return list(load_json("model_check.json")["records"])


def audit_summary() -> str:
    """One line per printed quantity that does not match the derivation."""
    recs = audit_records()
    counts = Counter(r["verdict"] for r in recs)
    lines = ["Audit of the printed equations (generated/model_check.md): "
             + ", ".join(f"{n} {v}" for v, n in counts.items())]
    for r in recs:
        if r["verdict"] != "matches":
            lines.append(f"  {r['equation']:>6} {r['quantity']:<22} {r['verdict']:<15} "
                         f"{r['repair'][:80]}")
    return "\n".join(lines)


# -- options: declared once, with their checks, units and defaults ----------------------------

@dataclass(frozen=True)
class Opt:
    """A command-line option: its flags, what it is, and (``spec``) how its value is checked
    (unit and default from the spec unless ``default`` says otherwise in words)."""

    flags: tuple[str, ...]
    help: str
    spec: Spec | None = None
    shown: str | None = None  # the default in words, where it is not a value
    kw: tuple[tuple[str, Any], ...] = ()

    @property
    def dest(self) -> str:
        return self.flags[-1].lstrip("-").replace("-", "_")

    def help_text(self) -> str:
        unit = getattr(self.spec, "unit", "")
        unit = f" [{unit}]" if unit and unit != "1" else ""
        kw = dict(self.kw)
        if self.shown is not None:
            default = self.shown
        elif kw.get("required"):
            default = "required"
        elif kw.get("default") is not None:
            default = str(kw["default"])
        elif kw.get("action") == "store_true":
            default = "off"
        elif self.spec is not None and self.spec.default is not None:
            d = self.spec.default
            default = " ".join(map(str, d)) if isinstance(d, list | tuple) else f"{d:g}" if (
                isinstance(d, float)) else str(d)
        else:
            default = "none"
        return f"{self.help}{unit} (default: {default})"


def opt(*flags: str, help: str, spec: Spec | None = None, shown: str | None = None,
        **kw: Any) -> Opt:
    """An option: argparse keywords in ``kw`` (``default`` the value), ``shown`` the default
    in words for the help."""
    return Opt(tuple(flags), help, spec, shown, tuple(kw.items()))


def _checked(o: Opt, value: Any) -> Any:
    """A value given on the command line, converted (TOML) and checked by ``o.spec``."""
    from .run import parse_value

    if o.spec is None or value is None or not isinstance(value, str):
        return value
    try:
        parsed = parse_value(value) if isinstance(o.spec, Number) else value
    except InputError:
        parsed = value
    return o.spec.check(parsed, Loc(None, o.flags[-1]))


class Parser(argparse.ArgumentParser):
    """argparse with sbtwr's one-line errors (exit status 2)."""

    def error(self, message: str) -> NoReturn:
        print(f"sbtwr: error: {message} (see `{self.prog} --help`)", file=sys.stderr)
        raise SystemExit(EXIT["input"])


def _scenario_help() -> str:
    from .scenario.scenarios import available

    return "bundled scenarios:\n" + "\n".join(f"  {k:<22} {v}" for k, v in available().items())


def _set_pairs(items: Sequence[str] | None, flag: str = "--set") -> dict[str, Any]:
    """``["simulation.dt=0.002", ...]`` -> ``{"simulation.dt": 0.002}`` (TOML values)."""
    from .run import parse_value

    out: dict[str, Any] = {}
    for item in items or ():
        key, eq, text = item.partition("=")
        if not eq or not key.strip():
            raise InputError(describe(None, flag, item, "must be section.key=value, e.g. "
                                      "simulation.dt=0.002 or controller.kind=fbfn"))
        try:
            out[key.strip()] = parse_value(text.strip())
        except InputError as err:
            raise InputError(describe(None, f"{flag} {key.strip()}", text, str(err))) from None
    return out


# -- commands -------------------------------------------------------------------------------

def _print_json(payload: Any) -> None:
    json.dump(payload, sys.stdout, indent=2)
    sys.stdout.write("\n")


def _run_row(res: Any) -> dict[str, Any]:
    return dict(res.summary())


def cmd_simulate(args: argparse.Namespace) -> int:
    from .results import export as outdir
    from .results import tables as report
    from .run import Variant, run_scenario
    from .scenario import scenarios

    changes = _set_pairs(args.set)
    path = scenarios.resolve(args.scenario, None, "--scenario")
    sc = scenarios.load(path, changes, origin="--set")
    if args.duration is not None:
        sc = sc.updated({"duration": args.duration}, origin="--duration")
    variant = Variant(controller=args.controller, paper_gains=args.paper_gains)
    sensor_log = args.sensor_log is not None or (sc.sensors is not None and sc.sensors.log)
    if sensor_log:
        identify_commands.loggable(sc)
    with outdir.results_dir(args.out) as out:
        res = run_scenario(sc, variant, allow_infeasible=args.allow_infeasible,
                           backend=getattr(args, "backend", None))
        written = res.save(out, plots=not args.no_plots, csv=args.csv)
        if sensor_log:
            written += identify_commands.write_sensor_log(res, out, args.sensor_log)
        if res.firmware is not None:
            from .target import pil_report

            written += pil_report.write(out, res, getattr(args, "mhz", 168.0))
            if not args.json:
                say((Path(out) / "firmware.md").read_text())
    row = json.loads((Path(args.out) / "metrics.json").read_text())
    if args.json:
        _print_json(row)
    else:
        say(report.table([row], report.RUN_COLUMNS))
        say(f"results in {args.out}/ ({', '.join(p.name for p in written)}; "
            f"`sbtwr animate {args.out}` adds an animation)")
    if res.fell:
        print(f"sbtwr: {res.message}", file=sys.stderr)
    elif not res.passed:
        print(f"sbtwr: targets {res.verdict}", file=sys.stderr)
    return EXIT["ok"] if res.passed else EXIT["missed"]


def cmd_pil(args: argparse.Namespace) -> int:
    """``sbtwr simulate`` with the firmware on the emulated Cortex-M4F (backend "pil")."""
    args.backend = "pil"
    return cmd_simulate(args)


def _slug(label: str) -> str:
    return re.sub(r"[:=,]+", "-", label).strip("-")


def _tracking(tr: dict[str, Any], out: Path) -> tuple[list[dict[str, Any]], bool]:
    """The demo's tracking runs: each scenario with each variant into its folder (figures,
    animation for the ``animate`` variants); returns the rows and whether every judged run
    met its targets."""
    from . import run
    from .core import progress
    from .results import animate
    from .results import export as outdir
    from .scenario import scenarios

    planned, seen = [], set()
    for name in tr["scenarios"]:
        sc = scenarios.load(name)
        for v in tr["variants"]:
            ctl, _ = run.resolve(sc, v)
            key = (sc.name, ctl, tuple(run.gains_for(sc, v)), v.model)
            if key not in seen:
                seen.add(key)
                planned.append((sc, v))
    rows, ok = [], True
    for sc, v in progress.track(planned, "tracking runs"):
        res = run.run_scenario(sc, v, theta_every=tr["theta_every"])
        folder = out / (sc.name if not v.label else f"{sc.name}-{_slug(v.label)}")
        with outdir.results_dir(folder):
            res.save(folder, log_every=tr["log_every"])
            if v in tr["animate"]:
                animate.write(res, folder / "animation.gif")
        judged = v in tr["judged"]
        ok = ok and (res.passed or not judged)
        rows.append({**_run_row(res), "judged": judged, "folder": str(folder.relative_to(out))})
    return rows, ok


def cmd_demo(args: argparse.Namespace) -> int:
    from .results import export as outdir
    from .results import html as index
    from .results import tables as report
    from .studies import montecarlo, study

    st = study.load(args.study, study.demo_spec())
    extra: dict[str, Any] = {}
    with outdir.results_dir(args.out) as out:
        say(audit_summary())
        say()
        rows, ok = _tracking(st["tracking"], out)
        cols = (*report.RUN_COLUMNS, report.Col("judged", "decides the exit status",
                                                kind="text"),
                report.Col("folder", "folder", kind="text"))
        text = report.table(rows, cols)
        judged = [r for r in rows if r["judged"]]
        verdict = (f"{sum(r['passed'] for r in judged)} of {len(judged)} judged runs met "
                   "their targets; the others are shown beside them")
        log = st["tracking"]["log_every"]
        (out / "metrics.md").write_text(
            f"# Closed-loop runs (`sbtwr demo`, {Path(st['source']).name})\n\n{text}\n\n"
            f"{verdict}.\n\nFigures: `<folder>/summary.png`, `<folder>/xy.png` (and "
            "`learned.png` for the adaptive controller), `<folder>/animation.gif`; time "
            f"series: `<folder>/timeseries.npz` (every {log}th sample; the figures and "
            "metrics use every sample), `sbtwr.load_result(<folder>)` reads it.\n")
        (out / "metrics.json").write_text(json.dumps(rows, indent=2) + "\n")
        say(text)
        say(verdict)
        if not args.quick:
            if st["compare"]["study"]:
                say("\nthe controllers side by side ...")
                cs = study.load(st["compare"]["study"], study.compare_spec())
                with outdir.results_dir(out / "compare") as sub:
                    extra["compare"] = study.run_compare(cs, sub)
                say((out / "compare" / "compare.md").read_text().split("## Every scenario")[0]
                    .split("## Against the LQR baseline")[-1].strip())
            if st["adaptive"]["study"]:
                say("\nadaptive study ...")
                ad = study.load(st["adaptive"]["study"], study.adaptive_spec())
                with outdir.results_dir(out / "adaptive") as sub:
                    extra["adaptive"] = study.run_adaptive(ad, sub)
            for mc in st["montecarlo"]:
                s = montecarlo.Settings(**{f.name: mc[f.name] for f in fields(
                    montecarlo.Settings) if f.name in mc and f.name != "variants"},
                    variants=tuple(v.label for v in mc["variants"]))
                say(f"\nMonte Carlo ({s.n} plants, {montecarlo.layer_text(s)}) -> "
                    f"{mc['out']}/ ...")
                with outdir.results_dir(out / mc["out"]) as sub:
                    results = montecarlo.run(s)
                    summ = montecarlo.write(sub, results, s)
                say(report.table(summ, montecarlo.SUMMARY_COLUMNS))
                extra[mc["out"]] = summ
        index.write(out, "sbtwr demo: " + st["description"])
    if args.json:
        _print_json({"runs": rows, "passed": ok, **extra})
    say(f"\nresults, figures and tables in {args.out}/ (open {args.out}/index.html)")
    return EXIT["ok"] if ok else EXIT["missed"]


def cmd_compare(args: argparse.Namespace) -> int:
    from .results import export as outdir
    from .results import tables as report
    from .scenario import scenarios
    from .studies import study

    st = study.load(args.study, study.compare_spec())
    names = None
    if args.scenarios:
        names = [n.strip() for n in args.scenarios.split(",") if n.strip()]
        for n in names:
            scenarios.resolve(n, None, "--scenarios")
    with outdir.results_dir(args.out) as out:
        rows = study.run_compare(st, out, names)
    if args.json:
        _print_json(rows)
    else:
        table, cols = study.pivot(rows)
        say(report.table(table, cols))
        say(f"\nthe controllers side by side in {args.out}/ (compare.md, compare.json, "
            "compare.png)")
    return EXIT["ok"]


def cmd_animate(args: argparse.Namespace) -> int:
    from .results import animate
    from .results import export as outdir
    from .results import result as results

    res = results.load(args.results)
    fmt = args.format or ("mp4" if animate.ffmpeg() else "gif")
    path = args.out or (Path(args.results) / f"animation.{fmt}")
    animate.write(res, path, fps=args.fps, fmt=fmt)
    if Path(path).resolve().parent == Path(args.results).resolve():
        outdir.register(Path(args.results), [Path(path)])
    size = Path(path).stat().st_size / 1e6
    if args.json:
        _print_json({"animation": str(path), "bytes": Path(path).stat().st_size})
    else:
        say(f"animation of {res.title} in {path} ({size:.1f} MB)")
    return EXIT["ok"]


def cmd_adaptive(args: argparse.Namespace) -> int:
    from .results import export as outdir
    from .results import tables as report
    from .scenario import scenarios
    from .studies import study

    st = study.load(args.study, study.adaptive_spec())
    names = None
    if args.scenarios:
        names = [n.strip() for n in args.scenarios.split(",") if n.strip()]
        for n in names:
            scenarios.resolve(n, None, "--scenarios")
    with outdir.results_dir(args.out) as out:
        rows = study.run_adaptive(st, out, names)
    if args.json:
        _print_json(rows)
    else:
        say(report.table(rows, study.STUDY_COLUMNS))
        say(f"\nadaptive study in {args.out}/ (adaptive.md, *.json, *.png)")
    return EXIT["ok"]


def cmd_montecarlo(args: argparse.Namespace) -> int:
    from .results import export as outdir
    from .results import tables as report
    from .run import Variant
    from .scenario import scenarios
    from .studies import montecarlo

    for v in args.variants:
        Variant.parse(v, None, "--variants")
    scenarios.resolve(args.scenario, None, "--scenario")
    s = montecarlo.Settings(
        n=args.n, seed=args.seed, scenario=args.scenario, variants=tuple(args.variants),
        spread=args.spread, success_error=args.success_error, duration=args.duration,
        boundary_layer=args.phi, changes=_set_pairs(args.set))
    montecarlo.check(s, where=None)
    with outdir.results_dir(args.out) as out:
        results = montecarlo.run(s, workers=args.workers, scheduler=args.scheduler)
        summ = montecarlo.write(out, results, s)
    if args.json:
        _print_json({"meta": montecarlo.meta(s), "summary": summ})
    else:
        say(report.table(summ, montecarlo.SUMMARY_COLUMNS))
        say(f"\nMonte Carlo results in {args.out}/ (summary.md, summary.json, "
            f"montecarlo.json, {montecarlo.file_stem(s)}.png)")
    return EXIT["ok"]


def cmd_robot(args: argparse.Namespace) -> int:
    """The whole-robot Monte Carlo (runtime/robot_mc.py) of a study file."""
    from .results import export as outdir
    from .results import tables as report
    from .studies import robot_montecarlo as robot_mc

    overrides = {"n": args.n} if args.n is not None else {}
    st = robot_mc.load(args.study, **overrides)
    with outdir.results_dir(args.out) as out:
        results = robot_mc.run(st, workers=args.workers, scheduler=args.scheduler)
        summ = robot_mc.write(out, results, st)
    if args.json:
        _print_json({"summary": summ})
    else:
        say(report.table(summ, robot_mc.SUMMARY_COLUMNS))
        n_fail = sum(not r["success"] for r in results)
        say(f"\nwhole-robot Monte Carlo in {args.out}/ (summary.md, summary.json, "
            f"robot_mc.json{', failures/*.toml' if n_fail else ''})")
    return EXIT["ok"]


def cmd_estimation(args: argparse.Namespace) -> int:
    """The estimation study (runtime/estimation_study.py)."""
    from .studies import estimation as estimation_study

    estimation_study.write(args.out, quick=args.quick)
    say((args.out / "estimation.md").read_text())
    return EXIT["ok"]


def cmd_calibrate(args: argparse.Namespace) -> int:
    from .calibration import distance, umbmark

    mod = umbmark if args.what == "umbmark" else distance
    if args.measured is not None:
        written = mod.calibrate(args.robot, args.measured, args.out)
    elif args.what == "umbmark":
        written = umbmark.forms(args.robot, args.out, args.side)
    else:
        written = distance.forms(args.robot, args.out, args.length)
    for path in written:
        say(f"wrote {path}")
    return 0


def cmd_audit(args: argparse.Namespace) -> int:
    if args.json:
        _print_json(audit_records())
    else:
        say(audit_summary())
    return EXIT["ok"]


# -- the parser ------------------------------------------------------------------------------

def _common() -> list[Opt]:
    return [opt("--debug", help="show the traceback of an error", action="store_true"),
            opt("--json", help="print the metrics as JSON on stdout (other output on stderr)",
                action="store_true"),
            opt("--quiet", help="no progress bars (they are drawn on stderr, and only when it "
                "is a terminal)", action="store_true")]


def _set_opt(what: str) -> Opt:
    return opt("--set", help=f"change a field of {what}: section.key=value with a TOML value "
               "(simulation.dt=0.002, controller.kind=fbfn, controller.gains.k1=1.0); "
               "repeatable, checked like the file", metavar="KEY=VALUE", action="append",
               shown="no changes")


def commands() -> dict[str, tuple[str, Callable[[argparse.Namespace], int], list[Opt]]]:
    """Subcommand -> (help, function, options)."""
    from .control import controllers
    from .core.schema import Integer, Text
    from .studies import montecarlo

    mc = montecarlo.settings_spec()
    simulate_opts = [
        opt("--scenario", help="bundled scenario name or TOML file", required=True),
        opt("--out", help="results directory, written fresh", type=Path, required=True),
        opt("--controller", help="the controller", choices=controllers.kinds(),
            shown="the scenario's [controller] kind"),
        opt("--paper-gains", help="use the generated default gains (the paper's), not the "
            "scenario's overrides", action="store_true"),
        opt("--duration", help="simulated time", spec=Number("s", default=None, gt=0.0),
            shown="the scenario's duration"),
        _set_opt("the scenario"),
        opt("--allow-infeasible", help="run even if the reference needs more tilt or "
            "torque than the robot has (runtime/feasibility.py)", action="store_true"),
        opt("--no-plots", help="write no figures", action="store_true"),
        opt("--csv", help="also write timeseries.csv (the same series as timeseries.npz)",
            action="store_true"),
        opt("--sensor-log", help="write the run's sensor log (the CSV sbtwr identify "
            "reads; needs [sensors])", type=Path, metavar="FILE.csv",
            shown="none ([sensors] log = true writes sensor_log.csv)"),
    ]
    return {
        "simulate": ("simulate one scenario", cmd_simulate, [*simulate_opts, *_common()]),
        "pil": ("processor-in-the-loop: the scenario with the firmware on the emulated "
                "Cortex-M4F (QEMU), the host playing plant, motors and sensors "
                "(docs/firmware.md)", cmd_pil, [
            *simulate_opts,
            opt("--mhz", help="clock of the utilisation figures (one cycle per instruction)",
                spec=Number("MHz", default=168.0, gt=0.0)),
            *_common()]),
        **identify_commands.commands(opt, _common),
        "demo": ("the paper's scenarios, every bundled scenario side by side, the adaptive "
                 "study and the Monte Carlo study, with results/index.html",
                 cmd_demo, [
            opt("--out", help="results directory, written fresh", type=Path,
                default=Path("results")),
            opt("--quick", help="only the tracking scenarios (no comparison, no adaptive "
                "study, no Monte Carlo)", action="store_true"),
            opt("--study", help="the demo's study file (bundled name or TOML file)",
                default="demo"),
            *_common()]),
        "compare": ("every bundled scenario with each controller, side by side (smc, fbfn, "
                    "lqr)", cmd_compare, [
            opt("--out", help="results directory, written fresh", type=Path,
                default=Path("results/compare")),
            opt("--study", help="the comparison file (bundled name or TOML file)",
                default="compare"),
            opt("--scenarios", help="comma-separated scenarios", shown="the study's"),
            *_common()]),
        "animate": ("an animation of a results folder (GIF, or MP4 where ffmpeg is "
                    "installed)", cmd_animate, [
            opt("results", help="a results folder written by simulate or demo",
                shown="required"),
            opt("--out", help="the animation file", type=Path,
                shown="<results>/animation.gif (.mp4 with ffmpeg)"),
            opt("--format", help="gif or mp4", choices=("gif", "mp4"),
                shown="mp4 where ffmpeg is installed, else gif"),
            opt("--fps", help="frames per second of simulated time", type=float, default=10.0),
            *_common()]),
        "adaptive": ("parameter-variation comparison and learning-rate and rule-count sweeps "
                     "of the adaptive controller", cmd_adaptive, [
            opt("--out", help="results directory, written fresh", type=Path,
                default=Path("results/adaptive")),
            opt("--study", help="the study file (bundled name or TOML file)",
                default="adaptive"),
            opt("--scenarios", help="comma-separated scenarios for the comparison",
                shown="the study's"),
            *_common()]),
        "montecarlo": ("Monte Carlo over plants within +-spread of Table I",
                       cmd_montecarlo, [
            opt("--n", help="number of parameter draws", spec=mc["n"]),
            opt("--seed", help="seed of the draws", spec=mc["seed"]),
            opt("--scenario", help="bundled scenario name or TOML file", spec=mc["scenario"]),
            opt("--variants", help="controller variants <controller>[:<option>=<value>,...], "
                "e.g. smc fbfn fbfn:nominal_weight=1", nargs="+", metavar="VARIANT",
                spec=mc["variants"]),
            opt("--workers", help="local processes", spec=Integer(default=None, ge=1),
                shown="all cores"),
            opt("--scheduler", help="Dask scheduler address (tcp://host:8786)",
                spec=Text(default=None, nonempty=True), shown="local processes"),
            opt("--duration", help="simulated time", spec=mc["duration"],
                shown="the scenario's"),
            opt("--spread", help="relative spread of every robot parameter around Table I",
                spec=mc["spread"]),
            opt("--success-error", help="final position error below which a run succeeds",
                spec=mc["success_error"]),
            opt("--phi", help="boundary layer phi_s = phi_eta", spec=mc["boundary_layer"],
                shown="the controllers' own"),
            _set_opt("the scenario"),
            opt("--out", help="results directory, written fresh", type=Path,
                default=Path("results/montecarlo")),
            *_common()]),
        "robot": ("whole-robot Monte Carlo: sensors, estimator, motors and parameter spread "
                  "drawn per run (a study file, runtime/studies/designs/robot.toml)", cmd_robot, [
            opt("--study", help="the study file (bundled name or TOML file)", default="robot"),
            opt("--n", help="draws per scenario", spec=Integer(default=None, ge=1),
                shown="the study's"),
            opt("--workers", help="local processes", spec=Integer(default=None, ge=1),
                shown="all cores"),
            opt("--scheduler", help="Dask scheduler address (tcp://host:8786)",
                spec=Text(default=None, nonempty=True), shown="local processes"),
            opt("--out", help="results directory, written fresh", type=Path,
                default=Path("results/robot")),
            *_common()]),
        "estimation": ("ideal vs estimated state, the boundary layer under noise, the "
                       "estimators' consistency", cmd_estimation, [
            opt("--out", help="results directory", type=Path,
                default=Path("results/estimation")),
            opt("--quick", help="line, circle and figure-eight only, three layers",
                action="store_true"),
            *_common()]),
        "audit": ("print the audit summary", cmd_audit, _common()),
        "calibrate": ("odometry calibration with a tape measure: 'umbmark' (the radius ratio "
                      "and the half-track) or 'distance' (the mean radius)", cmd_calibrate, [
            opt("what", help="umbmark or distance", choices=("umbmark", "distance")),
            opt("--robot", help="a bundled robot's name or a robot file", required=True),
            opt("--out", help="directory to write into", type=Path, required=True),
            opt("--measured", help="the filled form: write DIR/robot.toml with [odometry]",
                type=Path, default=None),
            opt("--side", help="umbmark: the square's side (m)", type=float, default=4.0),
            opt("--length", help="distance: the straight run's length (m)", type=float,
                default=5.0),
            *_common()]),
    }


def _version() -> str:
    from . import __version__

    return __version__


def build_parser() -> Parser:
    parser = Parser(prog="sbtwr", description="sbtwr: the self-balancing two-wheeled robot, "
                    "from first-principles model to controller (README.md).",
                    formatter_class=argparse.RawDescriptionHelpFormatter,
                    epilog="exit status: 0 completed and every [targets] entry met; 1 a robot "
                           "fell or a target was missed; 2 user error; 3 internal error")
    parser.add_argument("--version", action="version", version=f"sbtwr {_version()}")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an error (default: off)")
    sub = parser.add_subparsers(dest="cmd", required=True, parser_class=Parser)
    for name, (help_, fn, options) in commands().items():
        p = sub.add_parser(name, help=help_, description=help_,
                           formatter_class=argparse.RawDescriptionHelpFormatter,
                           epilog=_scenario_help() if name == "simulate" else None)
        for o in options:
            kw = dict(o.kw)
            if o.spec is not None:
                d = o.spec.default
                kw.setdefault("default", list(d) if isinstance(d, list | tuple) else d)
            if o.dest == "debug":
                kw["default"] = argparse.SUPPRESS  # keep the top-level flag's value
            p.add_argument(*o.flags, help=o.help_text(), **kw)
        p.set_defaults(fn=fn, _options=tuple(options))
    return parser


def check_options(args: argparse.Namespace) -> None:
    """Every option given on the command line checked by its spec (InputError naming the
    flag)."""
    for o in getattr(args, "_options", ()):
        value = getattr(args, o.dest, None)
        if o.spec is None or value is None:
            continue
        if isinstance(value, list):
            setattr(args, o.dest, [_checked(Opt(o.flags, o.help, getattr(o.spec, "item", o.spec)),
                                            v) for v in value])
        else:
            setattr(args, o.dest, _checked(o, value))


def main(argv: list[str] | None = None) -> int:
    """Run the ``sbtwr`` command; returns the exit status."""
    global _out
    parser = build_parser()
    args = parser.parse_args(argv)
    debug = bool(getattr(args, "debug", False))
    _out = sys.stderr if getattr(args, "json", False) else sys.stdout
    from .core import progress

    progress.quiet(bool(getattr(args, "quiet", False)))
    try:
        check_options(args)
        return int(args.fn(args))
    except Error as err:
        if debug or err.exit_code == EXIT["internal"]:
            traceback.print_exc()
        print(f"sbtwr: error: {one_line(str(err))}", file=sys.stderr)
        return err.exit_code
    except BrokenPipeError:  # stdout closed early (| head): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as err:
        if debug:
            traceback.print_exc()
        print(f"sbtwr: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sbtwr: interrupted", file=sys.stderr)
        return EXIT["interrupted"]
    except Exception:
        traceback.print_exc()
        print("sbtwr: internal error (a bug: please report it with the traceback above)",
              file=sys.stderr)
        return EXIT["internal"]
    finally:
        _out = sys.stdout
        progress.quiet(False)


if __name__ == "__main__":
    raise SystemExit(main())

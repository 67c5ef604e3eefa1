"""The commands of many runs: ``demo``, ``compare``, ``adaptive``, ``montecarlo``, ``robot``,
``estimation``.
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path
from typing import Any

from ..core.errors import EXIT
from .options import set_pairs
from .output import audit_summary, print_json, run_row, say


def slug(label: str) -> str:
    return re.sub(r"[:=,]+", "-", label).strip("-")


def tracking(tr: dict[str, Any], out: Path) -> tuple[list[dict[str, Any]], bool]:
    """The demo's tracking runs: each scenario with each variant into its folder (figures,
    animation for the ``animate`` variants); returns the rows and whether every judged run
    met its targets."""
    from .. import run
    from ..core import progress
    from ..results import animate
    from ..results import export as outdir
    from ..scenario import scenarios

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
        folder = out / (sc.name if not v.label else f"{sc.name}-{slug(v.label)}")
        with outdir.results_dir(folder):
            res.save(folder, log_every=tr["log_every"])
            if v in tr["animate"]:
                animate.write(res, folder / "animation.gif")
        judged = v in tr["judged"]
        ok = ok and (res.passed or not judged)
        rows.append({**run_row(res), "judged": judged, "folder": str(folder.relative_to(out))})
    return rows, ok


def cmd_demo(args: argparse.Namespace) -> int:
    from ..results import export as outdir
    from ..results import html as index
    from ..results import tables as report
    from ..studies import montecarlo, study

    st = study.load(args.study, study.demo_spec())
    extra: dict[str, Any] = {}
    with outdir.results_dir(args.out, command="demo", force=args.force) as out:
        say(audit_summary())
        say()
        rows, ok = tracking(st["tracking"], out)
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
        say(report.terminal(rows, cols))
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
                say(report.terminal(summ, montecarlo.SUMMARY_COLUMNS))
                extra[mc["out"]] = summ
        index.write(out, "sbtwr demo: " + st["description"])
    if args.json:
        print_json({"runs": rows, "passed": ok, **extra})
    say(f"\nresults, figures and tables in {args.out}/ (open {args.out}/index.html)")
    return EXIT["ok"] if ok else EXIT["missed"]


def _scenario_names(arg: str | None) -> list[str] | None:
    """The ``--scenarios`` list (comma-separated), each name checked; None: the study's own."""
    from ..scenario import scenarios

    if not arg:
        return None
    names = [n.strip() for n in arg.split(",") if n.strip()]
    for n in names:
        scenarios.resolve(n, None, "--scenarios")
    return names


def _study_command(args: argparse.Namespace, command: str, spec: Any,
                   run: Callable[..., list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Load ``--study`` against ``spec`` and run it into the results folder ``--out``."""
    from ..results import export as outdir
    from ..studies import study

    st = study.load(args.study, spec)
    names = _scenario_names(args.scenarios)
    with outdir.results_dir(args.out, command=command, force=args.force) as out:
        return run(st, out, names)


def cmd_compare(args: argparse.Namespace) -> int:
    from ..results import tables as report
    from ..studies import study

    rows = _study_command(args, "compare", study.compare_spec(), study.run_compare)
    if args.json:
        print_json(rows)
    else:
        table, cols = study.pivot(rows)
        say(report.terminal(table, cols))
        say(f"\nthe controllers side by side in {args.out}/ (compare.md, compare.json, "
            "compare.png)")
    return EXIT["ok"]


def cmd_adaptive(args: argparse.Namespace) -> int:
    from ..results import tables as report
    from ..studies import study

    rows = _study_command(args, "adaptive", study.adaptive_spec(), study.run_adaptive)
    if args.json:
        print_json(rows)
    else:
        say(report.terminal(rows, study.STUDY_COLUMNS))
        say(f"\nadaptive study in {args.out}/ (adaptive.md, *.json, *.png)")
    return EXIT["ok"]


def cmd_montecarlo(args: argparse.Namespace) -> int:
    from ..results import export as outdir
    from ..results import tables as report
    from ..run import Variant
    from ..scenario import scenarios
    from ..studies import montecarlo

    for v in args.variants:
        Variant.parse(v, None, "--variants")
    scenarios.resolve(args.scenario, None, "--scenario")
    s = montecarlo.Settings(
        n=args.n, seed=args.seed, scenario=args.scenario, variants=tuple(args.variants),
        spread=args.spread, success_error=args.success_error, duration=args.duration,
        boundary_layer=args.phi, changes=set_pairs(args.set))
    montecarlo.check(s, where=None)
    with outdir.results_dir(args.out, command="montecarlo", force=args.force) as out:
        results = montecarlo.run(s, workers=args.workers, scheduler=args.scheduler)
        summ = montecarlo.write(out, results, s)
    if args.json:
        print_json({"meta": montecarlo.meta(s), "summary": summ})
    else:
        say(report.terminal(summ, montecarlo.SUMMARY_COLUMNS))
        say(f"\nMonte Carlo results in {args.out}/ (summary.md, summary.json, "
            f"montecarlo.json, {montecarlo.file_stem(s)}.png)")
    return EXIT["ok"]


def cmd_robot(args: argparse.Namespace) -> int:
    """The whole-robot Monte Carlo (runtime/robot_mc.py) of a study file."""
    from ..results import export as outdir
    from ..results import tables as report
    from ..studies import robot_montecarlo as robot_mc

    overrides = {"n": args.n} if args.n is not None else {}
    st = robot_mc.load(args.study, **overrides)
    with outdir.results_dir(args.out, command="robot", force=args.force) as out:
        results = robot_mc.run(st, workers=args.workers, scheduler=args.scheduler)
        summ = robot_mc.write(out, results, st)
    if args.json:
        print_json({"summary": summ})
    else:
        say(report.terminal(summ, robot_mc.SUMMARY_COLUMNS))
        n_fail = sum(not r["success"] for r in results)
        say(f"\nwhole-robot Monte Carlo in {args.out}/ (summary.md, summary.json, "
            f"robot_mc.json{', failures/*.toml' if n_fail else ''})")
    return EXIT["ok"]


def cmd_estimation(args: argparse.Namespace) -> int:
    """The estimation study (runtime/estimation_study.py)."""
    from ..results import export as outdir
    from ..studies import estimation as estimation_study

    with outdir.results_dir(args.out, command="estimation", force=args.force) as out:
        estimation_study.write(out, quick=args.quick)
    say((args.out / "estimation.md").read_text())
    return EXIT["ok"]

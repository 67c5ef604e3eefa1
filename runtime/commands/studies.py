"""The commands of many runs: ``compare``, ``adaptive``, ``montecarlo``, ``robot``,
``estimation`` (``demo``: ``demo.py``).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from ..core.errors import EXIT
from .options import set_pairs
from .output import print_json, say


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

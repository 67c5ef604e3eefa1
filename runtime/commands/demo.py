"""``sbtwr demo``: the tracking runs, the comparison, the adaptive study and the Monte Carlo
studies into one results folder, the independent parts on every core.

The parts before the Monte Carlo studies (each tracking run with its figures and animation,
the comparison, the adaptive study) are jobs of one pool of processes, the longest first; the
Monte Carlo studies then spread their runs over the cores themselves (``studies.batch``). Every
job writes its own sub-folder of the demo's results transaction and returns its rows: the
output is the serial demo's, printed in the same order once the jobs are done. The pool forks
(the workers inherit the open transaction and the figure options); without ``fork``, or on one
core, the jobs run one after another in this process.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import re
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import fields
from pathlib import Path
from typing import Any

from ..core.errors import EXIT
from .output import audit_summary, print_json, run_row, say


def slug(label: str) -> str:
    return re.sub(r"[:=,]+", "-", label).strip("-")


def planned_runs(tr: dict[str, Any]) -> list[tuple[Any, Any]]:
    """The tracking runs (scenario, variant): each scenario with each variant, a variant that
    repeats another (same controller, gains and model) skipped."""
    from .. import run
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
    return planned


def track_one(sc: Any, v: Any, tr: dict[str, Any], out: Path) -> dict[str, Any]:
    """One tracking run into its folder (figures, and the animation for the ``animate``
    variants); its row (``judged``: its targets decide the exit status)."""
    from .. import run
    from ..results import animate
    from ..results import export as outdir

    res = run.run_scenario(sc, v, theta_every=tr["theta_every"])
    folder = out / (sc.name if not v.label else f"{sc.name}-{slug(v.label)}")
    with outdir.results_dir(folder):
        res.save(folder, log_every=tr["log_every"])
        if v in tr["animate"]:
            animate.write(res, folder / "animation.gif")
    return {**run_row(res), "judged": v in tr["judged"],
            "folder": str(folder.relative_to(out))}


def compare_job(study_name: str, out: Path) -> list[dict[str, Any]]:
    """The comparison study into ``out``; its rows."""
    from ..results import export as outdir
    from ..studies import study

    cs = study.load(study_name, study.compare_spec())
    with outdir.results_dir(out) as sub:
        return study.run_compare(cs, sub)


def adaptive_job(study_name: str, out: Path) -> list[dict[str, Any]]:
    """The adaptive study into ``out``; its comparison rows."""
    from ..results import export as outdir
    from ..studies import study

    ad = study.load(study_name, study.adaptive_spec())
    with outdir.results_dir(out) as sub:
        return study.run_adaptive(ad, sub)


#: The jobs of the running ``run_jobs``: forked workers inherit them and are sent an index
#: (a scenario holds its reference's closures, which do not pickle).
_JOBS: list[tuple[str, Callable[..., Any], tuple[Any, ...]]] = []


def _job(k: int) -> Any:
    from ..core import progress

    progress.quiet(True)  # the parent draws one bar over the jobs
    _, fn, args = _JOBS[k]
    return fn(*args)


def run_jobs(jobs: list[tuple[str, Callable[..., Any], tuple[Any, ...]]],
             workers: int | None = None) -> dict[str, Any]:
    """{name: fn(*args)} for ``jobs`` (name, function, arguments), the first ones first (list
    the longest first): on ``workers`` forked processes (default: the cores), or in this
    process (one worker, or no ``fork``). The results must pickle."""
    from ..core import progress

    workers = min(workers or os.cpu_count() or 1, len(jobs))
    if workers <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return {name: fn(*args) for name, fn, args in progress.track(jobs, "demo", unit="job")}
    done: dict[str, Any] = {}
    _JOBS[:] = jobs
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"))
    try:
        futures: dict[Future[Any], str] = {pool.submit(_job, k): name
                                           for k, (name, _, _) in enumerate(jobs)}
        with progress.bar(len(jobs), "demo", unit="job") as bar:
            for fut in as_completed(futures):
                done[futures[fut]] = fut.result()
                bar.update()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        _JOBS.clear()
    return done


def _montecarlo(st: dict[str, Any], out: Path, extra: dict[str, Any]) -> None:
    from ..results import export as outdir
    from ..results import tables as report
    from ..studies import montecarlo

    for mc in st["montecarlo"]:
        s = montecarlo.Settings(**{f.name: mc[f.name] for f in fields(
            montecarlo.Settings) if f.name in mc and f.name != "variants"},
            variants=tuple(v.label for v in mc["variants"]))
        say(f"\nMonte Carlo ({s.n} plants, {montecarlo.layer_text(s)}) -> {mc['out']}/ ...")
        with outdir.results_dir(out / mc["out"]) as sub:
            results = montecarlo.run(s)
            summ = montecarlo.write(sub, results, s)
        say(report.terminal(summ, montecarlo.SUMMARY_COLUMNS))
        extra[mc["out"]] = summ


def _write_tracking(rows: list[dict[str, Any]], st: dict[str, Any], out: Path) -> None:
    """metrics.md and metrics.json of the tracking runs, and their table on the terminal."""
    from ..results import tables as report

    cols = (*report.RUN_COLUMNS, report.Col("judged", "decides the exit status", kind="text"),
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


def cmd_demo(args: argparse.Namespace) -> int:
    from ..results import export as outdir
    from ..results import html as index
    from ..studies import study

    st = study.load(args.study, study.demo_spec())
    extra: dict[str, Any] = {}
    with outdir.results_dir(args.out, command="demo", force=args.force) as out:
        say(audit_summary())
        say()
        jobs: list[tuple[str, Callable[..., Any], tuple[Any, ...]]] = []
        if not args.quick and st["adaptive"]["study"]:  # the longest job first
            jobs.append(("adaptive", adaptive_job, (st["adaptive"]["study"], out / "adaptive")))
        if not args.quick and st["compare"]["study"]:
            jobs.append(("compare", compare_job, (st["compare"]["study"], out / "compare")))
        planned = planned_runs(st["tracking"])
        jobs += [(f"tracking {k}", track_one, (sc, v, st["tracking"], out))
                 for k, (sc, v) in enumerate(planned)]
        done = run_jobs(jobs)
        rows = [done[f"tracking {k}"] for k in range(len(planned))]
        ok = all(r["passed"] or not r["judged"] for r in rows)
        _write_tracking(rows, st, out)
        if "compare" in done:
            extra["compare"] = done["compare"]
            say("\nthe controllers side by side ...")
            say((out / "compare" / "compare.md").read_text().split("## Every scenario")[0]
                .split("## Against the LQR baseline")[-1].strip())
        if "adaptive" in done:
            extra["adaptive"] = done["adaptive"]
            say("\nadaptive study: adaptive/adaptive.md")
        if not args.quick:
            _montecarlo(st, out, extra)
        index.write(out, "sbtwr demo: " + st["description"])
    if args.json:
        print_json({"runs": rows, "passed": ok, **extra})
    say(f"\nresults, figures and tables in {args.out}/ (open {args.out}/index.html)")
    return EXIT["ok"] if ok else EXIT["missed"]

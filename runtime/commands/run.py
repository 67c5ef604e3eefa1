"""The commands of one run: ``simulate``, ``pil``, ``animate``, ``audit``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from ..core.errors import EXIT
from ..identify import commands as identify_commands
from .options import set_pairs
from .output import audit_records, audit_summary, print_json, say


def cmd_simulate(args: argparse.Namespace) -> int:
    from ..results import export as outdir
    from ..results import tables as report
    from ..run import Variant, run_scenario
    from ..scenario import scenarios

    changes = set_pairs(args.set)
    path = scenarios.resolve(args.scenario, None, "--scenario")
    sc = scenarios.load(path, changes, origin="--set")
    if args.duration is not None:
        sc = sc.updated({"duration": args.duration}, origin="--duration")
    if args.log_every is not None:
        sc = sc.updated({"simulation.log_every": args.log_every}, origin="--log-every")
    variant = Variant(controller=args.controller, paper_gains=args.paper_gains)
    sensor_log = args.sensor_log is not None or (sc.sensors is not None and sc.sensors.log)
    if sensor_log:
        identify_commands.loggable(sc)
    with outdir.results_dir(args.out, command="simulate", force=args.force) as out:
        res = run_scenario(sc, variant, allow_infeasible=args.allow_infeasible,
                           backend=getattr(args, "backend", None))
        written = res.save(out, plots=not args.no_plots, csv=args.csv)
        if sensor_log:
            written += identify_commands.write_sensor_log(res, out, args.sensor_log)
        if res.firmware is not None:
            from ..target import pil_report

            written += pil_report.write(out, res, getattr(args, "mhz", 168.0))
            if not args.json:
                say((Path(out) / "firmware.md").read_text())
    row = json.loads((Path(args.out) / "metrics.json").read_text())
    if args.json:
        print_json(row)
    else:
        say(report.terminal([row], report.RUN_COLUMNS))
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


def cmd_animate(args: argparse.Namespace) -> int:
    from ..results import animate
    from ..results import export as outdir
    from ..results import result as results

    res = results.load(args.results)
    fmt = args.format or ("mp4" if animate.ffmpeg() else "gif")
    path = Path(args.out or (Path(args.results) / f"animation.{fmt}"))
    # written beside under a temporary name, then renamed: never a half-written animation
    part = path.with_name(f".{path.name}.part-{os.getpid()}{path.suffix}")
    try:
        animate.write(res, part, fps=args.fps, fmt=fmt)
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)
    if path.resolve().parent == Path(args.results).resolve():
        outdir.register(Path(args.results), [path])
    size = Path(path).stat().st_size / 1e6
    if args.json:
        print_json({"animation": str(path), "bytes": Path(path).stat().st_size})
    else:
        say(f"animation of {res.title} in {path} ({size:.1f} MB)")
    return EXIT["ok"]


def cmd_audit(args: argparse.Namespace) -> int:
    if args.json:
        print_json(audit_records())
    else:
        say(audit_summary())
    return EXIT["ok"]


def cmd_calibrate(args: argparse.Namespace) -> int:
    """``sbtwr calibrate umbmark|distance``: the forms and scenarios, or with ``--measured`` the
    robot file with its calibrated ``[odometry]`` (``sbtwr.calibration``)."""
    from ..calibration import distance, umbmark

    mod = umbmark if args.what == "umbmark" else distance
    if args.measured is not None:
        written = mod.calibrate(args.robot, args.measured, args.out)
    elif args.what == "umbmark":
        written = umbmark.forms(args.robot, args.out, args.side)
    else:
        written = distance.forms(args.robot, args.out, args.length, args.runs)
    for path in written:
        say(f"wrote {path}")
    return EXIT["ok"]

"""The command-line side of identification: ``sbtwr identify``, ``sbtwr excite`` and the
sensor-log writer of ``sbtwr simulate`` (``runtime/cli.py`` takes the commands from here).

Light to import: everything heavy is imported when a command runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..core.schema import Number


def _dump(payload: Any) -> None:
    json.dump(payload, sys.stdout, indent=2, default=float)
    sys.stdout.write("\n")


def loggable(sc: Any) -> int:
    """``logs.loggable``: refuse a scenario that cannot write a sensor log before it runs."""
    from .logs import loggable as check

    return check(sc)


def write_sensor_log(res: Any, out: Path, path: Path | None) -> list[Path]:
    """The run's sensor log: at ``path`` (--sensor-log) and, with [sensors] log = true,
    sensor_log.csv in the results folder (returned, as a file of the folder)."""
    from . import logs

    log = logs.from_result(res)
    written = []
    if res.scenario.sensors.log:
        written.append(logs.write(out / "sensor_log.csv", log))
    if path is not None:
        logs.write(path, log)
    return written


def cmd_identify(args: argparse.Namespace) -> int:
    from .run import identify

    ident = identify(args.log, args.robot, out=args.out, valid=args.valid,
                     plots=not args.no_plots)
    if args.json:
        _dump(ident.summary)
        return 0
    st = ident.summary["statistics"]
    for row in st["parameters"]:
        print(f"{row['name']:>20} = {row['estimate']:.6g}  (95 %: {row['low95']:.6g} .. "
              f"{row['high95']:.6g})")
    print(f"identifiability: {st['verdict']['summary']}")
    for w in ident.summary["warnings"]:
        print(f"warning: {w}")
    print(f"results in {args.out}/ (robot.toml, identify.md, identify.json)")
    return 0


def cmd_excite(args: argparse.Namespace) -> int:
    from . import excite

    def say(line: str) -> None:  # progress: stderr, sbtwr's prefix, silent with --quiet
        if not args.quiet:
            print(f"sbtwr: excite: {line}", file=sys.stderr)

    design = excite.design(args.robot, args.out, duration=args.duration, say=say)
    if args.json:
        _dump(design)
        return 0
    print(f"expected 95 % intervals of the experiment {design['scenario']} "
          "(the prior model, its sensors' noise):")
    print(excite.table(design["expected"]))
    print(excite.margin_text(design["margins"], design["shrink"]))
    return 0


def commands(opt: Callable[..., Any], common: Callable[[], list[Any]]
             ) -> dict[str, tuple[str, Callable[[argparse.Namespace], int], list[Any]]]:
    """``identify`` and ``excite`` in ``cli.commands``' form (``opt`` and ``common`` are the
    CLI's option factory and its common options)."""
    robot = "the prior robot file with [sensors] and [identify]"
    return {
        "identify": ("grey-box identification of a robot's parameters from its sensor log "
                     "(docs/identify.md)", cmd_identify, [
            opt("log", help="the sensor log (CSV: t, gyro_*, accel_*, enc_*, voltage_* or "
                "torque_*, [current_*])", shown="required"),
            opt("--robot", help=robot, required=True),
            opt("--out", help="results directory (robot.toml, identify.md, identify.json)",
                type=Path, required=True),
            opt("--valid", help="a held-out log to judge the fit on", type=Path,
                shown="the last quarter of LOG"),
            opt("--no-plots", help="write no figures", action="store_true"),
            *common()]),
        "excite": ("design an identification experiment on the prior model (a multisine "
                   "scenario, D-optimal over a family; docs/identify.md)", cmd_excite, [
            opt("--robot", help=robot, required=True),
            opt("--out", help="directory for excite.toml", type=Path, required=True),
            opt("--duration", help="length of the experiment",
                spec=Number("s", default=30.0, gt=0.0)),
            *common()]),
    }

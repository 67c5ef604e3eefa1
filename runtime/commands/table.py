"""The table of subcommands: name -> (help, function, options).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from ..core.schema import Number
from ..identify import commands as identify_commands
from .options import Opt, common_opts, figure_opts, force_opt, opt, set_opt
from .run import cmd_animate, cmd_audit, cmd_calibrate, cmd_pil, cmd_simulate
from .studies import (
    cmd_adaptive,
    cmd_compare,
    cmd_demo,
    cmd_estimation,
    cmd_montecarlo,
    cmd_robot,
)

Table = dict[str, tuple[str, Callable[[argparse.Namespace], int], list[Opt]]]


def commands() -> Table:
    """Subcommand -> (help, function, options)."""
    return {**_run_commands(), **_study_commands(), **_sweep_commands()}


def _simulate_opts() -> list[Opt]:
    """The options of ``simulate`` (and ``pil``)."""
    from ..control import controllers
    from ..core.schema import Integer

    return [
        opt("--scenario", help="bundled scenario name or TOML file", required=True),
        opt("--out", help="results directory, written fresh", type=Path, required=True),
        opt("--controller", help="the controller", choices=controllers.kinds(),
            shown="the scenario's [controller] kind"),
        opt("--paper-gains", help="use the generated default gains (the paper's), not the "
            "scenario's overrides", action="store_true"),
        opt("--duration", help="simulated time", spec=Number("s", default=None, gt=0.0),
            shown="the scenario's duration"),
        set_opt("the scenario"),
        opt("--allow-infeasible", help="run even if the reference needs more tilt or "
            "torque than the robot has", action="store_true"),
        opt("--no-plots", help="write no figures", action="store_true"),
        opt("--csv", help="also write timeseries.csv (the same series as timeseries.npz)",
            action="store_true"),
        opt("--log-every", help="timeseries.npz keeps every N-th sample (the metrics and "
            "figures use every sample)", spec=Integer(default=None, ge=1), metavar="N",
            shown="the scenario's [simulation] log_every: 1 up to 100 s, 10 beyond"),
        opt("--sensor-log", help="write the run's sensor log (the CSV sbtwr identify "
            "reads; needs [sensors])", type=Path, metavar="FILE.csv",
            shown="none ([sensors] log = true writes sensor_log.csv)"),
        *figure_opts(), force_opt(),
    ]


def _run_commands() -> Table:
    simulate_opts = _simulate_opts()
    return {
        "simulate": ("simulate one scenario", cmd_simulate, [*simulate_opts, *common_opts()]),
        "pil": ("processor-in-the-loop: the scenario with the firmware on the emulated "
                "Cortex-M4F (QEMU), the host playing plant, motors and sensors "
                "(docs/firmware.md)", cmd_pil, [
            *simulate_opts,
            opt("--mhz", help="clock of the utilisation figures (one cycle per instruction)",
                spec=Number("MHz", default=168.0, gt=0.0)),
            *common_opts()]),
        **identify_commands.commands(opt, common_opts),
    }


def _study_commands() -> Table:
    return {
        "demo": ("the paper's scenarios, every bundled scenario side by side, the adaptive "
                 "study and the Monte Carlo study, with results/index.html",
                 cmd_demo, [
            opt("--out", help="results directory, written fresh", type=Path,
                default=Path("results")),
            opt("--quick", help="only the tracking scenarios (no comparison, no adaptive "
                "study, no Monte Carlo)", action="store_true"),
            opt("--study", help="the demo's study file (bundled name or TOML file)",
                default="demo"),
            *figure_opts(), force_opt(), *common_opts()]),
        "compare": ("every bundled scenario with each controller, side by side (smc, fbfn, "
                    "lqr)", cmd_compare, [
            opt("--out", help="results directory, written fresh", type=Path,
                default=Path("results/compare")),
            opt("--study", help="the comparison file (bundled name or TOML file)",
                default="compare"),
            opt("--scenarios", help="comma-separated scenarios", shown="the study's"),
            *figure_opts(), force_opt(), *common_opts()]),
        "animate": ("an animation of a results folder (GIF, or MP4 where ffmpeg is "
                    "installed)", cmd_animate, [
            opt("results", help="a results folder written by simulate or demo",
                shown="required"),
            opt("--out", help="the animation file", type=Path,
                shown="<results>/animation.gif (.mp4 with ffmpeg)"),
            opt("--format", help="gif or mp4", choices=("gif", "mp4"),
                shown="mp4 where ffmpeg is installed, else gif"),
            opt("--fps", help="frames per second of simulated time", type=float, default=10.0),
            *common_opts()]),
        "adaptive": ("parameter-variation comparison and learning-rate and rule-count sweeps "
                     "of the adaptive controller", cmd_adaptive, [
            opt("--out", help="results directory, written fresh", type=Path,
                default=Path("results/adaptive")),
            opt("--study", help="the study file (bundled name or TOML file)",
                default="adaptive"),
            opt("--scenarios", help="comma-separated scenarios for the comparison",
                shown="the study's"),
            *figure_opts(), force_opt(), *common_opts()]),
    }


def _sweep_commands() -> Table:
    from ..core.schema import Integer, Text
    from ..studies import montecarlo

    mc = montecarlo.settings_spec()
    return {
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
            set_opt("the scenario"),
            opt("--out", help="results directory, written fresh", type=Path,
                default=Path("results/montecarlo")),
            *figure_opts(), force_opt(), *common_opts()]),
        "robot": ("whole-robot Monte Carlo: sensors, estimator, motors and parameter spread "
                  "drawn per run (a study file, the bundled study robot)", cmd_robot, [
            opt("--study", help="the study file (bundled name or TOML file)", default="robot"),
            opt("--n", help="draws per scenario", spec=Integer(default=None, ge=1),
                shown="the study's"),
            opt("--workers", help="local processes", spec=Integer(default=None, ge=1),
                shown="all cores"),
            opt("--scheduler", help="Dask scheduler address (tcp://host:8786)",
                spec=Text(default=None, nonempty=True), shown="local processes"),
            opt("--out", help="results directory, written fresh", type=Path,
                default=Path("results/robot")),
            force_opt(), *common_opts()]),
        "estimation": ("ideal vs estimated state, the boundary layer under noise, the "
                       "estimators' consistency", cmd_estimation, [
            opt("--out", help="results directory", type=Path,
                default=Path("results/estimation")),
            opt("--quick", help="line, circle and figure-eight only, three layers",
                action="store_true"),
            *figure_opts(), force_opt(), *common_opts()]),
        "audit": ("print the audit summary", cmd_audit, common_opts()),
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
            opt("--runs", help="distance: the straight runs to tape (the mean scale is used)",
                type=int, default=3),
            *common_opts()]),
    }

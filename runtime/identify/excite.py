"""``sbtwr excite``: an experiment worth logging, designed on the prior model.

A family of closed-loop experiments on the prior robot (its own file as plant and controller
model, its [sensors], the sliding-mode controller through the motors): multisine references
(``shape = "multisine"``) over frequency bands and amplitudes, the frequencies dealt
alternately to the speed and the yaw rate (no frequency drives both). Each candidate is
simulated; one that falls, needs an infeasible reference (``scenario.feasibility``) or holds
the voltage at the supply on more than ``MAX_SATURATED`` of the periods is dropped. The rest
are scored by the D-criterion: log det of the Fisher information of the free entries (in
units of their scales) from the simulated log at the prior's values, on the segments the fit
would select (``fit._covariance`` at the true states). The best is written as a scenario,
and its expected 95 % intervals are printed.

Not here yet: a torque dither on top of the controller's output (the loop has no hook for it).
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import InputError
from ..run import run_scenario
from ..scenario import scenarios
from ..scenario.feasibility import FeasibilityError
from . import fit, logs, problem
from . import prior as prior_mod

MAX_SATURATED = 0.05
BANDS = ((0.1, 1.0), (0.2, 2.0), (0.3, 4.0))  # Hz
SPEEDS = (0.15, 0.3)  # m/s, the speed multisine's rms-like total amplitude
YAWS = (0.6, 1.2)  # rad/s
COMPONENTS = 6


def candidates() -> list[dict[str, Any]]:
    """The family's [reference] tables."""
    out = []
    for (lo, hi), sv, sw in itertools.product(BANDS, SPEEDS, YAWS):
        f = np.geomspace(lo, hi, COMPONENTS)
        speed_amp = [sv / math.sqrt(COMPONENTS / 2) if i % 2 == 0 else 0.0
                     for i in range(COMPONENTS)]
        yaw_amp = [0.0 if i % 2 == 0 else sw / math.sqrt(COMPONENTS / 2)
                   for i in range(COMPONENTS)]
        out.append({"shape": "multisine", "speed": 0.0,
                    "frequencies": [round(float(x), 4) for x in f],
                    "speed_amplitudes": [round(a, 4) for a in speed_amp],
                    "yaw_amplitudes": [round(a, 4) for a in yaw_amp], "ramp": 2.0})
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, tuple):
        return _toml_value(list(v))
    return repr(float(v)) if isinstance(v, float) else str(v)


def scenario_text(pr: prior_mod.Prior, reference: dict[str, Any], duration: float) -> str:
    """The experiment as a scenario file (the prior as plant and controller model)."""
    robot = str(Path(pr.source).resolve())
    m = pr.robot.motors
    lines = ["# Written by `sbtwr excite` (runtime/identify/excite.py): an identification "
             "experiment", f"# for {pr.source}; run it with `sbtwr simulate` or on the robot "
             "and identify its log.", 'name = "excite"',
             'description = "multisine speed and yaw-rate experiment for sbtwr identify"',
             f"duration = {duration!r}", "", "[plant]", f'parameters = "{robot}"', "",
             "[controller]", 'kind = "smc"', f'parameters = "{robot}"']
    if m is not None:
        tau = m["gear_ratio"] * m["torque_constant"] * m["current_max"] - m["coulomb"]
        lines += ['output = "voltage"', f"gains = {{ tau_max = {tau!r} }}", "",
                  "[simulation]", "substeps = 4"]
    s = pr.sensors
    lines += ["", "[reference]", *(f"{k} = {_toml_value(v)}" for k, v in reference.items()),
              "", "[sensors]", f"delay = {s.delay!r}", f"seed = {s.seed}", "log = true",
              f"imu = {{ mount = {list(s.imu.mount)!r}, pitch_offset = {s.imu.pitch_offset!r}, "
              f"gyro_bias = {list(s.imu.gyro_bias)!r},"
              f" accel_bias = {list(s.imu.accel_bias)!r}, gyro_noise = {s.imu.gyro_noise!r}, "
              f"accel_noise = {s.imu.accel_noise!r} }}",
              f"encoders = {{ counts_per_rev = {s.encoders.counts_per_rev} }}"]
    return "\n".join(lines) + "\n"


def information(pr: prior_mod.Prior, res: Any) -> np.ndarray | None:
    """The covariance of the free entries' deltas expected from a simulated run (None if it
    fell or saturated)."""
    if res.fell:
        return None
    sat = res.sim.motor[:, -1] if res.sim.motor is not None else np.zeros(1)
    if float(np.mean(sat > 0.5)) > MAX_SATURATED:
        return None
    log = logs.from_result(res)
    pb = problem.build(log, pr)
    S = pb.S0.copy()
    names = pb.model.state_names
    x = res.x[:log.n]
    for i, name in enumerate(("alpha", "omega_alpha", "v", "omega")):
        S[:, names.index(name)] = x[:, 3 + i]
    pb = type(pb)(**{**pb.__dict__, "S0": S})
    seconds = float(pr.settings["segment_seconds"])
    segs = fit.select_segments(problem.excitation(log), range(0, log.n), seconds,
                               int(pr.settings["segments"]), log.dt)
    _, start, _, rfun = fit.build(pb, segs)
    return fit.covariance_at(rfun, start["x0"], len(pr.free))


def design(robot: str | Path, out: str | Path, duration: float = 30.0,
           say: Any = print) -> dict[str, Any]:
    """Simulate the family on the prior, pick the D-optimal candidate, write
    ``out/excite.toml``; returns the table of expected 95 % intervals."""
    pr = prior_mod.load(robot)
    scale = pr.scales()
    best: tuple[float, dict[str, Any], np.ndarray] | None = None
    for k, ref in enumerate(candidates()):
        text = scenario_text(pr, ref, duration)
        try:
            sc = scenarios.load(_parse(text))
            res = run_scenario(sc)
        except FeasibilityError:
            continue
        cov = information(pr, res)
        if cov is None:
            continue
        sign, logdet = np.linalg.slogdet(cov)
        score = -logdet if sign > 0 else -math.inf
        say(f"candidate {k + 1}/{len(candidates())}: band {ref['frequencies'][0]:g}-"
            f"{ref['frequencies'][-1]:g} Hz, D-criterion {score:.1f}")
        if best is None or score > best[0]:
            best = (score, ref, cov)
    if best is None:
        raise InputError(f"{pr.source}: no candidate experiment stayed feasible on the prior "
                         "model (every one fell, saturated or needed too much tilt)")
    _, ref, cov = best
    half = 1.959963984540054 * np.sqrt(np.maximum(np.diag(cov), 0.0)) * scale
    q0 = pr.q0[list(pr.free_index())]
    rows = [{"name": n, "prior": float(v), "expected_half_width95": float(h)}
            for n, v, h in zip(pr.free, q0, half, strict=True)]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "excite.toml").write_text(scenario_text(pr, ref, duration))
    return {"reference": ref, "expected": rows, "scenario": str(out / "excite.toml")}


def _parse(text: str) -> dict[str, Any]:
    return tomllib.loads(text)


def table(rows: Sequence[dict[str, Any]]) -> str:
    lines = [f"{'entry':>20}  {'prior':>12}  expected 95 % +-"]
    for r in rows:
        rel = (f" ({100 * r['expected_half_width95'] / abs(r['prior']):.2g} %)"
               if r["prior"] else "")
        lines.append(f"{r['name']:>20}  {r['prior']:12.5g}  {r['expected_half_width95']:.3g}"
                     f"{rel}")
    return "\n".join(lines)

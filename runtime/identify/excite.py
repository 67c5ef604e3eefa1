"""``sbtwr excite``: an experiment worth logging, designed on the prior model.

A family of closed-loop experiments on the prior robot (its own file as plant and controller
model, its [sensors], the sliding-mode controller through the motors): multisine references
(``shape = "multisine"``) over frequency bands and amplitudes, the frequencies dealt
alternately to the speed and the yaw rate (no frequency drives both), with and without a
torque dither on the controller's output (``[reference] dither``, ``scenario.multisine``).

The limits: each candidate is simulated closed loop on the prior model; its margins are
1 - peak / limit for the tilt (``feasibility.TILT_LIMIT``), the voltage (``voltage_max``; the
fraction of periods at the supply at most ``MAX_SATURATED``) and the current
(``current_max``). A candidate that falls, needs an infeasible reference or leaves a margin
below 0 is shrunk (every amplitude, the dither's too, times ``SHRINK``) and simulated again, at
most ``SHRINKS`` times; one that never fits is dropped. The rest are scored by the
D-criterion: log det of the Fisher information of the free entries (in units of their
scales) from the simulated log at the prior's values, on the segments the fit would select
(``fit.covariance_at`` at the true states), so the dither's information is counted as the
multisine's. The best is written as a scenario; its expected 95 % intervals and margins are
printed.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core import layout
from ..core.errors import InputError
from ..run import run_scenario
from ..scenario import scenarios
from ..scenario.feasibility import TILT_LIMIT, FeasibilityError
from ..sim.config import MOTOR_SERIES
from . import fit, logs, problem
from . import prior as prior_mod

MAX_SATURATED = 0.05
BANDS = ((0.1, 1.0), (0.2, 2.0), (0.3, 4.0))  # Hz
SPEEDS = (0.15, 0.3)  # m/s, the speed multisine's rms-like total amplitude
YAWS = (0.6, 1.2)  # rad/s
COMPONENTS = 6
#: The torque dither's RMS per wheel as fractions of the motors' torque at the wheel at
#: current_max (0: none), and its band [Hz] (above the balance loop, below the Nyquist rate).
DITHERS = (0.0, 0.05)
DITHER_BAND = [5.0, 40.0]
#: A candidate beyond a limit is shrunk by this factor, at most SHRINKS times.
SHRINK = 0.7
SHRINKS = 3


def tau_max(pr: prior_mod.Prior) -> float:
    """The motors' torque at the wheel at current_max less the Coulomb friction [N m] (the
    controller's limit in ``scenario_text``); 0 for a torque-driven robot."""
    m = pr.robot.motors
    return 0.0 if m is None else (abs(m["gear_ratio"]) * m["torque_constant"] * m["current_max"]
                                  - m["coulomb"])


def candidates(pr: prior_mod.Prior | None = None) -> list[dict[str, Any]]:
    """The family's [reference] tables (the dither needs the prior's motors)."""
    torque = tau_max(pr) if pr is not None else 0.0
    dithers = [d for d in DITHERS if d == 0.0 or torque > 0.0]
    out = []
    for (lo, hi), sv, sw, dr in itertools.product(BANDS, SPEEDS, YAWS, dithers):
        f = np.geomspace(lo, hi, COMPONENTS)
        speed_amp = [sv / math.sqrt(COMPONENTS / 2) if i % 2 == 0 else 0.0
                     for i in range(COMPONENTS)]
        yaw_amp = [0.0 if i % 2 == 0 else sw / math.sqrt(COMPONENTS / 2)
                   for i in range(COMPONENTS)]
        out.append({"shape": "multisine", "speed": 0.0,
                    "frequencies": [round(float(x), 4) for x in f],
                    "speed_amplitudes": [round(a, 4) for a in speed_amp],
                    "yaw_amplitudes": [round(a, 4) for a in yaw_amp], "ramp": 2.0})
        if dr:
            out[-1]["dither"] = {"amplitude": round(dr * torque, 5), "band": DITHER_BAND}
    return out


def shrunk(reference: dict[str, Any], factor: float) -> dict[str, Any]:
    """``reference`` with every amplitude (speed, yaw, dither) times ``factor``."""
    out = dict(reference)
    for key in ("speed_amplitudes", "yaw_amplitudes"):
        out[key] = [round(a * factor, 5) for a in reference[key]]
    if "dither" in reference:
        out["dither"] = {**reference["dither"],
                         "amplitude": round(reference["dither"]["amplitude"] * factor, 6)}
    return out


def margins(pr: prior_mod.Prior, res: Any) -> dict[str, float]:
    """1 - peak / limit of a simulated run for the tilt, the voltage and the current, and the
    fraction of periods at the supply (module docstring); -inf if it fell."""
    if res.fell:
        return {"tilt": -math.inf, "voltage": -math.inf, "current": -math.inf,
                "saturated": 1.0}
    alpha = res.x[:, layout.state().index("alpha")]
    out = {"tilt": 1.0 - float(np.max(np.abs(alpha))) / TILT_LIMIT}
    m, motor = pr.robot.motors, res.sim.motor
    if m is not None and motor is not None:
        cols = [name for name, _ in MOTOR_SERIES]
        volts = motor[:, [cols.index("V_r"), cols.index("V_l")]]
        amps = motor[:, [cols.index("i_r"), cols.index("i_l")]]
        out["voltage"] = 1.0 - float(np.max(np.abs(volts))) / m["voltage_max"]
        out["current"] = 1.0 - float(np.max(np.abs(amps))) / m["current_max"]
        out["saturated"] = float(np.mean(motor[:, cols.index("saturated")] > 0.5))
    return out


def fits(m: dict[str, float]) -> bool:
    """Within the limits: tilt and current margins >= 0, the supply held on at most
    ``MAX_SATURATED`` of the periods (the voltage margin is 0 whenever it is held)."""
    return (m["tilt"] >= 0.0 and m.get("current", 0.0) >= -1e-9
            and m.get("saturated", 0.0) <= MAX_SATURATED)


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, tuple):
        return _toml_value(list(v))
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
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
        lines += ['output = "voltage"', f"gains = {{ tau_max = {tau_max(pr)!r} }}", "",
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
    fell)."""
    if res.fell:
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


def fitted(pr: prior_mod.Prior, ref: dict[str, Any], duration: float
           ) -> tuple[dict[str, Any], Any, dict[str, float], float] | None:
    """(the reference, its run, margins, shrink factor) of the first of ``ref`` shrunk 0 ..
    ``SHRINKS`` times that stays within the limits on the prior model, or None."""
    factor = 1.0
    for _ in range(SHRINKS + 1):
        cand = shrunk(ref, factor) if factor != 1.0 else ref
        try:
            res = run_scenario(scenarios.load(_parse(scenario_text(pr, cand, duration))))
        except FeasibilityError:
            res = None
        if res is not None:
            m = margins(pr, res)
            if fits(m):
                return cand, res, m, factor
        factor *= SHRINK
    return None


def design(robot: str | Path, out: str | Path, duration: float = 30.0,
           say: Any = print) -> dict[str, Any]:
    """Simulate the family on the prior (each candidate shrunk into the limits), pick the
    D-optimal one, write ``out/excite.toml``; returns the expected 95 % intervals and the
    margins."""
    pr = prior_mod.load(robot)
    scale = pr.scales()
    family = candidates(pr)
    best: tuple[float, dict[str, Any], np.ndarray, dict[str, float], float] | None = None
    for k, ref in enumerate(family):
        found = fitted(pr, ref, duration)
        cov = information(pr, found[1]) if found is not None else None
        if found is None or cov is None:
            say(f"candidate {k + 1}/{len(family)}: beyond the limits even shrunk, dropped")
            continue
        sign, logdet = np.linalg.slogdet(cov)
        score = -logdet if sign > 0 else -math.inf
        dither = found[0].get("dither", {}).get("amplitude", 0.0)
        say(f"candidate {k + 1}/{len(family)}: band {ref['frequencies'][0]:g}-"
            f"{ref['frequencies'][-1]:g} Hz, dither {dither:g} N m, shrunk x{found[3]:.2f}, "
            f"D-criterion {score:.1f}")
        if best is None or score > best[0]:
            best = (score, found[0], cov, found[2], found[3])
    if best is None:
        raise InputError(f"{pr.source}: no candidate experiment stayed feasible on the prior "
                         "model (every one fell or went beyond the tilt, voltage or current "
                         f"limit, even shrunk {SHRINKS} times by {SHRINK})")
    _, ref, cov, marg, factor = best
    half = 1.959963984540054 * np.sqrt(np.maximum(np.diag(cov), 0.0)) * scale
    q0 = pr.q0[list(pr.free_index())]
    rows = [{"name": n, "prior": float(v), "expected_half_width95": float(h)}
            for n, v, h in zip(pr.free, q0, half, strict=True)]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "excite.toml").write_text(scenario_text(pr, ref, duration))
    return {"reference": ref, "expected": rows, "margins": marg, "shrink": factor,
            "scenario": str(out / "excite.toml")}


def _parse(text: str) -> dict[str, Any]:
    return tomllib.loads(text)


def margin_text(marg: dict[str, float], factor: float) -> str:
    """The design's margins on the prior model, one line."""
    parts = [f"{k} {100 * v:.0f} %" for k, v in marg.items() if k != "saturated"]
    sat = marg.get("saturated")
    return (f"margins to the limits on the prior model: {', '.join(parts)}"
            + (f"; at the supply on {100 * sat:.1f} % of the periods" if sat is not None else "")
            + (f" (amplitudes shrunk x{factor:.2f} to fit)" if factor != 1.0 else ""))


def table(rows: Sequence[dict[str, Any]]) -> str:
    lines = [f"{'entry':>20}  {'prior':>12}  expected 95 % +-"]
    for r in rows:
        rel = (f" ({100 * r['expected_half_width95'] / abs(r['prior']):.2g} %)"
               if r["prior"] else "")
        lines.append(f"{r['name']:>20}  {r['prior']:12.5g}  {r['expected_half_width95']:.3g}"
                     f"{rel}")
    return "\n".join(lines)

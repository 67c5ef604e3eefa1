"""Benchmark of ``sbtwr identify`` (a section of ``make bench``; run alone:
``python -m bench.identify [--seeds 20] [--duration 60]``).

Round trip: logs that ``sbtwr simulate`` writes for the bundled hobby robot with its sensors
and motors on the figure eight (the truth: hobby.toml with a viscous gearbox loss of
``TRUE_VISCOUS``, so that the viscous estimate has something to find; the IMU 5 cm up, biased,
misaligned about the axle by ``PITCH_OFFSET``),
one sensor seed per run, identified under a prior 30-50 % off (a random sign and size per
entry and seed) with the issue's free list. Targets (issue): cz and Iyy within 2 %,
rotor_inertia within 5 %, viscous and coulomb within 20 %, the mount within 3 mm on each axis;
the 95 % intervals of cz, Iyy, rotor_inertia, coulomb and the mount's height cover the truth
in at least 90 % of the runs. Speed: the wall time of each identification (a 60 s log at
1 kHz: target 60 s). It matters: the sliding-mode controller built from the identified, the
true and the prior robot file, on the true plant, on hobby_figure8_sensors. Beside them: the
identifiability verdicts over the seeds (how often each entry is in a weak or undetermined
direction) and the Ljung-Box whiteness of the held-out innovations (seed 1).

Two experiments, each its own round trip over the same seeds, truth and priors: the figure
eight (``hobby_figure8_sensors``: a user's everyday log) and the experiment the toolkit designs
for the purpose (issue #23: ``sbtwr excite`` on the prior -> simulate it -> identify). The
excite design is computed once, on seed 1's prior (``EXCITE_SEED``; a design costs ~24
closed-loop candidate runs), and that scenario is then run for every seed with the true plant,
the true sensors and the seed's sensor noise; the controller is built from the true file in
both experiments (the identifier does not know the controller).
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import sbtwr
from sbtwr.identify import excite, logs
from sbtwr.robot.motors import ROBOT_DIR

TRUE_VISCOUS = 2e-3  # N m s/rad at the wheel
MOUNT = (0.0, 0.0, 0.05)
GYRO_BIAS = (0.01, -0.005, 0.008)
ACCEL_BIAS = (0.05, -0.03, 0.02)
PITCH_OFFSET = 0.02  # rad
FREE = ["cz", "Iyy", "Ixx", "Izz", "Iwa", "Iwd", "rotor_inertia", "viscous", "coulomb",
        "imu.mount", "imu.gyro_bias", "imu.accel_bias", "imu.pitch_offset"]
OFF = ("cz", "Iyy", "Ixx", "Izz", "Iwa", "Iwd", "rotor_inertia", "coulomb")
TARGETS = {"cz": 0.02, "Iyy": 0.02, "rotor_inertia": 0.05, "viscous": 0.2, "coulomb": 0.2}
COVER = ("cz", "Iyy", "rotor_inertia", "coulomb", "imu.mount[2]")
#: The seed whose prior ``sbtwr excite`` designs the experiment on.
EXCITE_SEED = 1
FIGURE8 = "hobby_figure8_sensors"


def robot_text(values: dict[str, float]) -> str:
    """hobby.toml's [parameters] and [motors] with ``values`` replaced."""
    text = (ROBOT_DIR / "hobby.toml").read_text().split("\n[source]")[0]
    out = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        if key in values and "=" in line and not line.lstrip().startswith("#"):
            line = f"{key} = {values[key]!r}"
        out.append(line)
    return "\n".join(out) + "\n"


def truth() -> dict[str, float]:
    p = sbtwr.load_parameters("hobby")
    return {**p.as_dict(), **p.motors.as_dict(), "viscous": TRUE_VISCOUS}


def prior_values(seed: int, true: dict[str, float]) -> dict[str, float]:
    """30-50 % off, a random sign per entry; kept a physical body (re-drawn otherwise)."""
    rng = np.random.default_rng(1000 + seed)
    while True:
        vals = {k: float(true[k] * (1 + rng.choice([-1, 1]) * rng.uniform(0.3, 0.5)))
                for k in OFF}
        vals["viscous"] = 0.0
        ok = (vals["Ixx"] + vals["Iyy"] >= vals["Izz"] and vals["Iyy"] + vals["Izz"] >= vals["Ixx"]
              and vals["Izz"] + vals["Ixx"] >= vals["Iyy"] and 2 * vals["Iwd"] >= vals["Iwa"])
        if ok:
            return vals


def scenario_text(plant: Path, controller: str, seed: int, duration: float,
                  log: bool = True, base: str = FIGURE8) -> str:
    """The round trip's scenario: ``base`` (a bundled name or an ``excite.toml``) on the true
    plant and sensors, one sensor seed."""
    return (f'base = "{base}"\nname = "identify_{seed}"\nduration = {duration}\n'
            f'[plant]\nparameters = "{plant}"\n[controller]\nparameters = "{controller}"\n'
            f"[sensors]\ndelay = 0.001\nseed = {seed}\nlog = {str(log).lower()}\n"
            f"imu = {{ mount = {list(MOUNT)}, pitch_offset = {PITCH_OFFSET}, "
            f"gyro_bias = {list(GYRO_BIAS)}, "
            f"accel_bias = {list(ACCEL_BIAS)} }}\nencoders = {{ counts_per_rev = 1920 }}\n")


def write_prior(path: Path, seed: int) -> Path:
    """Seed's prior robot file: 30-50 % off, the IMU guessed 7 cm up, unbiased."""
    return _write(path, robot_text(prior_values(seed, truth())) + (
        '\n[sensors]\ndelay = 0.001\nimu = { mount = [0.0, 0.0, 0.07], gyro_bias = 0.0, '
        'accel_bias = 0.0 }\nencoders = { counts_per_rev = 1920 }\n[identify]\nfree = '
        + str(FREE).replace("'", '"') + "\n"))


def design(tmp: Path, duration: float) -> dict[str, Any]:
    """``sbtwr excite`` on ``EXCITE_SEED``'s prior (``excite.design``): the scenario's path,
    the expected intervals and the CPU it took."""
    c0 = time.process_time()
    out = excite.design(write_prior(tmp / "excite_prior.toml", EXCITE_SEED), tmp / "excite",
                        duration, say=lambda line: print(line, file=sys.stderr, flush=True))
    return {**out, "cpu_s": time.process_time() - c0}


def one(seed: int, duration: float, tmp: Path, base: str = FIGURE8) -> dict[str, Any]:
    """Seed's round trip on ``base``'s experiment: simulate, write the log, identify."""
    true = truth()
    plant = tmp / "truth.toml"
    plant.write_text(robot_text({"viscous": TRUE_VISCOUS}))
    tag = f"{Path(base).stem}{seed}"
    sc = sbtwr.load_scenario(_write(tmp / f"sc_{tag}.toml",
                                    scenario_text(plant, str(plant), seed, duration,
                                                  base=base)))
    res = sbtwr.run_scenario(sc)
    log = logs.write(tmp / f"log_{tag}.csv", logs.from_result(res))
    prior = write_prior(tmp / f"prior_{tag}.toml", seed)
    t0, c0 = time.perf_counter(), time.process_time()
    ident = sbtwr.identify(log, prior, tmp / f"out_{tag}", plots=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    for name, vec in (("mount", MOUNT), ("gyro_bias", GYRO_BIAS), ("accel_bias", ACCEL_BIAS)):
        true.update({f"imu.{name}[{i}]": vec[i] for i in range(3)})
    true["imu.pitch_offset"] = PITCH_OFFSET
    st = ident.summary["statistics"]
    rows = {r["name"]: r for r in st["parameters"]}
    return {"seed": seed, "wall_s": wall, "cpu_s": cpu, "rows": rows, "truth": true,
            "identified": tmp / f"out_{tag}" / "robot.toml", "prior": prior, "plant": plant,
            "fell": bool(res.fell), "segments": ident.summary["segments"],
            "verdict": st["verdict"]["summary"], "directions": st["verdict"]["directions"],
            "held_out": ident.summary["held_out"]["channels"]}


def _one_logged(seed: int, duration: float, tmp: Path, base: str = FIGURE8
                ) -> dict[str, Any]:
    """``one``, its estimates printed to stderr as it ends (a long bench shows progress)."""
    r = one(seed, duration, tmp, base)
    print(f"{Path(base).stem} seed {seed}: wall {r['wall_s']:.1f} s, CPU {r['cpu_s']:.1f} s; "
          + ", ".join(
        f"{n} {v['estimate']:.5g}" for n, v in r["rows"].items()), file=sys.stderr, flush=True)
    return r


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def matters(run: dict[str, Any], tmp: Path, duration: float,
            labels: tuple[str, ...] = ("identified", "true", "prior")) -> dict[str, float]:
    """Final position error of the SMC built from each robot file on the true plant (the
    figure eight, whatever the experiment the file was identified from)."""
    out = {}
    for label in labels:
        robot = {"identified": run["identified"], "true": run["plant"],
                 "prior": run["prior"]}[label]
        text = scenario_text(run["plant"], str(robot), 1, duration, log=False)
        res = sbtwr.run_scenario(sbtwr.load_scenario(_write(tmp / f"m_{label}.toml", text)),
                                 "smc")
        out[label] = float("inf") if res.fell else float(res.metrics["final_position_error_m"])
    return out


def round_trips(seeds: int, duration: float, jobs: int, tmp: Path, base: str
                ) -> list[dict[str, Any]]:
    """Every seed's round trip on ``base``'s experiment (``jobs`` processes)."""
    work = [(s, duration, tmp, base) for s in range(1, seeds + 1)]
    if jobs > 1:  # seeds in parallel processes (the wall times then share the cores)
        with multiprocessing.get_context("spawn").Pool(jobs) as pool:
            return pool.starmap(_one_logged, work)
    return [_one_logged(*w) for w in work]


def section(seeds: int = 20, duration: float = 60.0, jobs: int = 1,
            only: str | None = None) -> list[str]:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        exp = design(tmp, duration)
        runs = {label: round_trips(seeds, duration, jobs, tmp, base)
                for label, base in (("excite", exp["scenario"]), ("figure eight", FIGURE8))
                if only in (None, label)}
        first = {label: rs[0] for label, rs in runs.items()}
        effect = matters(first.get("figure eight", first.get("excite")), tmp, 40.0)
        effect |= {f"from {label}": matters(r, tmp, 40.0, ("identified",))["identified"]
                   for label, r in first.items()}
    return report(exp, runs, effect, seeds, duration)


def report(exp: dict[str, Any], runs: dict[str, list[dict[str, Any]]],
           effect: dict[str, float], seeds: int, duration: float) -> list[str]:
    """The section's text: the design, each experiment's table, the controllers' errors."""
    ref = exp["reference"]
    lines = [f"## Identification (`sbtwr identify`): round trip, {seeds} seeds, {duration:g} s "
             "logs", "", f"The designed experiment (`sbtwr excite --duration {duration:g}` on "
             f"seed {EXCITE_SEED}'s prior, {exp['cpu_s']:.0f} s CPU): a multisine over "
             f"{ref['frequencies'][0]:g}-{ref['frequencies'][-1]:g} Hz"
             + (f", a torque dither of {ref['dither']['amplitude']:g} N m RMS over "
                f"{ref['dither']['band'][0]:g}-{ref['dither']['band'][1]:g} Hz"
                if "dither" in ref else "") + f", shrunk x{exp['shrink']:.2f} into the "
             f"limits; it expected m_x, m_y, m_z at "
             + ", ".join(f"+-{1000 * r['expected_half_width95']:.1f}" for r in exp["expected"]
                         if r["name"].startswith("imu.mount")) + " mm (95 %)."]
    for label, rs in runs.items():
        lines += ["", f"### {label}", "", *table(rs)]
    lines += ["", "It matters (SMC on the true plant, hobby_figure8_sensors, 40 s, final position "
              "error): identified "
              + ", ".join(f"{k} {v:.4f} m" for k, v in effect.items() if k.startswith("from"))
              + f", true "
              f"{effect['true']:.4f} m, prior {effect['prior']:.4f} m (target: identified "
              "within 1.5x of true)."]
    return lines


def table(runs: list[dict[str, Any]]) -> list[str]:
    """The round-trip table of one experiment and its verdicts, coverage, CPU, whiteness."""
    names = list(runs[0]["rows"])
    lines = ["| parameter | truth | seed 1: estimate [95 % interval] | median error | "
             "max error | target | 95 % interval covers |", "|---|---|---|---|---|---|---|"]
    for n in names:
        t = runs[0]["truth"][n]
        err = np.array([r["rows"][n]["estimate"] - t for r in runs])
        absolute = not t or n.startswith("imu.")
        rel = np.abs(err) if absolute else np.abs(err) / abs(t)
        cover = np.mean([r["rows"][n]["low95"] <= t <= r["rows"][n]["high95"] for r in runs])
        unit = " (abs)" if absolute and "mount" not in n else ""
        target = (f"{TARGETS[n]:.0%}" if n in TARGETS else "3 mm" if "mount" in n else "")
        fmt = (lambda v: f"{1000 * v:.2f} mm") if "mount" in n else (
            (lambda v: f"{v:.3g}") if unit else (lambda v: f"{100 * v:.2f} %"))
        r1 = runs[0]["rows"][n]
        lines.append(f"| {n} | {t:.4g} | {r1['estimate']:.4g} [{r1['low95']:.4g}, "
                     f"{r1['high95']:.4g}] | {fmt(float(np.median(rel)))}{unit} | "
                     f"{fmt(float(rel.max()))} | {target} | {cover:.0%} |")
    pooled = np.mean([r["rows"][n]["low95"] <= r["truth"][n] <= r["rows"][n]["high95"]
                      for r in runs for n in COVER])
    walls = np.array([r["wall_s"] for r in runs])
    cpus = np.array([r["cpu_s"] for r in runs])
    seg = runs[0]["segments"]
    return [
        *lines, "", f"Targets: {targets_met(runs, pooled)}.", "",
        f"Pooled coverage of the 95 % intervals of {', '.join(COVER)}: {pooled:.0%} "
        "(target >= 90 %). Runs that fell: " + str(sum(r["fell"] for r in runs)) + ".", "",
        f"CPU per identification (this process): median {np.median(cpus):.1f} s, max "
        f"{cpus.max():.1f} s (target 60 s for a 60 s log); wall median {np.median(walls):.1f} "
        f"s, max {walls.max():.1f} s (the machine is shared). Seed 1's segments: "
        + ", ".join(f"{s['t0']:.2f}-{s['t1']:.2f} s" for s in seg) + ".", "",
        f"Verdict of seed 1: {runs[0]['verdict']}", "",
        f"Identifiability over the seeds: {verdicts(runs)}", "",
        "Innovation whiteness on the held-out rows (Ljung-Box over 20 lags of an EKF's "
        "normalised innovations, p-value; seed 1): "
        + ", ".join(f"{c} {m['p_value']:.2g}" for c, m in runs[0]["held_out"].items()
                    if "p_value" in m) + "; the median over the seeds of the IMU "
        f"channels' p: {median_imu_p(runs):.2g}."]


def targets_met(runs: list[dict[str, Any]], pooled: float) -> str:
    """Which of the issue's round-trip targets every seed met, and which it missed (max)."""
    met, missed = [], []
    for n in runs[0]["rows"]:
        t = runs[0]["truth"][n]
        worst = max(abs(r["rows"][n]["estimate"] - t) for r in runs)
        if "mount" in n:
            (met if worst <= 3e-3 else missed).append(f"{n} {1000 * worst:.2f} mm")
        elif n in TARGETS:
            (met if worst <= TARGETS[n] * abs(t) else missed).append(
                f"{n} {100 * worst / abs(t):.2f} %")
    (met if pooled >= 0.9 else missed).append(f"pooled coverage {pooled:.0%}")
    return f"met on every seed: {', '.join(met) or 'none'}; missed: {', '.join(missed) or 'none'}"


def verdicts(runs: list[dict[str, Any]]) -> str:
    """How many seeds put each entry in a weak or an undetermined direction."""
    count: dict[str, dict[str, int]] = {}
    for r in runs:
        for d in r["directions"]:
            for n in d["entries"]:
                c = count.setdefault(n, {"weak": 0, "undetermined": 0})
                c[d["status"]] += 1
    if not count:
        return "every free entry determined within +-10 % in every seed"
    return "; ".join(f"{n} undetermined in {c['undetermined']}, weak in {c['weak']} of "
                     f"{len(runs)}" for n, c in sorted(count.items()))


def median_imu_p(runs: list[dict[str, Any]]) -> float:
    """The median Ljung-Box p-value of the IMU channels' innovations over the seeds."""
    ps = [m["p_value"] for r in runs for c, m in r["held_out"].items()
          if c.startswith(("gyro", "accel")) and "p_value" in m]
    return float(np.median(ps)) if ps else float("nan")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.identify", description=__doc__)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--jobs", type=int, default=1, help="seeds run in parallel processes")
    ap.add_argument("--only", choices=("excite", "figure eight"),
                    help="one experiment's round trip only")
    args = ap.parse_args(argv)
    print("\n".join(section(args.seeds, args.duration, args.jobs, args.only)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

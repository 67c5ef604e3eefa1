"""The FBFN step on its active rules: how many rules the truncation skips, and what it costs.

The generated C can skip the rules with omega_i d2_i > T (``-DSBTWR_ACTIVE_RULES``;
``derive/control/truncation.py`` derives T and the bound on what a skipped rule neglects,
``docs/fbfn-active-rules.md``). ``run`` counts the rules left at given scaled inputs; ``costs``
measures the step's instructions on the emulated Cortex-M4F (float, -O2, diag_out NULL), full
and truncated, over the operating envelope's states and near the upright rest, with theta0's
widths and with every width at a limit of its box (width_min, width_max).
"""

from __future__ import annotations

import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from sbtwr.control import controllers
from sbtwr.derive.control import truncation

from . import embedded

#: The build of the truncated step.
ACTIVE = {"SBTWR_ACTIVE_RULES": None}
WIDTHS = ("theta0", "width_min", "width_max")


def threshold() -> float:
    """T of the generated C at the default gains (``truncation.payload``)."""
    return float(truncation.payload(len(networks()["p"]["W"]))["T_default_gains"])


def networks() -> dict[str, dict[str, np.ndarray]]:
    """theta0's centres (n, d), widths (n,) and weights (n,) of each network."""
    ctl = controllers.load("fbfn")
    th = controllers.initial_theta(ctl)
    out = {}
    for net in ("p", "y"):
        w = th[ctl.theta_index(f"omega_{net}")]
        c = th[ctl.theta_index(f"c_{net}")].reshape(w.size, -1)
        out[net] = {"c": c, "omega": w, "W": th[ctl.theta_index(f"W_{net}")]}
    return out


def active(z: np.ndarray, c: np.ndarray, omega: np.ndarray, t: float) -> np.ndarray:
    """Rules with omega_i |z - c_i|^2 <= t at each row of z (m, d): counts (m,)."""
    d2 = ((z[:, None, :] - c[None, :, :]) ** 2).sum(-1)
    return (omega[None, :] * d2 <= t).sum(1)


def _gains() -> dict[str, float]:
    ctl = controllers.load("fbfn")
    return dict(zip(ctl.gain_names, ctl.gains(), strict=True))


def run(n: int = 10_000, seed: int = 1) -> list[dict[str, Any]]:
    """Active-set sizes at the generated threshold: at the upright rest (z = 0) and over n
    inputs uniform in the centres' cloud [-1, 1]^d, with theta0's widths and with every width
    at its box limits (the generated defaults width_min, width_max)."""
    g = _gains()
    rng = np.random.default_rng(seed)
    t = threshold()
    rows = []
    for net, nw in networks().items():
        d = nw["c"].shape[1]
        z = rng.uniform(-1.0, 1.0, (n, d))
        for label in WIDTHS:
            omega = nw["omega"] if label == "theta0" else np.full_like(nw["omega"], g[label])
            counts = active(z, nw["c"], omega, t)
            rest = int(active(np.zeros((1, d)), nw["c"], omega, t)[0])
            rows.append({"network": net, "widths": label, "T": t, "rules": omega.size,
                         "at_rest": rest, "median": float(np.median(counts)),
                         "worst": int(counts.max()), "best": int(counts.min())})
    return rows


def rest_states(n: int, seed: int = 7) -> np.ndarray:
    """(n, 14) states near the upright rest: every x and reference entry within 0.02 of 0."""
    return np.random.default_rng(seed).uniform(-0.02, 0.02, (n, 14))


def theta_with(widths: str) -> np.ndarray | None:
    """theta0 (None) or theta0 with every width at the gain ``widths`` (a box limit)."""
    if widths == "theta0":
        return None
    ctl = controllers.load("fbfn")
    th = controllers.initial_theta(ctl).copy()
    for net in ("p", "y"):
        th[ctl.theta_index(f"omega_{net}")] = _gains()[widths]
    return th


def costs(n: int = embedded.N_STATES) -> list[dict[str, Any]]:
    """M4 float instructions per step (diag_out NULL) of the full and the truncated build:
    {states, widths, build, typical, worst, best, p99, ok, n} over ``embedded.random_states(n)``
    ("envelope") and ``rest_states(n // 10)`` ("rest")."""
    from sbtwr.host_c import controllers as cctl

    d = cctl.c_dir()
    spec = {"prefix": "sbtwr_fbfn", "upper": "SBTWR_FBFN", "has_diag": True, "pass_diag": False}
    sets = {"envelope": embedded.random_states(n), "rest": rest_states(max(n // 10, 10))}
    with tempfile.TemporaryDirectory(prefix="sbtwr-rules-") as td:
        work = Path(td)
        for name in ("sbtwr_common.h", "sbtwr_controller.h", "sbtwr_controller.c"):
            (work / name).write_text((d / name).read_text())
        cases = [(s, w, b) for s in sets for w in WIDTHS for b in ("full", "active")]
        with ThreadPoolExecutor(max_workers=2) as pool:
            jobs = [pool.submit(embedded.measure_distribution, work, spec, "float", sets[s],
                                ACTIVE if b == "active" else None, theta_with(w))
                    for s, w, b in cases]
            return [{"states": s, "widths": w, "build": b, **j.result()}
                    for (s, w, b), j in zip(cases, jobs, strict=True)]


def closed_loop(names: list[str] | None = None, reals: tuple[str, ...] = ("double", "float"),
                seconds: float | None = None) -> list[dict[str, Any]]:
    """The FBFN truncation in closed loop: each bundled scenario (or ``names``) run with the
    fbfn controller in the SIL loop (the generated C controller, estimator and plant), full
    and truncated, with the same sensor errors; the largest distance between the two runs'
    positions (m) over the run (``seconds``: cut to that length). Scenarios with unequal wheels
    or faults, which the SIL loop does not run, are reported as skipped."""
    from sbtwr.estimation.sensors import draw_errors
    from sbtwr.host_c.sil import SilLoop
    from sbtwr.run import gains_for, sensing_for
    from sbtwr.scenario import scenarios
    from sbtwr.scenario.documents import available

    ctl = controllers.load("fbfn")
    rows = []
    for name in names or sorted(available()):
        sc = scenarios.load(name)
        if sc.wheels is not None or sc.faults:
            rows.append({"scenario": name, "skipped": "unequal wheels or faults"})
            continue
        ref = sc.reference_samples()
        if seconds is not None:
            ref = ref[: round(seconds / sc.sim.dt) + 1]
        n = ref.shape[0] - 1
        pp = sc.plant_schedule()
        pp = pp[:n] if pp.ndim == 2 else pp
        sensing = sensing_for(sc)
        errs = None if sensing is None else draw_errors(sensing.spec, n, sc.sim.dt)
        extra = {} if sensing is None else {"errors": errs}
        args = (sc.x0, ref, pp, sc.controller_params.vector(), gains_for(sc, "fbfn"),
                controllers.initial_theta(ctl))
        row: dict[str, Any] = {"scenario": name, "steps": n}
        for real in reals:
            runs = [SilLoop("fbfn", sc.sim, real=real, sensing=sensing, flags=f).run(
                        *args, drive=sc.drive, **extra)
                    for f in ((), tuple(f"-D{k}" for k in ACTIVE))]
            a, b = (r.x[:, :2] for r in runs)
            m = min(len(a), len(b))
            row[real] = float(np.max(np.hypot(*(a[:m] - b[:m]).T)))
            row[f"{real}_fell"] = bool(runs[0].fell or runs[1].fell)
        rows.append(row)
    return rows


def section(full_typical: int | None = None) -> list[str]:
    """BENCHMARKS.md lines; ``full_typical``: the default step's M4 count (section 2)."""
    rows = run()
    cost = costs()
    loops = closed_loop()
    lines = ["### FBFN: the step on its active rules", "",
             "Rules with omega_i d2_i > T skipped (`-DSBTWR_ACTIVE_RULES`; T, the bound on "
             "what a skipped rule neglects and its proof in `derive/control/truncation.py`, "
             "`docs/fbfn-active-rules.md`; `bench/active_rules.py`).",
             f"T = {threshold():.2f} at the default gains: each network's neglected output "
             f"at most {truncation.ABSOLUTE:g} N m, every neglected update at most "
             f"{truncation.RELATIVE:g} of its largest (far less at this T).", "",
             "Rules left at scaled inputs z:", "",
             "| network | widths | rules | active at rest (z = 0) | median over z in "
             "[-1, 1]^d | worst | best |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['network']} | {r['widths']} | {r['rules']} | {r['at_rest']} | "
                     f"{r['median']:g} | {r['worst']} | {r['best']} |")
    lines += ["", "Cortex-M4F, float, -O2, diag_out NULL, instructions per step (envelope: "
              f"{embedded.N_STATES:,} states of `bench.embedded.random_states`; rest: "
              f"{max(embedded.N_STATES // 10, 10):,} states within 0.02 of the upright rest; "
              "theta set after init, then adapted from step to step):", "",
              "| states | widths | build | typical | p99 | worst | best | steps OK |",
              "|---|---|---|---|---|---|---|---|"]
    for c in cost:
        lines.append(f"| {c['states']} | {c['widths']} | {c['build']} | {c['typical']:,} | "
                     f"{c['p99']:,} | {c['worst']:,} | {c['best']:,} | {c['ok']:,} / "
                     f"{c['n']:,} |")
    worst = {b: max(c["worst"] for c in cost if c["build"] == b) for b in ("full", "active")}
    typical = {b: max(c["typical"] for c in cost if c["build"] == b) for b in ("full", "active")}
    ok = any(typical[b] <= 4000 and worst[b] <= 4000 for b in worst)
    lines += ["", "* FBFN at most 4,000 M4 instructions per step, typical and worst over the "
              f"cases above: {'**met**' if ok else '**not met**'} (worst typical: full "
              f"{typical['full']:,}, active {typical['active']:,}; worst: full "
              f"{worst['full']:,}, active {worst['active']:,}"
              + (f"; the default step in the table above: {full_typical:,}" if full_typical
                 else "") + "). With the widths at width_min, or theta0's near the upright "
              "rest, every rule is active, so the worst case of the truncated step is the full "
              "step plus a test per rule; the default build is the full evaluation (cheaper "
              "there, where the robot balances)."]
    ran = [r for r in loops if "skipped" not in r]
    lines += ["", "Closed loop, every bundled scenario with fbfn in the SIL loop (the generated "
              "C controller and plant, sensors and estimator where the scenario has them, the "
              "same sensor errors), the truncated build against the full one: the largest "
              "distance between the two runs' positions (m).", "",
              "| scenario | steps | double | float |", "|---|---|---|---|"]
    for r in loops:
        if "skipped" in r:
            lines.append(f"| {r['scenario']} | skipped: {r['skipped']} | | |")
        else:
            lines.append(f"| {r['scenario']} | {r['steps']:,} | {r['double']:.2e} | "
                         f"{r['float']:.2e} |")
    worst = max(max(r["double"], r["float"]) for r in ran)
    lines += ["", f"* closed-loop difference against the full evaluation under 1 mm on every "
              f"bundled scenario the SIL loop runs, double and float: "
              f"{'**met**' if worst < 1e-3 else '**not met**'} (largest {worst:.2e} m)"]
    return lines

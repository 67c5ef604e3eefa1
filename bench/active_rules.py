"""How many FBFN rules a bounded truncation could skip: the active set of each network.

The step evaluates and adapts every rule (36): Phi_i = exp(-omega_i d2_i), d2_i = |z - c_i|^2
in scaled inputs. Skipping the rules with omega_i d2_i > T neglects, per step (derived in
``docs/fbfn-active-rules.md``),

* in the network's output f_hat: at most exp(-T) sum_i |W_i| (N m);
* in each skipped parameter's update, relative to the largest update that parameter can get at
  that step (Phi_i = 1 for W_i; omega d2 = 1/2 for c_ij; omega d2 = 1 for omega_i):
  exp(-T) for W_i, sqrt(2 T) exp(1/2 - T) for c_ij, T exp(1 - T) for omega_i (T >= 1).

``threshold`` is the least T that keeps all four below their bounds. ``active`` counts the rules
with omega_i d2_i <= T at given scaled inputs; its size, not the bound, sets the cost of a
truncated step, since a skipped rule still costs its distance, its test and the copy of its
13 (or 15) parameters into the other half of theta.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from sbtwr.control import controllers

#: The stated bounds: every neglected update at most this fraction of its largest one ...
RELATIVE = 1e-3
#: ... and the neglected part of each network's output at most this (N m).
ABSOLUTE = 1e-6


def threshold(relative: float = RELATIVE, absolute: float = ABSOLUTE,
              weights_l1: float = 1.0) -> float:
    """The least T >= 1 with exp(-T) <= relative, sqrt(2T) exp(1/2 - T) <= relative,
    T exp(1 - T) <= relative and exp(-T) weights_l1 <= absolute (each bound decreases in T for
    T >= 1; bisection)."""
    def ok(t: float) -> bool:
        return (math.exp(-t) <= relative and math.sqrt(2 * t) * math.exp(0.5 - t) <= relative
                and t * math.exp(1 - t) <= relative and math.exp(-t) * weights_l1 <= absolute)

    lo, hi = 1.0, 200.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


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


def run(n: int = 10_000, seed: int = 1) -> list[dict[str, Any]]:
    """Active-set sizes at the stated bounds: at the upright rest (z = 0), over n inputs
    uniform in the centres' cloud [-1, 1]^d, with theta0's widths and with every width at its
    box limits (the generated defaults width_min, width_max)."""
    ctl = controllers.load("fbfn")
    g = dict(zip(ctl.gain_names, ctl.gains(), strict=True))
    rng = np.random.default_rng(seed)
    rows = []
    for net, nw in networks().items():
        t = threshold(weights_l1=float(np.abs(nw["W"]).sum()))
        d = nw["c"].shape[1]
        z = rng.uniform(-1.0, 1.0, (n, d))
        for label, omega in (("theta0", nw["omega"]),
                             ("width_min", np.full_like(nw["omega"], g["width_min"])),
                             ("width_max", np.full_like(nw["omega"], g["width_max"]))):
            counts = active(z, nw["c"], omega, t)
            rest = int(active(np.zeros((1, d)), nw["c"], omega, t)[0])
            rows.append({"network": net, "widths": label, "T": t, "rules": omega.size,
                         "at_rest": rest, "median": float(np.median(counts)),
                         "worst": int(counts.max()), "best": int(counts.min())})
    return rows


def section(full_typical: int | None = None) -> list[str]:
    """BENCHMARKS.md lines; ``full_typical``: the full step's M4 count (section 2)."""
    rows = run()
    lines = ["### FBFN: the active set a bounded truncation leaves", "",
             "Rules with omega_i d2_i > T skipped (`bench/active_rules.py`; the bounds and their "
             "proof in `docs/fbfn-active-rules.md`): T is the least threshold that keeps the "
             "neglected part of the output and of every update within the stated bounds; the "
             "table counts the rules left at inputs z (scaled, as the step sees them).", "",
             f"Stated bounds: every neglected update at most {RELATIVE:g} of its largest, each "
             f"network's neglected output at most {ABSOLUTE:g} N m (with theta0's weights).", "",
             "| network | widths | T | rules | active at rest (z = 0) | active, median over "
             "z in [-1, 1]^d | worst | best |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['network']} | {r['widths']} | {r['T']:.2f} | {r['rules']} | "
                     f"{r['at_rest']} | {r['median']:g} | {r['worst']} | {r['best']} |")
    rest = [r for r in rows if r["widths"] in ("theta0", "width_min")]
    full = all(r["at_rest"] == r["rules"] for r in rest)
    lines += ["", "* FBFN at most 4,000 M4 instructions per step, typical and worst: **not met**"
              + (f" (the full step: {full_typical:,})" if full_typical else "") + ". "
              + ("At the upright rest, where the closed loop runs, every rule of both networks "
                 "is active with theta0's widths and with the widths at width_min, so the "
                 "worst case of a truncated step is the full evaluation plus the tests: the "
                 "rules overlap by design (neighbours at exp(-1), "
                 "derive.control.fbfn.initial_theta), and a truncation that skipped rules there "
                 "would neglect memberships of 0.05 and more, far outside any useful bound. The "
                 "generated C keeps the full evaluation." if full else
                 "Some rules are inactive at rest: see the table.")]
    return lines

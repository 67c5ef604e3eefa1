"""How to accumulate the FBFN's adaptive parameters in float (issue #13): measured.

A double software-in-the-loop run (the C controller on the C plant) of the payload scenario
logs theta after every step; its per-step increments are then re-accumulated in float32 by
each candidate scheme, starting from float32(theta0):

* plain float: theta + d rounded each step (the C before issue #13);
* (hi, lo) pair with Fast2Sum, i.e. Kahan summation (what the C does: ``c_lower.c_nodes``,
  ``templates/c/_numeric.c.j2``);
* fixed point: theta as a 32-bit integer in units of bound / 2^31 of its projection box (W_max,
  c_max, width_max), increments truncated to whole units as a float-to-fixed conversion does.

Reported per group: the share of non-zero increments a plain float sum loses, and each scheme's
largest error in the accumulated change (float result minus its start) relative to the
double's largest change in the group. Deterministic (no timing).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sbtwr.control import controllers
from sbtwr.core import artifacts
from sbtwr.host_c.sil import SilLoop
from sbtwr.run import gains_for
from sbtwr.scenario import scenarios


def run(seconds: float = 20.0) -> dict[str, Any]:
    sc = scenarios.load("circle_payload")
    ctl = controllers.load("fbfn")
    n = round(seconds / sc.sim.dt)
    pp = sc.plant_schedule()
    g = gains_for(sc, "fbfn")
    th0 = controllers.initial_theta(ctl)
    r = SilLoop("fbfn", sc.sim, real="double").run(
        sc.x0, sc.reference_samples()[: n + 1], pp[:n] if pp.ndim == 2 else pp,
        sc.controller_params.vector(), g, th0, theta_every=1)
    th = np.vstack([th0, r.theta])
    inc = np.diff(th, axis=0)
    nr = artifacts.load_json("controllers.json")["fbfn"]["n_rules"]
    names = list(ctl.gain_names)
    bound_of = {"W": g[names.index("W_max")], "c": g[names.index("c_max")],
                "o": g[names.index("width_max")]}
    groups = {"W_p": (0, nr), "c_p": (nr, 5 * nr), "omega_p": (5 * nr, 6 * nr),
              "W_y": (6 * nr, 7 * nr), "c_y": (7 * nr, 12 * nr), "omega_y": (12 * nr, 13 * nr)}
    scale = np.zeros(th0.size)
    for name, (a, b) in groups.items():
        scale[a:b] = bound_of[name[0]] / 2.0**31
    f32 = np.float32
    plain = th0.astype(f32)
    hi, lo = th0.astype(f32), np.zeros(th0.size, f32)
    q = np.round(th0 / scale)
    lost = np.zeros(th0.size)
    nonzero = np.zeros(th0.size)
    for d in inc:
        d32 = d.astype(f32)
        nonzero += d != 0
        lost += ((plain + d32) == plain) & (d != 0)
        plain = (plain + d32).astype(f32)
        y = (lo + d32).astype(f32)
        t = (hi + y).astype(f32)
        lo = (y - (t - hi)).astype(f32)
        hi = t
        q = q + np.trunc(d / scale)
    start32 = th0.astype(f32).astype(float)
    changes = {"plain float": plain.astype(float) - start32,
               "(hi, lo) Fast2Sum = Kahan": hi.astype(float) + lo.astype(float) - start32,
               "fixed point (box / 2^31)": (q - np.round(th0 / scale)) * scale}
    ref = th[-1] - th0
    out: dict[str, Any] = {"seconds": seconds, "groups": {}}
    for name, (a, b) in groups.items():
        big = float(np.abs(ref[a:b]).max())
        out["groups"][name] = {
            "lost": float(lost[a:b].sum() / max(nonzero[a:b].sum(), 1)),
            "double_change": big,
            **{k: float(np.abs(v[a:b] - ref[a:b]).max() / big) for k, v in changes.items()}}
    out["lost_total"] = float(lost.sum() / nonzero.sum())
    return out


def section() -> list[str]:
    r = run()
    schemes = ["plain float", "(hi, lo) Fast2Sum = Kahan", "fixed point (box / 2^31)"]
    lines = ["## 7. Float adaptation: how to accumulate theta (issue #13)", "",
             (__doc__ or "").strip(), "",
             f"{r['seconds']:g} s of `circle_payload`, FBFN: a plain float sum loses "
             f"{r['lost_total']:.1%} of the non-zero increments.", "",
             "| group | increments lost by plain float | largest double change | "
             + " | ".join(f"error of {s}" for s in schemes) + " |",
             "|---|---|---|" + "---|" * len(schemes)]
    for name, g in r["groups"].items():
        lines.append(f"| {name} | {g['lost']:.1%} | {g['double_change']:.2e} | "
                     + " | ".join(f"{g[s]:.1e}" for s in schemes) + " |")
    lines += ["", "Errors are relative to the group's largest change in double: 1 means the "
              "change is lost. The (hi, lo) pair keeps it to about 1e-5; the generated C uses "
              "it (4 operations and one stored residual per parameter)."]
    return lines


if __name__ == "__main__":
    print("\n".join(section()))

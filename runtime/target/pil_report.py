"""What ``sbtwr pil`` (and a scenario with backend "sil" or "pil") writes beside the results
of ``sbtwr simulate``: ``firmware.json`` (the per-stage instruction profile, the image's
flash and RAM, the stack high-water mark, the firmware's events, the fault table, the rate)
and ``firmware.md`` (the same as tables)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..core import layout
from . import pil_profile
from .pil_protocol import EVENT_NAMES

#: tilt-estimate error [rad] a fault's recovery is measured against
TILT_OK = 0.05
#: after a fault ends, how long [s] its effects are followed
AFTER = 1.0


def fault_table(res: Any) -> list[dict[str, Any]]:
    """Per fault: the firmware's events in it and the AFTER seconds that follow, the worst
    tilt-estimate error, the recovery time (from the fault's end to the last period whose
    tilt-estimate error exceeds TILT_OK) and the worst position error there."""
    sc, fw, sim = res.scenario, res.firmware, res.sim
    dt = sc.sim.dt
    s = layout.state()
    ia, ix, iy = s.index("alpha"), s.index("x"), s.index("y")
    tilt_err = np.abs(sim.xhat[:, ia] - sim.x[:-1, ia]) if sim.xhat is not None else None
    pos_err = np.hypot(sim.x[:, ix] - sim.ref[:, 0], sim.x[:, iy] - sim.ref[:, 1])
    rows = []
    for f in sc.faults:
        a, b = f.periods(dt)
        c = min(b + round(AFTER / dt), fw.events.size)
        ev = fw.events[a:c]
        seen = {name: int(np.count_nonzero(ev & bit)) for bit, name in EVENT_NAMES.items()
                if np.any(ev & bit)}
        row: dict[str, Any] = {"kind": f.kind, "t": f.t, "duration": f.duration,
                               "firmware_events": seen}
        if tilt_err is not None and a < c:
            win = tilt_err[a:c]
            bad = np.flatnonzero(tilt_err[b:c] > TILT_OK)
            row["tilt_error_max_rad"] = float(win.max())
            row["recovery_s"] = float((bad[-1] + 1) * dt) if bad.size else 0.0
        if a < min(c, pos_err.size):
            row["position_error_max_m"] = float(pos_err[a:min(c + 1, pos_err.size)].max())
        rows.append(row)
    return rows


def summary(res: Any, mhz: float = pil_profile.DEFAULT_MHZ) -> dict[str, Any]:
    """The JSON of ``firmware.json``."""
    fw = res.firmware
    periods = int(fw.events.size)
    out: dict[str, Any] = {"backend": fw.backend, "periods": periods,
                           "wall_s": fw.wall_s, "periods_per_s": periods / max(fw.wall_s, 1e-9),
                           "events": {name: int(np.count_nonzero(fw.events & bit))
                                      for bit, name in EVENT_NAMES.items()},
                           "faults": fault_table(res)}
    if fw.profile is not None:
        out["profile"] = fw.profile.summary(mhz, fw.report)
    return out


def markdown(data: dict[str, Any]) -> str:
    """``firmware.md``: the per-stage table, the image, the stack and the fault table."""
    lines = [f"# Firmware run ({data['backend']})", "",
             f"{data['periods']} periods in {data['wall_s']:.2f} s "
             f"({data['periods_per_s']:,.0f} periods/s on this host).", ""]
    prof = data.get("profile")
    if prof:
        img = prof["image"]
        lines += [pil_profile.table(prof), "",
                  f"Instructions executed (QEMU -icount, exact); utilisation at "
                  f"{prof['mhz']:g} MHz assumes {prof['cpi']:g} cycle per instruction (a lower "
                  "bound on the chip).", "",
                  f"Image: flash {img['flash']:,} B (text {img['text']:,}, data {img['data']:,}),"
                  f" RAM {img['ram']:,} B static + stack high-water "
                  f"{prof.get('stack_high_water_bytes', 0):,} B (painted).", "",
                  "Instructions per period (histogram): "
                  + ", ".join(f"{lo:,.0f}-{hi:,.0f}: {n}" for lo, hi, n in zip(
                      prof["histogram"]["edges"][:-1], prof["histogram"]["edges"][1:],
                      prof["histogram"]["counts"], strict=True) if n), ""]
    if data["faults"]:
        lines += ["| fault | t [s] | duration [s] | firmware | tilt error max [rad] | "
                  "recovery [s] | position error max [m] |", "|---|---:|---:|---|---:|---:|---:|"]
        for f in data["faults"]:
            ev = ", ".join(f"{k} x{v}" for k, v in f["firmware_events"].items()) or "nothing"
            lines.append(f"| {f['kind']} | {f['t']:g} | {f['duration']:g} | {ev} | "
                         f"{f.get('tilt_error_max_rad', float('nan')):.3f} | "
                         f"{f.get('recovery_s', float('nan')):.3f} | "
                         f"{f.get('position_error_max_m', float('nan')):.3f} |")
    return "\n".join(lines) + "\n"


def write(out: Path, res: Any, mhz: float = pil_profile.DEFAULT_MHZ) -> list[Path]:
    """Write firmware.json, firmware.md and firmware.npz (per period: the events, the three
    statuses and, for pil, the instructions of each stage with the periods they belong to)
    into the results folder ``out``."""
    data = summary(res, mhz)
    paths = [Path(out) / "firmware.json", Path(out) / "firmware.md", Path(out) / "firmware.npz"]
    paths[0].write_text(json.dumps(data, indent=2) + "\n")
    paths[1].write_text(markdown(data))
    fw = res.firmware
    series = {"events": fw.events, "status_estimator": fw.statuses[:, 0],
              "status_controller": fw.statuses[:, 1], "status_output": fw.statuses[:, 2]}
    if fw.profile is not None:
        series["profiled_period"] = fw.profile.periods
        series |= {f"instructions_{s}": fw.profile.counts[s] for s in pil_profile.STAGES}
    with paths[2].open("wb") as fh:
        np.savez(fh, **series)
    return paths

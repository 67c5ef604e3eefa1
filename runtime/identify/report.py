"""What ``sbtwr identify`` writes: the estimates with their 95 % intervals and correlations,
the identifiability verdict, the held-out fit, the identified robot file.

Intervals: the covariance of the free entries is the inverse Fisher information of the
linearised output-error problem at the optimum (``fit._covariance``), scaled by the residual
variance factor r'r / (N - dof); the 95 % interval is the estimate +- 1.96 standard deviations.

Verdict: the Fisher information normalised by the estimates (each entry in relative units,
an offset-like entry, the mount or a bias, in its scale) is decomposed by its singular values;
a direction whose 95 % half-width exceeds ``WEAK`` (relative) is what this log cannot
determine, named by the entries it mixes, with the excitation that would determine them.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..robot import motors as motors_mod
from ..robot import params as params_mod
from . import fit
from .model import q_names
from .prior import Prior

#: A combination whose 95 % half-width exceeds this fraction is weakly identified ...
WEAK = 0.10
#: ... and beyond this, undetermined by the log.
UNDETERMINED = 1.0
Z95 = 1.959963984540054
#: The excitation that informs each entry (what to add to the experiment).
EXCITATION = {
    "Iyy": "pitch: speed changes (a speed multisine) that swing the tilt",
    "cz": "pitch: tilt changes at different speeds (a speed multisine)",
    "Mb": "pitch: tilt changes at different speeds (a speed multisine)",
    "Iwa": "wheel accelerations relative to the body (a speed multisine with torque dither)",
    "rotor_inertia": "wheel accelerations relative to the body (torque dither above 5 Hz)",
    "Izz": "yaw accelerations (a yaw-rate multisine)",
    "Iwd": "yaw accelerations (a yaw-rate multisine)",
    "Ixx": "fast turns while tilted (omega^2 sin 2 alpha: yaw rate with speed changes)",
    "viscous": "a range of wheel speeds (long runs at several speeds)",
    "coulomb": "wheel reversals and slow wheel speeds",
    "imu.mount": "tilt accelerations and yaw rates (the lever arm's specific force)",
    "imu.gyro_bias": "standing still (or any log: a constant offset)",
    "imu.accel_bias": "tilt changes (the bias does not turn with the body)",
    "imu.pitch_offset": "accelerations forward and back (gravity against the lever arm)",
}


def _group(name: str) -> str:
    return name.split("[", 1)[0]


def statistics(prior: Prior, res: fit.FitResult) -> dict[str, Any]:
    """Estimates, standard deviations, 95 % intervals, correlations and the verdict."""
    free, scale = prior.free, prior.scales()
    idx = prior.free_index()
    q0 = prior.q0
    cov = res.cov_q * np.outer(scale, scale)  # covariance of q's free entries
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    est = res.q[list(idx)]
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    rows = []
    for j, name in enumerate(free):
        rel = sd[j] / abs(est[j]) if est[j] != 0 and _relative(name) else math.nan
        rows.append({"name": name, "prior": float(q0[idx[j]]), "estimate": float(est[j]),
                     "std": float(sd[j]), "low95": float(est[j] - Z95 * sd[j]),
                     "high95": float(est[j] + Z95 * sd[j]),
                     "relative_half_width95": float(Z95 * rel) if math.isfinite(rel) else None})
    return {"parameters": rows, "correlation": np.nan_to_num(corr).round(4).tolist(),
            "verdict": verdict(prior, res, est),
            "chi2_per_dof": res.chi2_dof, "residuals": res.n_residuals}


def _relative(name: str) -> bool:
    """Entries judged relative to their value (not the offsets: mount, biases, misalignment)."""
    return not name.startswith("imu.")


def verdict(prior: Prior, res: fit.FitResult, est: np.ndarray) -> dict[str, Any]:
    """The singular directions of the normalised Fisher information (module docstring)."""
    free, scale = prior.free, prior.scales()
    info = fit.information(res.cov_delta) / max(res.chi2_dof, 1e-300)  # delta units
    # delta = (q - q0) / scale; normalised units n = (q - q0) / norm, norm = |estimate| for
    # relative entries (else the scale): delta = n norm / scale.
    # an entry estimated at ~0 (a friction at its bound) is judged in its scale instead
    norm = np.array([abs(e) if _relative(f) and abs(e) > 1e-2 * s else s
                     for f, e, s in zip(free, est, scale, strict=True)])
    D = np.diag(norm / scale)
    Fn = D @ info @ D
    Fn = 0.5 * (Fn + Fn.T)
    vals, vecs = np.linalg.eigh(Fn)
    directions = []
    for lam, v in zip(vals, vecs.T, strict=True):
        half = Z95 / math.sqrt(lam) if lam > 0 else math.inf
        if half <= WEAK:
            continue
        order = np.argsort(-np.abs(v))
        mix = [(free[i], float(v[i])) for i in order if abs(v[i]) >= 0.2]
        groups = list(dict.fromkeys(_group(n) for n, _ in mix))
        directions.append({
            "combination": " ".join(f"{c:+.2f} d{n}" for n, c in mix),
            "half_width95": half if math.isfinite(half) else None,
            "status": "undetermined" if half > UNDETERMINED else "weak",
            "entries": [n for n, _ in mix],
            "determined_instead": _sharp_pair(mix, est, free),
            "excitation": sorted({EXCITATION.get(g, "more varied motion") for g in groups}),
        })
    directions.sort(key=lambda d: -(d["half_width95"] or math.inf))
    sv = np.sqrt(np.maximum(vals, 0.0))
    return {"singular_values": sorted(sv.tolist(), reverse=True),
            "condition": float(sv.max() / sv.min()) if sv.min() > 0 else None,
            "directions": directions,
            "summary": ("every free entry is determined within +-10 %" if not directions else
                        "; ".join(f"{d['status']}: {d['combination']} (+-"
                                  f"{_pct(d['half_width95'])})" for d in directions))}


def _pct(v: float | None) -> str:
    return "inf" if v is None else f"{100 * v:.3g} %"


def _sharp_pair(mix: Sequence[tuple[str, float]], est: np.ndarray, free: Sequence[str]
                ) -> str | None:
    """For a two-entry direction (a, b) in relative units (v_a, v_b): the combination that
    does not move along it, a + k b with k = -(a v_a) / (b v_b) (what the log does
    determine), e.g. ``Izz + 2.0 Iwd``."""
    if len(mix) != 2:
        return None
    (a, va), (b, vb) = mix
    ea, eb = est[list(free).index(a)], est[list(free).index(b)]
    if eb == 0 or vb == 0:
        return None
    k = -(ea * va) / (eb * vb)
    return f"{a} + {k:.3g} {b}"


def robot_toml(prior: Prior, q: np.ndarray, source: str) -> str:
    """A complete robot file: [parameters], [motors] and [sensors] with the estimates."""
    vals = {n: float(v) for n, v in zip(q_names(), q, strict=True)}
    lines = [f"# Identified by `sbtwr identify` from {source} on the prior {prior.source}.",
             f'name = "{Path(prior.source).stem}_identified"',
             'description = "identified from a sensor log"', "", "[parameters]"]
    motors = prior.robot.motors
    rotor = set(params_mod.ROTOR) if motors is not None else set()
    lines += [f"{n} = {vals[n]!r}" for n in params_mod.names() if n not in rotor]
    if motors is not None:
        lines += ["", "[motors]"]
        lines += [f"{k} = {vals[k]!r}" for k in motors_mod.keys()]
    imu, enc = prior.sensors.imu, prior.sensors.encoders
    mount = [vals[f"imu.mount[{i}]"] for i in range(3)]
    gb = [vals[f"imu.gyro_bias[{i}]"] for i in range(3)]
    ab = [vals[f"imu.accel_bias[{i}]"] for i in range(3)]
    lines += ["", "[sensors]", f"delay = {prior.sensors.delay!r}",
              f"imu = {{ mount = {mount!r}, pitch_offset = {vals['imu.pitch_offset']!r}, "
              f"gyro_bias = {gb!r}, accel_bias = {ab!r}, "
              f"gyro_noise = {imu.gyro_noise!r}, accel_noise = {imu.accel_noise!r} }}",
              f"encoders = {{ counts_per_rev = {enc.counts_per_rev} }}"]
    return "\n".join(lines) + "\n"


def markdown(summary: Mapping[str, Any]) -> str:
    """identify.md: the tables of identify.json."""
    st, out = summary["statistics"], []
    out += [f"# Identification of {summary['log']}", "",
            f"Prior: `{summary['prior']}`; IPOPT: {summary['fit']['status']} in "
            f"{summary['fit']['iterations']} iterations, {summary['fit']['seconds']:.1f} s; "
            f"residual variance factor {st['chi2_per_dof']:.3g} over {st['residuals']} "
            "residuals.", "", "Segments fitted (rows of the log, t in s): " +
            ", ".join(f"{s['start']}-{s['stop']} ({s['t0']:.2f}-{s['t1']:.2f} s)"
                      for s in summary["segments"]), "",
            "| parameter | prior | estimate | 95 % interval | +- (rel.) |",
            "|---|---|---|---|---|"]
    for r in st["parameters"]:
        rel = r["relative_half_width95"]
        out.append(f"| {r['name']} | {r['prior']:.5g} | {r['estimate']:.5g} | "
                   f"[{r['low95']:.5g}, {r['high95']:.5g}] | "
                   f"{'' if rel is None else f'{100 * rel:.2g} %'} |")
    v = st["verdict"]
    out += ["", "## Identifiability", "", v["summary"], ""]
    for d in v["directions"]:
        sharp = (f"; the log determines {d['determined_instead']} instead"
                 if d["determined_instead"] else "")
        out.append(f"* {d['status']}: {d['combination']} (95 % +-{_pct(d['half_width95'])})"
                   f"{sharp}. Would help: {'; '.join(d['excitation'])}.")
    ho = summary["held_out"]
    out += ["", f"## Held-out fit ({summary['held_out_rows']})", "",
            f"{ho.get('windows', 0)} windows; NRMSE of the {ho.get('horizon_s', 0.2):g} s-ahead "
            "prediction; innovation whiteness: "
            f"{ho.get('whiteness_test', 'not computed')}:", "",
            "| channel | NRMSE | noise floor | Ljung-Box Q | p | white | max abs "
            "autocorrelation | lags within band |", "|---|---|---|---|---|---|---|---|"]
    for ch, m in ho.get("channels", {}).items():
        p = m.get("p_value", float("nan"))
        out.append(f"| {ch} | {m['nrmse']:.3g} | {m['noise_floor']:.3g} | "
                   f"{m.get('ljung_box_q', float('nan')):.3g} | {p:.2g} | "
                   f"{'yes' if p > 0.05 else 'no'} | "
                   f"{m.get('max_abs_autocorrelation', float('nan')):.3g} | "
                   f"{m.get('lags_within_band', float('nan')):.2f} |")
    if summary["warnings"]:
        out += ["", "## Warnings", "", *(f"* {w}" for w in summary["warnings"])]
    out += ["", "Correlation matrix: identify.json `statistics.correlation` (order of the "
            "table)."]
    return "\n".join(out) + "\n"


def write_json(path: Path, summary: Mapping[str, Any]) -> None:
    clean = {k: v for k, v in summary.items() if k != "example"}
    path.write_text(json.dumps(clean, indent=2, default=float) + "\n")



"""The estimation study: the controllers on the true state and on the estimate.

* ``side_by_side``: every bundled scenario without a [sensors] section, both controllers, four
  loops: ``ideal`` (the true state at once, as the paper), ``delay`` (the true state sampled
  with the default sensors' 1 ms delay: what the delay alone costs), ``ekf`` and ``cf`` (the
  default sensors and each estimator). Position errors are the true state's.
* ``boundary_layer``: what the sensor noise does to the boundary layer: torque RMS and its
  content above 10 Hz (``metrics.torque_chattering``) against phi_s = phi_eta, for the ideal
  loop, the delay alone, the EKF without the IMU's white noise, the EKF with 2^20-count
  encoders (almost no quantisation), and the EKF with the default sensors; with the growth of
  a 1e-12 perturbation of the initial state over 6 s (the sampled loop's small-signal
  stability: a number near 1e-12 is stable, a large one a limit cycle inside the layer).
* ``consistency``: the EKF's normalised estimation error squared (NEES) over the states whose
  truth is known (alpha, omega_alpha, v, b_y, d_tau, b_ax of the pitch block; omega, b_z of the
  yaw block; the encoder residuals' truth needs the wheel angles, which are not logged), and the
  RMS errors of both estimators; a consistent filter has a mean NEES near the dimension.
* ``convergence``: from an initial tilt estimate 0.1 rad wrong, and the gyro biases, over time.

``write(out)`` runs everything and writes ``estimation.md``, the rows as JSON and the plots.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..control import controllers
from ..core import progress
from ..estimation import estimators
from ..estimation.sensors import EncoderSpec, ImuSpec, SensorSpec
from ..host_c.controllers import manifest
from ..results import style
from ..results import tables as report
from ..results.metrics import metrics
from ..results.plots import file_figure, finish_figure, save
from ..run import gains_for
from ..scenario import scenarios
from ..scenario.scenarios import Scenario
from ..sim.loop import ClosedLoop, Sensing, SimResult

KINDS = ("smc", "fbfn")
LOOPS = ("ideal", "delay", "ekf", "cf")
LAYERS = (0.05, 0.1, 0.2, 0.3, 0.5, 1.0)
MEASURED_BASES = ("line", "circle", "figure8")


def _sensing(loop: str, spec: SensorSpec | None = None) -> Sensing | None:
    if loop == "ideal":
        return None
    return Sensing(spec or SensorSpec(), "ideal" if loop == "delay" else loop)


def run(sc: Scenario, kind: str, sensing: Sensing | None, *, gains: dict[str, float] | None
        = None, x0_offset: np.ndarray | None = None, xhat0: np.ndarray | None = None,
        theta_every: int = 10) -> SimResult:
    """One run of ``sc`` with controller ``kind`` on ``sensing`` (None: the true state)."""
    ctl = controllers.load(kind)
    g = gains_for(sc, kind, gains)
    theta0 = controllers.initial_theta(ctl) if ctl.adaptive else None
    x0 = sc.x0 if x0_offset is None else sc.x0 + x0_offset
    return ClosedLoop(ctl, sc.sim, sensing).run(
        x0, sc.reference_samples(), sc.plant_schedule(), sc.controller_params.vector(), g,
        theta0, theta_every, **({} if sensing is None else {"xhat0": xhat0}))


def bundled_without_sensors() -> list[str]:
    """The bundled scenarios that do not measure (the study adds the sensors itself)."""
    return [n for n in scenarios.available() if scenarios.load(n).sensors is None]


def side_by_side(names: Sequence[str] | None = None, kinds: Sequence[str] = KINDS,
                 loops: Sequence[str] = LOOPS) -> list[dict[str, Any]]:
    """Rows (scenario, controller, loop, metrics) for every combination."""
    rows = []
    runs = [(name, kind, loop) for name in names or bundled_without_sensors()
            for kind in kinds for loop in loops]
    for name, kind, loop in progress.track(runs, "estimation study: side by side"):
        sc = scenarios.load(name)
        m = metrics(run(sc, kind, _sensing(loop)), sc.sim.dt)
        rows.append({"scenario": name, "controller": kind, "loop": loop, **m})
    return rows


def sensitivity(sc: Scenario, kind: str, sensing: Sensing | None, gains: dict[str, float],
                duration: float = 6.0, size: float = 1e-12) -> float:
    """max |x - x'| over ``duration`` for two runs whose initial y differs by ``size``."""
    short = sc.with_changes(duration=duration)
    a = run(short, kind, sensing, gains=gains)
    b = run(short, kind, sensing, gains=gains, x0_offset=np.array([0, size, 0, 0, 0, 0, 0]))
    n = min(a.x.shape[0], b.x.shape[0])
    return float(np.max(np.abs(a.x[:n] - b.x[:n])))


#: The loops of the boundary-layer study: what each sensor error adds to the delay alone.
BL_LOOPS: dict[str, Sensing | None] = {
    "ideal": None,
    "delay": Sensing(SensorSpec(), "ideal"),
    "ekf, no IMU noise": Sensing(replace(SensorSpec(), imu=ImuSpec(gyro_noise=0.0,
                                                                    accel_noise=0.0)), "ekf"),
    "ekf, 2^20-count encoders": Sensing(replace(SensorSpec(),
                                                encoders=EncoderSpec(2**20)), "ekf"),
    "ekf": Sensing(SensorSpec(), "ekf"),
}


def boundary_layer(layers: Sequence[float] = LAYERS, kinds: Sequence[str] = KINDS,
                   names: Sequence[str] = MEASURED_BASES) -> list[dict[str, Any]]:
    """Rows (controller, phi, loop, scenario, torque RMS, chattering, tracking, sensitivity)."""
    rows = []
    cases = [(kind, phi, label) for kind in kinds for phi in layers for label in BL_LOOPS]
    for kind, phi, label in progress.track(cases, "estimation study: boundary layer"):
        g = {"phi_s": phi, "phi_eta": phi}
        sensing = BL_LOOPS[label]
        growth = sensitivity(scenarios.load("circle"), kind, sensing, g)
        for name in names:
            sc = scenarios.load(name)
            m = metrics(run(sc, kind, sensing, gains=g), sc.sim.dt)
            rows.append({"controller": kind, "phi": phi, "loop": label,
                         "scenario": name, "perturbation_growth": growth, **m})
    return rows


def nees(res: SimResult, spec: SensorSpec, skip_s: float = 5.0) -> dict[str, float]:
    """Mean NEES of the EKF's pitch subset (alpha, omega_alpha, v, b_y, d_tau, b_ax) and yaw
    subset (omega, b_z) after ``skip_s`` (the true d_tau is 0: no friction, nominal plant)."""
    est = estimators.load("ekf")
    assert res.est is not None
    every = res.theta_every
    truth_const = {"b_y": spec.imu.gyro_bias[1], "b_z": spec.imu.gyro_bias[2],
                   "b_ax": spec.imu.accel_bias[0], "d_tau": 0.0}
    state_index = {"alpha": 3, "omega_alpha": 4, "v": 5, "omega": 6}
    subsets = {"pitch": ("alpha", "omega_alpha", "v", "b_y", "d_tau", "b_ax"),
               "yaw": ("omega", "b_z")}
    order = est.covariance_states
    out: dict[str, float] = {}
    for label, names in subsets.items():
        ix = [order.index(n) for n in names]
        values = []
        for j in range(1, res.est.shape[0]):
            k = j * every - 1  # the row holds the posterior after the sample at t_k
            if k * (res.t[1] - res.t[0]) < skip_s:
                continue
            e = res.est[j]
            err = np.array([e[est.index(n)] - (res.x[k, state_index[n]] if n in state_index
                                               else truth_const[n]) for n in names])
            P = est.covariance(e)[np.ix_(ix, ix)]
            values.append(float(err @ np.linalg.solve(P, err)))
        out[f"nees_{label}"] = float(np.mean(values))
        out[f"nees_{label}_dim"] = len(names)
    return out


def consistency(names: Sequence[str] = MEASURED_BASES, kind: str = "smc"
                ) -> list[dict[str, Any]]:
    """RMS errors of both estimators and the EKF's NEES on the measured scenarios."""
    rows = []
    spec = SensorSpec()
    for name, est in progress.track([(n, e) for n in names for e in ("ekf", "cf")],
                                    "estimation study: consistency"):
        sc = scenarios.load(name)
        res = run(sc, kind, Sensing(spec, est))
        m = metrics(res, sc.sim.dt)
        row = {"scenario": name, "controller": kind, "estimator": est,
               **{k: v for k, v in m.items() if k.startswith("estimation_")},
               "final_position_error_m": m["final_position_error_m"]}
        if est == "ekf":
            row.update(nees(res, spec))
        bias = {n: float(res.est[-1, res.est_names.index(n)]) for n in ("b_x", "b_y", "b_z")}
        row.update({f"{n}_final": v for n, v in bias.items()})
        rows.append(row)
    return rows


def convergence(out: Path) -> list[dict[str, Any]]:
    """Tilt estimate from 0.1 rad wrong and bias estimates (line_sensors, 20 s): a plot and the
    times to stay within 0.01 rad and the biases' errors at 10 s."""

    sc = scenarios.load("line").with_changes(duration=20.0)
    spec = SensorSpec()
    fig = file_figure((11, 4))
    ax = fig.subplots(1, 2)
    rows = []
    for k, est in enumerate(("ekf", "cf")):
        for sign in (1.0, -1.0):
            xhat0 = sc.x0.copy()
            xhat0[3] += 0.1 * sign
            res = run(sc, "smc", Sensing(spec, est), xhat0=xhat0)
            t = res.t[:res.xhat.shape[0]]
            err = np.abs(res.xhat[:, 3] - res.x[:res.xhat.shape[0], 3])
            bad = np.flatnonzero(err >= 0.01)
            settle = float(t[bad[-1] + 1]) if bad.size else 0.0
            ax[0].semilogy(t, np.maximum(err, 1e-6), f"C{k}", lw=0.7,
                           label=f"{est}, {0.1 * sign:+.1f} rad" if sign > 0 else None)
            i10 = round(10.0 / (sc.sim.dt * res.theta_every))
            b = {n: float(res.est[i10, res.est_names.index(n)]) for n in ("b_x", "b_y", "b_z")}
            rows.append({"estimator": est, "initial_tilt_error_rad": 0.1 * sign,
                         "time_within_0.01_rad_s": settle,
                         **{f"{n}_error_at_10s_pct": 100 * abs(v - true) / abs(true)
                            for (n, v), true in zip(b.items(), spec.imu.gyro_bias,
                                                    strict=True)}})
            if sign > 0:
                for j, n in enumerate(("b_x", "b_y", "b_z")):
                    ax[1].plot(res.theta_t, res.est[:, res.est_names.index(n)],
                               f"C{j}", ls="-" if est == "ekf" else ":",
                               label=f"{style.symbol(n)} ({est})")
    for j, true in enumerate(spec.imu.gyro_bias):
        ax[1].axhline(true, color=f"C{j}", lw=0.6, ls="--")
    ax[0].axhline(0.01, color="k", lw=0.8, ls=":")
    ax[0].set(xlabel="t [s]", ylabel=r"$|\hat\alpha - \alpha|$ [rad]",
              title="from an initial tilt estimate 0.1 rad wrong (line)")
    ax[1].set(xlabel="t [s]", ylabel="[rad/s]", title="gyro biases (dashed: true)")
    for a in ax:
        a.grid(alpha=0.3, which="both")
    save(finish_figure(fig), out / "convergence.png")  # legends where they cover no data
    return rows


#: Columns of the study's own keys (the metrics' columns are ``report.METRIC_COLS``).
COLS: dict[str, report.Col] = {c.key: c for c in (
    report.Col("controller", "controller", kind="text"),
    report.Col("scenario", "scenario", kind="text"),
    report.Col("estimator", "estimator", kind="text"),
    report.Col("loop", "loop", kind="text"),
    report.Col("status", "status", kind="text"),
    report.Col("phi", "boundary layer", "rad/s"),
    report.Col("perturbation_growth", "growth of a 1e-12 m perturbation in 6 s", "m"),
    report.Col("nees_pitch", "mean NEES, pitch (dim 6)"),
    report.Col("nees_yaw", "mean NEES, yaw (dim 2)"),
    report.Col("initial_tilt_error_rad", "initial tilt estimate error", "rad"),
    report.Col("time_within_0.01_rad_s", "time to stay within 0.01 rad", "s"),
    *(report.Col(f"b_{a}_error_at_10s_pct", f"gyro bias {a} error at 10 s", "%")
      for a in "xyz"),
)}


def _cols(*keys: str) -> list[report.Col]:
    return [COLS[k] if k in COLS else report.metric(k) for k in keys]


def side_by_side_table(rows: Sequence[dict[str, Any]]) -> str:
    """One line per (scenario, controller), the four loops side by side: final error [mm],
    max |alpha| [rad], torque chattering [N m]; '(fell)' where the robot fell."""
    by: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for r in rows:
        by.setdefault((r["scenario"], r["controller"]), {})[r["loop"]] = r
    loops = [lp for lp in LOOPS if any(lp in v for v in by.values())]
    head = "| scenario | controller | " + " | ".join(
        f"{lp}: final mm / max alpha / chatter N m" for lp in loops) + " |"
    lines = [head, "|---|---|" + "---|" * len(loops)]
    for (name, kind), per in by.items():
        cells = []
        for lp in loops:
            r = per.get(lp)
            if r is None:
                cells.append("")
                continue
            fell = " (fell)" if r["fell"] else ""
            cells.append(f"{1000 * r['final_position_error_m']:.1f} / "
                         f"{r['max_abs_alpha_rad']:.3f} / "
                         f"{r['torque_chattering_rms_nm']:.2f}{fell}")
        lines.append(f"| {name} | {kind} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write(out: Path, *, quick: bool = False) -> dict[str, Any]:
    """Run the study and write ``out/estimation.md``, ``*.json`` and the plots; ``quick``:
    only the measured bases (line, circle, figure8) in the side-by-side table and three
    layers."""
    out.mkdir(parents=True, exist_ok=True)
    names = list(MEASURED_BASES) if quick else None

    def keep(fname: str, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
        (out / fname).write_text(json.dumps(rows, indent=2) + "\n")
        return rows

    conv = keep("convergence.json", convergence(out))
    cons = keep("consistency.json", consistency())
    sbs = keep("side_by_side.json", side_by_side(names))
    bl = keep("boundary_layer.json", boundary_layer((0.05, 0.3, 1.0) if quick else LAYERS))

    api = manifest()
    ops = {n: e["ops"] for n, e in api.get("estimators", {}).items()}
    bl_line = [r for r in bl if r["scenario"] == "line"]
    text = [
        "# Estimation study (`sbtwr estimation`)", "", __doc__ or "",
        "## Ideal state and estimated state, side by side", "",
        "Default sensors (`runtime/sensing.py`): MPU-6050-class IMU 10 cm up the body "
        "(gyro 8.7e-5 rad/s/sqrt(Hz), biases [0.01, -0.005, 0.008] rad/s; accelerometer "
        "3.9e-3 m/s^2/sqrt(Hz), biases [0.05, -0.03, 0.02] m/s^2), 2048-count encoders, 1 ms "
        "delay, seed 1. Chatter: RMS of the torques above 10 Hz after the first 10 s.", "",
        side_by_side_table(sbs), "",
        "## The boundary layer under noise (line; circle and figure-eight in the JSON)", "",
        report.table(bl_line, _cols("controller", "phi", "loop", "status",
                                    "final_position_error_m", "torque_rms_nm",
                                    "torque_chattering_rms_nm", "perturbation_growth")), "",
        "## Consistency and accuracy of the estimators (smc, default sensors)", "",
        report.table(cons, _cols("scenario", "estimator", "estimation_rms_alpha_rad",
                                 "estimation_max_abs_alpha_error_rad",
                                 "estimation_rms_omega_alpha_rad_s", "estimation_rms_v_m_s",
                                 "estimation_rms_omega_rad_s", "estimation_rms_position_m",
                                 "estimation_rms_heading_rad", "nees_pitch", "nees_yaw",
                                 "final_position_error_m")), "",
        "NEES: mean over t > 5 s of e^T P^-1 e on the pitch subset (dimension 6) and the yaw "
        "subset (dimension 2).", "",
        "## Convergence", "",
        report.table(conv, _cols("estimator", "initial_tilt_error_rad",
                                 "time_within_0.01_rad_s", "b_x_error_at_10s_pct",
                                 "b_y_error_at_10s_pct", "b_z_error_at_10s_pct")),
        "", "![convergence](convergence.png)", "",
        "Step costs (operations after CSE, `generated/c/sbtwr_c.json`): " +
        ", ".join(f"{n} {v}" for n, v in ops.items()) +
        "; instructions on the Cortex-M4F: `make bench` (BENCHMARKS.md).",
    ]
    (out / "estimation.md").write_text("\n".join(text) + "\n")
    return {"side_by_side": sbs, "boundary_layer": bl, "consistency": cons,
            "convergence": conv}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sbtwr.studies.estimation [--out DIR] [--quick]``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m sbtwr.studies.estimation", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("results/estimation"))
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    write(args.out, quick=args.quick)
    print((args.out / "estimation.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

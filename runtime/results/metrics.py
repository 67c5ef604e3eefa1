"""Metrics of a closed-loop run (what metrics.json holds) and the check of a scenario's
[targets] against them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..core import layout
from ..sim.loop import MOTOR_SERIES, SimResult

#: The scalar metrics of a run: name -> (unit, what). Every one but duration_s can be a
#: [targets] entry (an upper limit).
METRICS: dict[str, tuple[str, str]] = {
    "duration_s": ("s", "time simulated (up to a fall)"),
    "rms_position_error_m": ("m", "RMS of |p - p_r| over the whole run (initial offset included)"),
    "rms_position_error_last10s_m": ("m", "RMS of |p - p_r| over the last 10 s"),
    "final_position_error_m": ("m", "|p - p_r| at the end"),
    "final_heading_error_rad": ("rad", "|theta_r - theta| (wrapped) at the end"),
    "max_abs_alpha_rad": ("rad", "largest tilt |alpha|"),
    "max_abs_torque_nm": ("N m", "largest applied wheel torque"),
    "control_effort_n2m2s": ("N^2 m^2 s", "integral of tau_r^2 + tau_l^2"),
    "torque_rms_nm": ("N m", "RMS of the applied wheel torques"),
    "torque_chattering_rms_nm": ("N m", "RMS of the torques' content above 10 Hz after the "
                                        "first 10 s (torque_chattering)"),
}
#: The metrics of a measured run only (a scenario with [sensors]): the estimate the controller
#: used against the true state.
MEASURED_METRICS: dict[str, tuple[str, str]] = {
    "estimation_rms_alpha_rad": ("rad", "RMS of alpha_hat - alpha"),
    "estimation_max_abs_alpha_error_rad": ("rad", "largest |alpha_hat - alpha|"),
    "estimation_rms_position_m": ("m", "RMS of |p_hat - p|"),
    "estimation_final_position_m": ("m", "|p_hat - p| at the end (odometry drift)"),
    "estimation_rms_heading_rad": ("rad", "RMS of theta_hat - theta (wrapped)"),
    "estimation_rms_omega_alpha_rad_s": ("rad/s", "RMS of the pitch rate's estimation error"),
    "estimation_rms_v_m_s": ("m/s", "RMS of the speed's estimation error"),
    "estimation_rms_omega_rad_s": ("rad/s", "RMS of the yaw rate's estimation error"),
}
#: The metrics of a voltage-output run (the motors, ``SimResult.motor``), beside ``METRICS``.
MOTOR_METRICS: dict[str, tuple[str, str]] = {
    "peak_current_a": ("A", "largest |winding current| of either motor (end of each period)"),
    "peak_voltage_v": ("V", "largest |motor voltage| commanded"),
    "peak_duty": ("1", "largest |PWM duty| (voltage / supply)"),
    "saturated_fraction": ("1", "fraction of the periods in which the output stage could not "
                                "give the commanded torque (current or voltage limit)"),
    "electrical_energy_j": ("J", "sum over the motors of V i dt (net: regeneration counts "
                                 "negative), i at the end of each period"),
}
TAIL_S = 10.0  # the window of rms_position_error_last10s_m [s]
CHATTER_HZ = 10.0  # torque_chattering's cutoff [Hz]


def target_names() -> tuple[str, ...]:
    """The metrics a [targets] table may limit (the measured ones need [sensors], the motor
    ones output = "voltage")."""
    return tuple(k for k in (*METRICS, *MEASURED_METRICS, *MOTOR_METRICS) if k != "duration_s")


def _col(names: layout.Names, name: str) -> int:
    return names.index(name)


def position_error(res: SimResult) -> np.ndarray:
    """|p - p_r| at each sample [m], shape (n+1,)."""
    s, r = layout.state(), layout.reference()
    return np.hypot(res.x[:, _col(s, "x")] - res.ref[:, _col(r, "x_r")],
                    res.x[:, _col(s, "y")] - res.ref[:, _col(r, "y_r")])


def heading_error(res: SimResult, rows: slice = slice(None)) -> np.ndarray:
    """theta_r - theta wrapped to (-pi, pi] [rad] at the samples ``rows`` (default all: shape
    (n+1,))."""
    d = (res.ref[rows, _col(layout.reference(), "theta_r")]
         - res.x[rows, _col(layout.state(), "theta")])
    return np.arctan2(np.sin(d), np.cos(d))


def estimation_error(res: SimResult) -> np.ndarray:
    """xhat - x at each sampling instant t_k, k = 0..n-1, shape (n, n_state), the heading
    wrapped to (-pi, pi] (a measured run only)."""
    if res.xhat is None:
        raise ValueError("the run was not measured: it has no estimate")
    e = res.xhat - res.x[:res.xhat.shape[0]]
    k = _col(layout.state(), "theta")
    e[:, k] = np.arctan2(np.sin(e[:, k]), np.cos(e[:, k]))
    return e


def estimation_metrics(res: SimResult) -> dict[str, float]:
    """``MEASURED_METRICS`` of a measured run: the errors of the estimate the controller used,
    against the true state."""
    e = estimation_error(res)
    if e.shape[0] == 0:
        return {}
    s = layout.state()
    rms = np.sqrt(np.mean(e**2, axis=0))
    pos = np.hypot(e[:, _col(s, "x")], e[:, _col(s, "y")])
    return {
        "estimation_rms_alpha_rad": float(rms[_col(s, "alpha")]),
        "estimation_max_abs_alpha_error_rad": float(np.max(np.abs(e[:, _col(s, "alpha")]))),
        "estimation_rms_position_m": float(np.sqrt(np.mean(pos**2))),
        "estimation_final_position_m": float(pos[-1]),
        "estimation_rms_heading_rad": float(rms[_col(s, "theta")]),
        "estimation_rms_omega_alpha_rad_s": float(rms[_col(s, "omega_alpha")]),
        "estimation_rms_v_m_s": float(rms[_col(s, "v")]),
        "estimation_rms_omega_rad_s": float(rms[_col(s, "omega")]),
    }


def torque_chattering(res: SimResult, dt: float, cutoff_hz: float = CHATTER_HZ,
                      skip_s: float = TAIL_S) -> float:
    """RMS [N m] of the torques' content above ``cutoff_hz`` after the first ``skip_s``
    seconds (the transient): what a boundary layer lets noise, delay and switching put on the
    motors (FFT of each wheel's torque, Parseval)."""
    u = res.u[round(skip_s / dt):]
    if u.shape[0] < 16:
        return 0.0
    spec = np.fft.rfft(u - u.mean(axis=0), axis=0)
    f = np.fft.rfftfreq(u.shape[0], dt)
    # one-sided spectrum: |X_k|^2 counts twice (except DC and Nyquist, negligible here)
    power = 2.0 * np.sum(np.abs(spec[f > cutoff_hz]) ** 2) / u.shape[0] ** 2 / u.shape[1]
    return float(np.sqrt(power))


def metrics(res: SimResult, dt: float) -> dict[str, Any]:
    """Status and the scalar ``METRICS`` of a run (``dt`` the control period [s]), and for a
    measured run the ``MEASURED_METRICS``. Position errors are always the true state's."""
    e = position_error(res)
    tail = e[res.t >= res.t[-1] - TAIL_S]
    u = res.u if res.u.size else np.zeros((1, len(layout.inputs())))
    out = {
        "status": res.status,
        "fell": bool(res.fell),
        "message": res.message,
        "duration_s": float(res.t[-1]),
        "rms_position_error_m": float(np.sqrt(np.mean(e**2))),
        "rms_position_error_last10s_m": float(np.sqrt(np.mean(tail**2))),
        "final_position_error_m": float(e[-1]),
        "final_heading_error_rad": float(abs(heading_error(res, slice(-1, None))[0])),
        "max_abs_alpha_rad": float(np.max(np.abs(res.x[:, _col(layout.state(), "alpha")]))),
        "max_abs_torque_nm": float(np.max(np.abs(u))),
        "control_effort_n2m2s": float(np.sum(u**2) * dt),
        "torque_rms_nm": float(np.sqrt(np.mean(u**2))),
        "torque_chattering_rms_nm": torque_chattering(res, dt),
        **(estimation_metrics(res) if res.measured else {}),
    }
    if getattr(res, "motor", None) is not None:
        out.update(motor_metrics(res, dt))
    return out


def motor_metrics(res: SimResult, dt: float) -> dict[str, float]:
    """``MOTOR_METRICS`` of a voltage-output run (zeros for a run that stopped at once)."""

    col = {n: i for i, (n, _) in enumerate(MOTOR_SERIES)}
    motor = getattr(res, "motor", None)
    m = motor if motor is not None and motor.size else np.zeros((1, len(col)))
    V = m[:, [col["V_r"], col["V_l"]]]
    i = m[:, [col["i_r"], col["i_l"]]]
    return {
        "peak_current_a": float(np.max(np.abs(i))),
        "peak_voltage_v": float(np.max(np.abs(V))),
        "peak_duty": float(np.max(np.abs(m[:, [col["duty_r"], col["duty_l"]]]))),
        "saturated_fraction": float(np.mean(m[:, col["saturated"]] > 0.5)),
        "electrical_energy_j": float(np.sum(V * i) * dt),
    }


def check_targets(m: Mapping[str, Any], targets: Mapping[str, float]
                  ) -> dict[str, dict[str, Any]]:
    """Per target: ``{"limit", "value", "met"}`` (met: value <= limit)."""
    return {k: {"limit": float(lim), "value": float(m[k]), "met": bool(m[k] <= lim)}
            for k, lim in targets.items()}


def verdict(m: Mapping[str, Any], checked: Mapping[str, Mapping[str, Any]]) -> str:
    """``"met"`` (completed, every target met), ``"fell"``/``"non-finite"`` (did not
    complete) or ``"missed: <target>, ..."``."""
    if m["status"] != "completed":
        return str(m["status"])
    missed = [k for k, c in checked.items() if not c["met"]]
    return "missed: " + ", ".join(missed) if missed else "met"

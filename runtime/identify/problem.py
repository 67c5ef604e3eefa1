"""From a checked log and a prior to the arrays of a fit (``fit.Problem``)."""

from __future__ import annotations

import math

import numpy as np

from ..robot import motors as motors_mod
from . import initial, logs
from .fit import Problem
from .model import Model, q_names
from .prior import Prior

#: A white-noise density of 0 in the prior still gets this floor of a sample's std (the
#: readings are floats; a zero weight would make the channel an equality).
SIGMA_FLOOR = {"gyro": 1e-5, "accel": 1e-4}


def model_for(log: logs.SensorLog, prior: Prior) -> Model:
    """The model of this log's drive and the prior's motors."""
    inductive = prior.robot.motors is not None and prior.robot.motors.inductive
    if log.drive_kind == "voltage" and prior.robot.motors is None:
        raise logs.LogError(f"{log.source}: logs voltages, but the prior {prior.source} has no "
                            "[motors] table (a torque-driven robot logs torque_r, torque_l)")
    return Model(log.drive_kind, inductive, log.dt)


def readings(log: logs.SensorLog, prior: Prior) -> np.ndarray:
    """(n, n_channels) in ``CHANNELS`` order: the IMU as logged, the encoders as angles at the
    middle of their count ((c + 1/2) 2 pi / cpr: the encoder truncates), currents or NaN."""
    res = prior.sensors.encoders.resolution
    cur = log.current if log.current is not None else np.full((log.n, 2), np.nan)
    return np.hstack([log.imu, (log.enc + 0.5) * res, cur])


def sigmas(log: logs.SensorLog, prior: Prior) -> np.ndarray:
    """Standard deviation of one sample per channel: white-noise density / sqrt(dt) for the
    IMU, the quantisation's res / sqrt(12) for the encoders, the prior's current noise (inf
    without currents: unused)."""
    imu, dt = prior.sensors.imu, log.dt
    g = max(imu.gyro_noise / math.sqrt(dt), SIGMA_FLOOR["gyro"])
    a = max(imu.accel_noise / math.sqrt(dt), SIGMA_FLOOR["accel"])
    e = prior.sensors.encoders.resolution / math.sqrt(12.0)
    c = float(prior.settings["current_noise"]) if log.current is not None else np.inf
    out = np.array([g] * 3 + [a] * 3 + [e] * 2 + [c] * 2)
    return out


def max_wheel_rate(prior: Prior) -> float:
    """What a wheel can turn relative to the body [rad/s], for the encoder-jump check: twice
    the motors' no-load speed at the supply (or 200 rad/s for a torque-driven robot)."""
    m: motors_mod.MotorSet | None = prior.robot.motors
    return 2.0 * m.no_load_speed() if m is not None else 200.0


def build(log: logs.SensorLog, prior: Prior) -> Problem:
    """The Problem of fitting ``log`` (all its rows; segments choose among them)."""
    model = model_for(log, prior)
    Y = readings(log, prior)
    q0 = prior.q0
    gb = np.asarray(prior.sensors.imu.gyro_bias)
    S0 = initial.states(model, Y, log.dt, prior.robot["R"], gb)
    lo, hi = prior.limits()
    M = max(1, round(float(prior.settings["interval"]) / log.dt))
    return Problem(model, Y, log.drive, sigmas(log, prior), q0, prior.free_index(),
                   prior.scales(), lo, hi, S0, M, physical_inequalities(prior))


#: The physical-body rules a robot file must satisfy (``sbtwr.robot.params._triangle``): the
#: body's principal inertias obey the triangle inequality, a wheel has Iwa <= 2 Iwd. As rows
#: of A q >= 0 over q's entries.
TRIANGLES = ((("Ixx", 1.0), ("Iyy", 1.0), ("Izz", -1.0)),
             (("Iyy", 1.0), ("Izz", 1.0), ("Ixx", -1.0)),
             (("Izz", 1.0), ("Ixx", 1.0), ("Iyy", -1.0)),
             (("Iwd", 2.0), ("Iwa", -1.0)))


def physical_inequalities(prior: Prior) -> np.ndarray:
    """The rows of ``TRIANGLES`` that involve a free entry (the others hold at the prior)."""
    names = q_names()
    rows = []
    for rule in TRIANGLES:
        if any(n in prior.free for n, _ in rule):
            a = np.zeros(len(names))
            for n, c in rule:
                a[names.index(n)] = c
            rows.append(a)
    return np.array(rows).reshape(len(rows), len(names))


def excitation(log: logs.SensorLog) -> np.ndarray:
    """Per-row score of how much a row excites the model: the drive's and the rates'
    deviations from their means, each in units of its own spread."""
    parts = [log.drive, log.imu[:, 1:3]]
    score = np.zeros(log.n)
    for arr in parts:
        a = np.nan_to_num(arr - np.nanmean(arr, axis=0))
        sd = np.maximum(a.std(axis=0), 1e-12)
        score += np.sum((a / sd) ** 2, axis=1)
    return score

"""The identification model: the generated plant with rotors and motors, the generated sensor
models, and the vector q of every quantity a fit may free, composed as CasADi functions.

No equation is written here: the rates are the generated ``dynamics_motors_l0`` (inductance
neglected) or ``dynamics_motors`` (currents as states) with the voltages as input, or
``dynamics`` for a torque-driven robot; the relative wheel angles integrate the generated
``wheel_rates``; the readings are the generated ``sensors`` (gyro, specific force at the mount
in the IMU's axes, misaligned about the axle by ``imu.pitch_offset``; wheel angles relative to
the body), plus constant biases.

The fit's state is s = [alpha, omega_alpha, v, omega, (i_r, i_l), w_r, w_l]: the model is
invariant under the position (x, y) and the heading theta, and no sensor sees them, so they
are held at 0 (``layout.state()`` names the entries of x). w are the wheel angles relative to
the body (the encoders' quantity, ``sensors``' ``wheel``).

Timing (the log contract): row k's drive acts over [t_k, t_k+1); the readings at t_k are
those of the state at t_k with the state derivative under the drive just before t_k (row
k - 1), as the simulator samples them (``sbtwr.sim.loop``); the current at t_k is the one just
after row k's voltage is applied (with L = 0 the algebraic current of ``dynamics_motors_l0`` at
row k's voltage).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from ..core import artifacts, layout

#: State entries held at 0 in the fit (no sensor sees them, the model is invariant in them).
UNSEEN = ("x", "y", "theta")
#: The IMU's quantities a fit may free besides p and m: name -> size.
IMU_ENTRIES = (("imu.mount", 3), ("imu.gyro_bias", 3), ("imu.accel_bias", 3),
               ("imu.pitch_offset", 1))
#: The readings of one row, in the order of the model's output.
CHANNELS = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z", "enc_r", "enc_l",
            "current_r", "current_l")


def motor_names() -> tuple[str, ...]:
    """m's entries (``generated/motors.json`` ``parameters``)."""
    recs = artifacts.load_json("motors.json")["parameters"]
    return tuple(str(r["name"]) for r in sorted(recs, key=lambda r: int(r["index"])))


def q_names() -> tuple[str, ...]:
    """Every entry of q: p's names, m's names, then the IMU's (``imu.mount[0]``, ...)."""
    imu = []
    for name, n in IMU_ENTRIES:
        imu += [name] if n == 1 else [f"{name}[{i}]" for i in range(n)]
    return (*layout.parameters().names, *motor_names(), *imu)


@dataclass(frozen=True)
class Model:
    """The composed model for one drive kind and motor model.

    ``drive`` "voltage" (a robot with motors) or "torque"; ``inductive`` the motors' currents
    are states (inductance > 0); ``dt`` the log's period [s]; ``substeps`` RK4 steps per row.
    """

    drive: str
    inductive: bool
    dt: float
    substeps: int = 4

    @property
    def n_cur(self) -> int:
        return 2 if (self.drive == "voltage" and self.inductive) else 0

    @property
    def state_names(self) -> tuple[str, ...]:
        seen = tuple(n for n in layout.state().names if n not in UNSEEN)
        return (*seen, *(("i_r", "i_l") if self.n_cur else ()), "w_r", "w_l")

    @property
    def n_s(self) -> int:
        return len(self.state_names)

    @property
    def n_q(self) -> int:
        return len(q_names())

    def split(self, q: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
        """(p, m, mount, gyro_bias, accel_bias, pitch_offset) of q."""
        n_p, n_m = len(layout.parameters()), len(motor_names())
        k = n_p + n_m
        return q[:n_p], q[n_p:k], q[k:k + 3], q[k + 3:k + 6], q[k + 6:k + 9], q[k + 9]

    def full_state(self, s: ca.SX) -> ca.SX:
        """x (the generated layout) of s, the unseen entries 0."""
        names = layout.state().names
        seen = [n for n in names if n not in UNSEEN]
        return ca.vertcat(*[s[seen.index(n)] if n in seen else 0 for n in names])

    def rates(self, s: ca.SX, u: ca.SX, q: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(ds/dt, xdot of the generated layout, currents) under drive u (derived: the
        generated dynamics named in the module docstring)."""
        p, m = self.split(q)[:2]
        x = self.full_state(s)
        n_x = len(layout.state())
        if self.drive == "torque":
            xdot, cur = artifacts.function("dynamics")(x, u, p), ca.SX.zeros(2)
        elif self.inductive:
            xc = artifacts.function("dynamics_motors")(ca.vertcat(x, s[4:6]), u, p, m)
            xdot, cur = xc[:n_x], xc[n_x:]
        else:
            xdot, cur = artifacts.function("dynamics_motors_l0")(x, u, p, m)
        keep = [i for i, n in enumerate(layout.state().names) if n not in UNSEEN]
        w = artifacts.function("wheel_rates")(x, p)
        ds = ca.vertcat(xdot[keep], cur if self.n_cur else ca.SX(0, 1), w)
        if self.n_cur:
            cur = s[4:6]
        return ds, xdot, cur

    def readings(self, s: ca.SX, u_before: ca.SX, u_row: ca.SX, q: ca.SX) -> ca.SX:
        """The row's readings in ``CHANNELS`` order (module docstring's timing)."""
        p, _, mount, gb, ab, delta = self.split(q)
        x = self.full_state(s)
        _, xdot, _ = self.rates(s, u_before, q)
        i_alpha = layout.state().index("alpha")
        wheel_rel = s[self.n_s - 2:]
        gyro, accel, wheel = artifacts.function("sensors")(x, xdot, p, ca.vertcat(mount, delta),
                                                           wheel_rel + x[i_alpha])
        cur = self.rates(s, u_row, q)[2]
        return ca.vertcat(gyro + gb, accel + ab, wheel, cur)

    def step(self, s: ca.SX, u: ca.SX, q: ca.SX) -> ca.SX:
        """s one row later under u held: ``substeps`` classical RK4 steps."""
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            k1 = self.rates(s, u, q)[0]
            k2 = self.rates(s + h / 2 * k1, u, q)[0]
            k3 = self.rates(s + h / 2 * k2, u, q)[0]
            k4 = self.rates(s + h * k3, u, q)[0]
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return s

    @cached_property
    def row(self) -> ca.Function:
        """(s, u_before, u, q) -> (s_next, y): one row (``CHANNELS`` readings at its start)."""
        s, q = ca.SX.sym("s", self.n_s), ca.SX.sym("q", self.n_q)
        ub, u = ca.SX.sym("u_before", 2), ca.SX.sym("u", 2)
        return ca.Function("row", [s, ub, u, q],
                           [self.step(s, u, q), self.readings(s, ub, u, q)],
                           ["s", "u_before", "u", "q"], ["s_next", "y"])

    def interval(self, rows: int) -> ca.Function:
        """(s0, U (2, rows + 1): the drive of the row before and of the ``rows`` rows, q) ->
        (s_end, Y (n_channels, rows)): one shooting interval."""
        s0, q = ca.SX.sym("s0", self.n_s), ca.SX.sym("q", self.n_q)
        U = ca.SX.sym("U", 2, rows + 1)
        s, ys = s0, []
        for j in range(rows):
            s, y = self.row(s, U[:, j], U[:, j + 1], q)
            ys.append(y)
        return ca.Function("interval", [s0, U, q], [s, ca.horzcat(*ys)],
                           ["s0", "U", "q"], ["s_end", "Y"])


def q_vector(p: np.ndarray, m: np.ndarray, mount: np.ndarray, gyro_bias: np.ndarray,
             accel_bias: np.ndarray, pitch_offset: float) -> np.ndarray:
    """q from its parts (``q_names`` order)."""
    return np.concatenate([p, m, mount, gyro_bias, accel_bias, [pitch_offset]]).astype(float)

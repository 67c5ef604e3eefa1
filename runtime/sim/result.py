"""What a loop returns: the rows it logs (``Layout``, the same for every backend) and the
``SimResult`` assembled from them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core import artifacts, layout
from ..estimation import measurement
from .args import RunArgs
from .config import MOTOR_SERIES, STATUS_COMPLETED, STATUS_FELL, STATUS_NONFINITE, SimConfig

#: The status code a step logs last (``sbtwr.sim.step.status``): 1 ok, 0 already stopped.
CODE_FELL, CODE_NONFINITE = -1, -2


@dataclass
class SimResult:
    """Time series of one run. Rows are time steps; t[k] is the time of x[k]."""

    t: np.ndarray  # (n+1,) [s]
    x: np.ndarray  # (n+1, n_state)
    u: np.ndarray  # (n, n_input) torques applied over [t_k, t_k+1) [N m]
    diag: np.ndarray  # (n, n_diag) controller diagnostics at t_k
    ref: np.ndarray  # (n+1, n_ref) reference at t_k
    theta: np.ndarray | None  # (m, n_theta) adaptive parameters at theta_t, if any
    status: str = STATUS_COMPLETED
    message: str = ""
    diag_names: tuple[str, ...] = field(default_factory=tuple)
    theta_every: int = 1
    xhat: np.ndarray | None = None  # (n, n_state) the estimate the controller used at t_k
    readings: np.ndarray | None = None  # (n, n_readings) [gyro, accel, counts] at t_k
    est: np.ndarray | None = None  # (m, n_est) estimator state at theta_t (est_names)
    est_names: tuple[str, ...] = field(default_factory=tuple)
    #: voltage output: (n, 9) per period, columns ``MOTOR_SERIES`` (voltages and duties over
    #: the period, currents and motor torques at its end, 1 where the output stage could not
    #: give the commanded torque); None for torque output
    motor: np.ndarray | None = None
    #: the track stage (``sbtwr.sim.track_stage``): (m, n) its part of z at theta_t (the
    #: filter's est: b, e, b_z, P's upper triangle; then its sums); None without
    track: np.ndarray | None = None
    #: the torque dither stage (``sbtwr.sim.dither``): (n, n_input) the torque it added to the
    #: controller's output over [t_k, t_k+1) [N m] (already in ``u`` and the voltages); None
    #: without the stage
    dither: np.ndarray | None = None

    @property
    def fell(self) -> bool:
        return self.status != STATUS_COMPLETED

    @property
    def measured(self) -> bool:
        """The controller was closed on sampled sensors (``xhat`` is set)."""
        return self.xhat is not None

    @property
    def theta_t(self) -> np.ndarray:
        """Times of the rows of ``theta`` and ``est`` [s]."""
        dt = self.t[1] - self.t[0] if self.t.size > 1 else 0.0
        rows = [a.shape[0] for a in (self.theta, self.est) if a is not None]
        return np.arange(max(rows, default=0)) * self.theta_every * dt


def reading_sizes() -> tuple[int, int, int]:
    """Sizes of the generated ``sensors``' outputs (gyro, accel, wheel)."""
    fn = artifacts.function("sensors")
    return fn.size1_out(0), fn.size1_out(1), fn.size1_out(2)


def reading_columns() -> list[tuple[str, int]]:
    """The readings a measured loop logs, (name, size) in z's order (the generated layout,
    ``sbtwr.estimation.measurement``): each entry of z as the estimator got it, a counter as
    its counts (the column ``counts``: the registry has one counter entry, the encoders)."""
    return [("counts" if e.counter else e.name, e.size) for e in measurement.z_entries()]


def reading_names() -> tuple[tuple[str, str], ...]:
    """(name, unit) of each column of ``SimResult.readings``: z's entry names (``gyro_x``),
    a counter's as ``counts_<wheel>`` (``dphi_r`` -> ``counts_r``) in counts."""
    out: list[tuple[str, str]] = []
    for e in measurement.z_entries():
        if e.counter:
            out += [("counts_" + n.rsplit("_", 1)[-1], "counts") for n in e.entries]
        else:
            out += [(n, e.unit) for n in e.entries]
    return tuple(out)


@dataclass(frozen=True)
class Layout:
    """The rows a loop logs (the compiled and the SIL loop log the same).

    Per step: [x_next(n_state), alive, u(n_input), diag(n_diag), <measured: xhat(n_state),
    readings(n_readings)>, <voltage output: motor (``MOTOR_SERIES``)>, code]: x after the
    step, the torque applied over it (its mean when the delay splits the period; the command
    with voltage output), the controller's diagnostics and, in a measured loop, the
    estimate the controller used and the sensor readings it came from ([gyro, accel] with their
    errors, the encoder counts: the generated ``sensors``' outputs). Every ``slow_every`` steps:
    [est(n_est), theta(n_theta), <track stage: track(n_track)>]. Sizes are the generated
    layouts'.
    """

    n_diag: int
    n_theta: int
    measured: bool = False
    n_est: int = 0
    motors: bool = False  # voltage output: the motor series (MOTOR_SERIES) before the code
    n_track: int = 0  # the track stage's part of z (``sbtwr.sim.track_stage``), slow rows

    @property
    def n_x(self) -> int:
        return len(layout.state())

    @property
    def n_u(self) -> int:
        return len(layout.inputs())

    @property
    def n_log(self) -> int:
        return self.columns()["code"].stop

    @property
    def n_slow(self) -> int:
        return self.n_est + self.n_theta + self.n_track

    def columns(self) -> dict[str, slice]:
        """Name -> columns of a log row."""
        nx, nu, nd = self.n_x, self.n_u, self.n_diag
        out: dict[str, slice] = {}
        k = 0
        parts = [("x", nx), ("alive", 1), ("u", nu), ("diag", nd)]
        if self.measured:
            parts += [("xhat", nx), *reading_columns()]
        if self.motors:
            parts.append(("motor", len(MOTOR_SERIES)))
        for name, size in [*parts, ("code", 1)]:
            out[name] = slice(k, k + size)
            k += size
        return out


def assemble_result(cfg: SimConfig, args: RunArgs, LOG: np.ndarray, SLOW: np.ndarray,
                    lay: Layout, diag_names: tuple[str, ...], *,
                    est0: np.ndarray | None = None, est_names: tuple[str, ...] = (),
                    track0: np.ndarray | None = None) -> SimResult:
    """A SimResult from a loop's logs (``Layout``): LOG (done, n_log), SLOW (done //
    theta_every, n_slow); stops at the first bad code."""
    cols = lay.columns()
    codes = LOG[:, -1]
    bad = np.flatnonzero(codes < 0.5)
    m = codes.size if bad.size == 0 else int(bad[0])
    status, message = STATUS_COMPLETED, ""
    if bad.size:
        status = STATUS_FELL if codes[m] == CODE_FELL else STATUS_NONFINITE
        t_stop = (m + 1) * cfg.dt
        message = (f"robot fell (|alpha| > {cfg.fall_angle} rad) at t = {t_stop:.3f} s"
                   if status == STATUS_FELL else
                   f"state or torque became non-finite at t = {t_stop:.3f} s")
    rows = m // args.theta_every
    ne = lay.n_est
    slow = SLOW[:rows]
    nt = ne + args.theta0.size
    theta = (np.vstack([args.theta0, slow[:, ne:nt]]) if args.theta0.size else None)
    track = None
    if lay.n_track and track0 is not None:
        track = np.vstack([track0, slow[:, nt:nt + lay.n_track]])
    est = None
    if ne and est0 is not None:
        est = np.vstack([est0, slow[:, :ne]])
    readings = None
    if lay.measured:
        # the readings are adjacent columns after xhat: a view, no copy
        first, last = reading_columns()[0][0], reading_columns()[-1][0]
        readings = LOG[:m, cols[first].start:cols[last].stop]
    return SimResult(
        t=np.arange(m + 1) * cfg.dt,
        x=np.vstack([args.x0, LOG[:m, cols["x"]]]),
        u=LOG[:m, cols["u"]],
        diag=LOG[:m, cols["diag"]],
        ref=args.ref[:m + 1],
        theta=theta,
        status=status,
        message=message,
        diag_names=diag_names,
        theta_every=args.theta_every,
        xhat=LOG[:m, cols["xhat"]] if lay.measured else None,
        readings=readings,
        est=est,
        est_names=est_names,
        motor=LOG[:m, cols["motor"]] if lay.motors else None,
        track=track,
        dither=None if args.dither is None else args.dither.torques(m),
    )

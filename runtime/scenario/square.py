"""The square of UMBmark (Borenstein and Feng, 1996): four straight legs, each followed by a turn
in place of 90 degrees, clockwise or counter-clockwise, from rest to rest on every leg and
turn (UMBmark's formulas assume pivot turns); it then holds still at the start pose.

Each leg and each turn follows the waypoint paths' rest-to-rest time law
(``waypoints.rest_to_rest``: at most ``speed`` or ``rate``, the acceleration rising over
ramp / 2), so the reference satisfies (8) exactly: x_r_dot = v_r cos theta_r, y_r_dot = v_r sin
theta_r, theta_r_dot = omega_r.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .trajectory import Reference
from .waypoints import Motion, profile_limits, rest_to_rest

#: UMBmark's two runs: the turn direction of each corner (+1 counter-clockwise).
DIRECTIONS = {"cw": -1.0, "ccw": 1.0}
CORNERS = 4


@dataclass(frozen=True)
class SquareReference(Reference):
    """A square of ``side`` m from (x0, y0) at ``heading``, turning ``direction`` (+1
    counter-clockwise, -1 clockwise) at each corner: legs at most ``speed`` m/s, turns at most
    ``rate`` rad/s."""

    x0: float
    y0: float
    heading: float
    side: float
    direction: float
    speed: float
    rate: float
    ramp: float
    leg: Motion = field(init=False)
    turn: Motion = field(init=False)

    def __post_init__(self) -> None:
        accel, tau = profile_limits(self.speed, np.inf, self.ramp)
        object.__setattr__(self, "leg", rest_to_rest(self.side, self.speed, accel, tau))
        accel, tau = profile_limits(self.rate, np.inf, self.ramp)
        object.__setattr__(self, "turn", rest_to_rest(np.pi / 2, self.rate, accel, tau))

    @property
    def end_time(self) -> float:
        return CORNERS * (self.leg.duration + self.turn.duration)

    def corners(self) -> np.ndarray:
        """(5, 2): the start and the corners in order, the last the start again [m]."""
        out = [(self.x0, self.y0)]
        for k in range(CORNERS):
            h = self.heading + self.direction * k * np.pi / 2
            x, y = out[-1]
            out.append((x + self.side * np.cos(h), y + self.side * np.sin(h)))
        return np.array(out)

    def _rows(self, tt: np.ndarray) -> np.ndarray:
        period = self.leg.duration + self.turn.duration
        k = np.clip(np.floor(tt / period), 0, CORNERS - 1).astype(int)
        tau = np.clip(tt - k * period, 0.0, None)
        t_leg = np.minimum(tau, self.leg.duration)
        t_turn = tau - self.leg.duration
        done = tt >= self.end_time
        # before a corner's turn: on the leg; after it: turning; done: at rest at the start
        s, v, a = self.leg(t_leg)
        q, w, dw = self.turn(np.where(t_turn > 0, t_turn, 0.0))
        h = self.heading + self.direction * k * np.pi / 2
        c = self.corners()
        x = c[k, 0] + s * np.cos(h)
        y = c[k, 1] + s * np.sin(h)
        on_turn = t_turn > 0
        theta = h + np.where(on_turn, self.direction * q, 0.0)
        v = np.where(on_turn, 0.0, v)
        a = np.where(on_turn, 0.0, a)
        w = np.where(on_turn, self.direction * w, 0.0)
        dw = np.where(on_turn, self.direction * dw, 0.0)
        x, y = np.where(done, c[-1, 0], x), np.where(done, c[-1, 1], y)
        theta = np.where(done, self.heading + self.direction * 2 * np.pi, theta)
        z = np.zeros_like(tt)
        return np.column_stack([x, y, theta, np.where(done, z, v), np.where(done, z, w),
                                np.where(done, z, a), np.where(done, z, dw)])

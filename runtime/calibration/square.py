"""UMBmark's square driven on the odometry, in closed form: where the robot really stops.

The controller makes the odometry's pose follow the square (``runtime.scenario.square``), so
on each leg the odometry reads a straight line of ``side`` m and at each corner a turn in place
of 90 degrees. With the odometry's radii r_r, r_l and half-track c, a leg means wheel angles
phi_r = side / r_r, phi_l = side / r_l and a turn phi_r = -phi_l r_l / r_r with r_r phi_r =
d pi c / 2 (d = +1 counter-clockwise). The true wheels R_r, R_l and half-track b then move the
axle midpoint by ds = (R_r phi_r + R_l phi_l) / 2 and turn it by dtheta = (R_r phi_r - R_l
phi_l) / (2 b) (the rolling constraint, derive/model/mechanics.py), on an arc of constant
curvature (the wheels' rates keep their ratio over a leg or a turn): the chord is ds sinc(dtheta
/ 2) at the mid heading.
"""

from __future__ import annotations

import numpy as np

from ..scenario.square import CORNERS

#: One UMBmark run: (direction +1 ccw / -1 cw, end [x, y], the odometry's end [x, y]) [m].
Run = tuple[float, np.ndarray, np.ndarray]


def _arc(pose: np.ndarray, ds: float, dth: float) -> np.ndarray:
    chord = ds * np.sinc(dth / (2 * np.pi))  # np.sinc(x) = sin(pi x) / (pi x)
    h = pose[2] + dth / 2
    return np.array([pose[0] + chord * np.cos(h), pose[1] + chord * np.sin(h), pose[2] + dth])


def end_pose(side: float, direction: float, odometry: tuple[float, float, float],
             truth: tuple[float, float, float]) -> np.ndarray:
    """[x, y, theta] where the square ends, in the start pose's frame (x forward, y left) [m,
    m, rad]. ``odometry`` and ``truth``: (radius_right, radius_left, half_track) [m];
    ``direction`` +1 counter-clockwise, -1 clockwise."""
    r_r, r_l, c = odometry
    R_r, R_l, b = truth
    pose = np.zeros(3)
    for _ in range(CORNERS):
        phi_r, phi_l = side / r_r, side / r_l
        pose = _arc(pose, (R_r * phi_r + R_l * phi_l) / 2, (R_r * phi_r - R_l * phi_l) / (2 * b))
        phi_r = direction * np.pi * c / 2 / r_r
        phi_l = -phi_r * r_r / r_l
        pose = _arc(pose, (R_r * phi_r + R_l * phi_l) / 2, (R_r * phi_r - R_l * phi_l) / (2 * b))
    return pose


def stop(side: float, direction: float, used: tuple[float, float, float],
         truth: tuple[float, float, float], odo_end: np.ndarray) -> np.ndarray:
    """Where the robot stops [x, y] (m) when its odometry stops at ``odo_end`` [x, y] (m), off
    the square's end: the odometry's offset is a move in its own frame, and where the odometry
    is at the square's end the robot is at ``end_pose``'s (P, theta), so it stops at P +
    Rot(theta - d 2 pi) odo_end (first order in the offset; not P + odo_end: the true heading
    differs from the odometry's by the wheels' errors, 0.46 rad on a 4 m square with wheels
    0.5 % apart)."""
    x, y, th = end_pose(side, direction, used, truth)
    d = th - direction * 2 * np.pi
    c, s = np.cos(d), np.sin(d)
    return np.array([x + c * odo_end[0] - s * odo_end[1], y + s * odo_end[0] + c * odo_end[1]])

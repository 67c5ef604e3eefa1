"""Borenstein and Feng's UMBmark formulas (1996): the wheelbase and wheel-diameter errors from
the centres of gravity of the cw and ccw squares' end errors.

Borenstein, J. and Feng, L., "Measurement and correction of systematic odometry errors in
mobile robots", IEEE Trans. Robotics and Automation 12(6), 1996, section V. Their two error
types: *type A* adds the same extra rotation alpha to every 90-degree turn in both directions
(the wheelbase error E_b), *type B* curves every straight leg by the same angle beta whatever
the direction (unequal diameters, E_d). To first order in alpha and beta, the end errors
(where the robot stopped minus where the odometry stopped) of a square of side L are, in our
frame (start at the origin heading +x, y to the left; derived by summing each error's small
rotation about its corner, as the paper's section V does):

    ccw:  x = 2 L (alpha + beta),   y = -2 L (alpha + beta)
    cw:   x = 2 L (alpha - beta),   y =  2 L (alpha - beta)

so, with the runs' centres of gravity (the mean end error of each direction), the paper's
(10a), (10b), (11a), (11b) in this frame (the paper's -4 L becomes +-4 L: its x axis and its
sign of the error are the other way round):

    alpha = (x_cw + x_ccw) / (4 L) = (y_cw - y_ccw) / (4 L)
    beta  = (x_ccw - x_cw) / (4 L) = -(y_cw + y_ccw) / (4 L)

Each angle is the mean of its two expressions (the paper gives both; the mean halves the
variance of the tape's noise). Then the paper's (12)-(17), b the full wheelbase (2 x our
half-track):

    R = (L / 2) / sin(beta / 2)                 the radius of the curved leg   (12)
    E_d = (R + b / 2) / (R - b / 2)             right / left diameter factor  (13)
    E_b = (pi / 2) / (pi / 2 + alpha)           b_actual = E_b b_odometry     (16)

(the paper's (16) is 90 / (90 - alpha), its alpha of the opposite sign). One deviation: (13)
takes the *corrected* wheelbase E_b b, not the nominal one (the paper uses the nominal: with b 1
% off that misplaces 1 % of the ratio's correction, 0.005 % on a 0.5 % ratio error). The mean
radius is kept (``sbtwr calibrate distance``). The paper's corrections are first order in the
errors; ``umbmark.fit_runs`` is the exact least-squares fit on the closed-form square.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..robot.odometry import Odometry
from .square import Run


def centres(runs: list[Run]) -> tuple[np.ndarray, np.ndarray]:
    """The centres of gravity (x, y) [m] of the cw and the ccw runs' end errors (each end
    relative to the odometry's: the paper's error, first order)."""
    cw = np.mean([e - o for d, e, o in runs if d < 0], axis=0)
    ccw = np.mean([e - o for d, e, o in runs if d > 0], axis=0)
    return cw, ccw


def angles(side: float, runs: list[Run]) -> tuple[float, float]:
    """(alpha, beta) [rad]: the type A error of each turn and the type B curvature of each leg
    (module docstring; the means of (10a)/(10b) and of (11a)/(11b) in our frame)."""
    cw, ccw = centres(runs)
    alpha = ((cw[0] + ccw[0]) + (cw[1] - ccw[1])) / (8 * side)
    beta = ((ccw[0] - cw[0]) - (cw[1] + ccw[1])) / (8 * side)
    return float(alpha), float(beta)


def fit_runs(side: float, runs: list[Run], odo: Odometry
             ) -> dict[str, Any]:
    """Borenstein and Feng's correction of ``odo`` from the runs (module docstring): the
    calibrated Odometry, E_d, E_b, alpha and beta, and the spread of each centre of gravity."""
    alpha, beta = angles(side, runs)
    e_b = (np.pi / 2) / (np.pi / 2 + alpha)  # (16), our sign of alpha
    c = odo.half_track * e_b
    if beta == 0:
        e_d = 1.0
    else:
        radius = (side / 2) / np.sin(beta / 2)  # (12)
        e_d = (radius + c) / (radius - c)  # (13), the corrected wheelbase (docstring)
    r0 = (odo.radius_right + odo.radius_left) / 2
    ratio = odo.radius_right / odo.radius_left * e_d
    cal = Odometry(2 * r0 * ratio / (1 + ratio), 2 * r0 / (1 + ratio), float(c))
    cw, ccw = centres(runs)
    return {"odometry": cal, "ratio": ratio, "E_d": float(e_d), "E_b": float(e_b),
            "alpha": alpha, "beta": beta, "centre_cw": cw.tolist(), "centre_ccw": ccw.tolist(),
            "runs": len(runs)}

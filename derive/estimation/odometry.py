"""Odometry that stays exact in float (issue #20 item 5), shared by the estimators.

With rolling, heading and path length are functions of the wheel angles (``derive.model.
sensor_models``): each step adds the increments of the estimated wheel angles relative to the
body (dw_r, dw_l) and of alpha,

    dtheta = R (dw_r - dw_l) / (2 b),   ds = R ((dw_r + dw_l) / 2 + d_alpha)   ([odometry]: step),
    x += ds cos(theta_mid), y += ds sin(theta_mid), theta_mid = theta + dtheta / 2   (derived)

Summed naively in float, x, y and theta lose resolution without bound (at theta ~ 3,000 rad a
heading change is 31 % wrong; at 5 km the position error is 0.18 m per metre). Here each of
them is an origin that holds whole units, a local part and the local part's rounding error:

* x = x_o + (x_l + x_c), x_o a whole number of metres; y alike;
* theta = turns 2 pi + (theta_l + theta_c), turns a whole number, theta_l within about
  (-pi, pi] (the heading is wrapped; cos and sin take the wrapped angle).

A step re-bases first, k = floor(local / period + 1/2) (0 almost always): origin += k and
local -= k period_hi, exact (Sterbenz: the local part is then within a factor two of the period
part). For the heading the period 2 pi is split as period_hi = 201/32 (exact in float and
double) plus period_lo = 2 pi - 201/32, which goes into the compensation. Then the increment
d is added by Fast2Sum: y = c + d, t = l + y, c = y - (t - l), l = t, so the rounding error of
each addition is carried instead of lost. Whole numbers stay exact in float up to 2^24
(16,777 km, 2.7 million turns). The absolute pose (the estimate's x, y, theta, which the
controllers take) is formed from the parts at the end of the step and never fed back.

CasADi's SX simplifies y - ((l + y) - l) to 0, so in the CasADi functions (double) the
compensation stays 0 and the sums are plain double sums; the C (no -ffast-math: refused) keeps
it.
"""

from __future__ import annotations

import math

import sympy as sp

from ..codegen.cse import Opaque
from ..model import symbols as s
from .robust import Steps

#: The parts of the pose in the estimator's state, in this order.
NAMES = ("x_o", "y_o", "turns", "x_l", "y_l", "theta_l", "x_c", "y_c", "theta_c")
SYMBOLS: tuple[sp.Symbol, ...] = tuple(sp.Symbol(n, real=True) for n in NAMES)

TWO_PI_HI = sp.Rational(201, 32)  # 6.28125: eight significant bits, exact in float
TWO_PI_LO = sp.Float(2 * math.pi - 201 / 32, 17)  # 2 pi - 6.28125 = 1.9353071795864769e-3
TWO_PI = sp.Float(2 * math.pi, 17)


def _add(st: Steps, tag: str, origin: sp.Expr, local: sp.Expr, comp: sp.Expr, d: sp.Expr,
         period_hi: sp.Expr, period_lo: sp.Expr, period: sp.Expr
         ) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """(origin, local, compensation) after re-basing and adding d (module docstring)."""
    k = st.add(f"odo_{tag}_k", sp.floor(local / period + sp.Rational(1, 2)))  # re-base
    a = st.add(f"odo_{tag}_a", local - k * period_hi)
    y = st.add(f"odo_{tag}_y", (comp - k * period_lo) + d)
    t = st.add(f"odo_{tag}_t", Opaque(a + y))
    # the rounding error of a + y (Fast2Sum); opaque, or SymPy's flat sums would evaluate it
    # as (a + y) - t, which is 0
    c = st.add(f"odo_{tag}_c", y - Opaque(t - a))
    return st.add(f"odo_{tag}_o", origin + k), t, c


def encoder_rates(rates: sp.Matrix) -> list[sp.Expr]:
    """The wheels' rates relative to the body ``rates`` (right, left; in p's R and b) with the
    odometry's geometry: each wheel's radius and the half-track as [odometry]'s differences
    from p's (0: p's). Every model of the filter that reads the wheels uses these, so that with
    unequal wheels p's one R and b do not read a yaw rate the gyro does not see."""
    odo = {g.name: g.symbol for g in s.ODOMETRY_SETTINGS}
    b_odo = s.b + odo["d_half_track"]
    return [w.subs({s.R: s.R + odo[f"d_radius_{side}"], s.b: b_odo}, simultaneous=True)
            for w, side in zip(rates, ("right", "left"), strict=True)]


def step(st: Steps, dw_r: sp.Expr, dw_l: sp.Expr, d_alpha: sp.Expr
         ) -> tuple[list[sp.Expr], list[sp.Expr]]:
    """(the absolute [x, y, theta], the parts ``NAMES``) after a step from the increments
    of the wheel angles relative to the body and of alpha (module docstring)."""
    x_o, y_o, turns, x_l, y_l, th_l, x_c, y_c, th_c = SYMBOLS
    # The geometry of [odometry] as differences from p's R and b (0: p's, bit for bit):
    # theta += (R_r dphi_r - R_l dphi_l) / (2 b'), ds = (R_r dphi_r + R_l dphi_l) / 2, with
    # dphi = dw + d_alpha (the encoders read phi - alpha), R_r = R + d_radius_right,
    # R_l = R + d_radius_left, b' = b + d_half_track; written as p's R times the increments plus
    # the differences times theirs, so that with the differences 0 the second terms vanish.
    odo = {g.name: g.symbol for g in s.ODOMETRY_SETTINGS}
    dr_r, dr_l = odo["d_radius_right"], odo["d_radius_left"]
    half_track = s.b + odo["d_half_track"]
    dphi_r, dphi_l = dw_r + d_alpha, dw_l + d_alpha
    dth = st.add("odo_dtheta", s.R * (dw_r - dw_l) / (2 * half_track)
                 + (dr_r * dphi_r - dr_l * dphi_l) / (2 * half_track))
    ds = st.add("odo_ds", s.R * ((dw_r + dw_l) / 2 + d_alpha)
                + (dr_r * dphi_r + dr_l * dphi_l) / 2)
    th_mid = st.add("odo_theta_mid", th_l + (th_c + dth / 2))
    one, zero = sp.Integer(1), sp.Integer(0)
    xo, xl, xc = _add(st, "x", x_o, x_l, x_c, ds * sp.cos(th_mid), one, zero, one)
    yo, yl, yc = _add(st, "y", y_o, y_l, y_c, ds * sp.sin(th_mid), one, zero, one)
    to, tl, tc = _add(st, "theta", turns, th_l, th_c, dth, TWO_PI_HI, TWO_PI_LO, TWO_PI)
    return absolute(xo, yo, to, xl, yl, tl, xc, yc, tc), [xo, yo, to, xl, yl, tl, xc, yc, tc]


def absolute(x_o: sp.Expr, y_o: sp.Expr, turns: sp.Expr, x_l: sp.Expr, y_l: sp.Expr,
             th_l: sp.Expr, x_c: sp.Expr, y_c: sp.Expr, th_c: sp.Expr) -> list[sp.Expr]:
    """[x, y, theta] from the parts (the local part and its error summed first: opaque, as
    SymPy would reorder the sums)."""
    return [x_o + Opaque(x_l + x_c), y_o + Opaque(y_l + y_c),
            turns * TWO_PI_HI + Opaque(turns * TWO_PI_LO + Opaque(th_l + th_c))]


def initial(x: sp.Expr, y: sp.Expr, theta: sp.Expr) -> list[sp.Expr]:
    """The parts ``NAMES`` of a pose [x, y, theta]: the nearest whole metres and turns as the
    origins, the rest local, no compensation."""
    x_o = sp.floor(x + sp.Rational(1, 2))
    y_o = sp.floor(y + sp.Rational(1, 2))
    turns = sp.floor(theta / TWO_PI + sp.Rational(1, 2))
    th_l = (theta - turns * TWO_PI_HI) - turns * TWO_PI_LO
    return [x_o, y_o, turns, x - x_o, y - y_o, th_l, sp.Integer(0), sp.Integer(0),
            sp.Integer(0)]

"""Every symbol of the model and the controllers, in one place (paper eq. (1) and Table I).

Conventions (stated once here and in the README):

* World frame N: X, Y horizontal, Z up (right-handed). The robot's position (x, y) is the point
  of the axle midpoint projected on the ground.
* Yaw theta: rotation about +Z, counter-clockwise seen from above; theta = 0 faces +X. The
  heading frame A has a_x forward, a_y to the robot's left (along the axle), a_z up.
* The right wheel is at -b a_y, the left wheel at +b a_y.
* Tilt alpha: rotation of the body about +a_y, so alpha > 0 tilts the body forward (its centre of
  mass ahead of the axle). The body's centre of mass sits at c_z along the body's own z axis.
* Wheel angles phi_r, phi_l: rotation of each wheel about +a_y measured in A (absolute spin), so
  rolling forward is phi_dot > 0 and the rolling constraint gives phi_dot = (v +- b omega) / R.
* Motor torques tau_r, tau_l act on each wheel about +a_y, with the reaction on the body, so
  positive torques drive the robot forward; u = [tau_r, tau_l] as in (2).
* State x = [x, y, theta, alpha, omega_alpha, v, omega] as in (1): omega_alpha = alpha_dot,
  v is the forward speed of the axle midpoint, omega = theta_dot.

Dimensions are carried as exponents of (mass, length, time) for the audit's dimension check.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

Dim = tuple[int, int, int]  # exponents of kg, m, s

DIMLESS: Dim = (0, 0, 0)


@dataclass(frozen=True)
class Param:
    """One physical parameter: its symbol, unit, Table I value and dimension."""

    name: str
    symbol: sp.Symbol
    unit: str
    value: float
    dim: Dim
    description: str


def _p(name: str, latex: str, unit: str, value: float, dim: Dim, description: str) -> Param:
    return Param(name, sp.Symbol(latex, positive=True), unit, value, dim, description)


# Order is the contract of every generated function's p argument (issue #2).
PARAMS: tuple[Param, ...] = (
    _p("Ixx", "I_xx", "kg m^2", 2.1073, (1, 2, 0), "body inertia about its x (forward) axis"),
    _p("Iyy", "I_yy", "kg m^2", 1.8229, (1, 2, 0), "body inertia about its y (axle) axis"),
    _p("Izz", "I_zz", "kg m^2", 0.649, (1, 2, 0), "body inertia about its z (up) axis"),
    _p("R", "R", "m", 0.21, (0, 1, 0), "wheel radius"),
    _p("cz", "c_z", "m", 0.21, (0, 1, 0), "height of the body's centre of mass above the axle"),
    _p("Iwa", "I_wa", "kg m^2", 0.1563, (1, 2, 0), "wheel inertia about its axle"),
    _p("Iwd", "I_wd", "kg m^2", 0.0781, (1, 2, 0), "wheel inertia about a diameter"),
    _p("Mb", "M_b", "kg", 70.0, (1, 0, 0), "mass of the pendulum body"),
    _p("Mw", "M_w", "kg", 4.0, (1, 0, 0), "mass of each wheel"),
    _p("b", "b", "m", 0.2, (0, 1, 0), "half the distance between the wheels"),
    _p("g", "g", "m/s^2", 9.81, (0, 1, -2), "gravitational acceleration"),
)

Ixx, Iyy, Izz, R, cz, Iwa, Iwd, Mb, Mw, b, g = (p.symbol for p in PARAMS)
PARAM_SYMBOLS: tuple[sp.Symbol, ...] = tuple(p.symbol for p in PARAMS)
TABLE_I: dict[sp.Symbol, float] = {p.symbol: p.value for p in PARAMS}

# State (1).
x, y, theta, alpha = sp.symbols("x y theta alpha", real=True)
omega_alpha, v, omega = sp.symbols("omega_alpha v omega", real=True)
STATE: tuple[sp.Symbol, ...] = (x, y, theta, alpha, omega_alpha, v, omega)
STATE_NAMES: tuple[str, ...] = ("x", "y", "theta", "alpha", "omega_alpha", "v", "omega")
STATE_UNITS: tuple[str, ...] = ("m", "m", "rad", "rad", "rad/s", "m/s", "rad/s")

# Inputs of (2) and the decoupled torques of (3)-(6).
tau_r, tau_l = sp.symbols("tau_r tau_l", real=True)
INPUT: tuple[sp.Symbol, ...] = (tau_r, tau_l)
C_theta, C_y = sp.symbols("C_theta C_y", real=True)

# Symbols the printed model uses for its own derivatives: theta_dot and alpha_dot are omega and
# omega_alpha of the state (the print mixes both spellings).
theta_dot, alpha_dot = omega, omega_alpha

# Groupings of the printed model, used as opaque symbols in transcriptions and repairs.
D_alpha, G_alpha, K_alpha, H_bar = sp.symbols("D_alpha G_alpha K_alpha Hbar", real=True)

DIMENSIONS: dict[sp.Symbol, Dim] = {p.symbol: p.dim for p in PARAMS}
DIMENSIONS.update(
    {
        x: (0, 1, 0),
        y: (0, 1, 0),
        theta: DIMLESS,
        alpha: DIMLESS,
        omega_alpha: (0, 0, -1),
        v: (0, 1, -1),
        omega: (0, 0, -1),
        tau_r: (1, 2, -2),
        tau_l: (1, 2, -2),
        C_theta: (1, 2, -2),
        C_y: (1, 2, -2),
        D_alpha: (2, 4, 0),
        G_alpha: (1, 4, 0),
        K_alpha: (0, 1, 0),
        H_bar: (2, 4, 0),
    }
)

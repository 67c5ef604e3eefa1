"""``generated/motors.md``: the motors' derivation as Markdown (rotor energy and its cross term,
the mass matrices, the electrical and friction equations, the layouts and the audit), from the
``MotorModel`` of ``derive.model.actuators``."""

from __future__ import annotations

import sympy as sp

from .actuators import MOTOR_PARAMS, MotorModel, rotor_ke_in_w
from .symbols import J_m, N_g


def motors_markdown(mm: MotorModel, audit: dict[str, object]) -> str:
    """The derivation as Markdown: rotor energy and its cross term, mass matrices, equations."""
    a_dot, w = sp.symbols(r"\dot{\alpha} w", real=True)
    T = rotor_ke_in_w(a_dot, w)
    split = (sp.Rational(1, 2) * N_g**2 * J_m * w**2 + N_g * J_m * a_dot * w
             + sp.Rational(1, 2) * J_m * a_dot**2)
    if sp.expand(T - split) != 0:
        raise RuntimeError("rotor energy split is wrong")
    return "\n".join([*_rotor_lines(T, a_dot, w), *_mass_lines(mm), *STATIC_LINES,
                      *_layout_lines(), *_audit_lines(audit)])


def _rotor_lines(T: sp.Expr, a_dot: sp.Symbol, w: sp.Symbol) -> list[str]:
    return [
        "# DC motors and gearboxes",
        "",
        "Derived in `derive/model/actuators.py` (rotors as bodies of the Lagrangian in "
        "`derive/model/mechanics.py`). Relative wheel rate w = phi_dot - alpha_dot (what an "
        "encoder on "
        "the body measures); the rotor turns N w relative to the body, so its absolute spin "
        "about the axle is alpha_dot + N w (and it turns with the yaw rate about the vertical; "
        "its transverse inertia and mass belong to the body).",
        "",
        "## Rotor kinetic energy (per wheel)",
        "",
        f"$$\nT_m = {sp.latex(T)} = {sp.latex(sp.Rational(1, 2) * N_g**2 * J_m * w**2)}"
        f" + {sp.latex(N_g * J_m * a_dot * w)} + {sp.latex(sp.Rational(1, 2) * J_m * a_dot**2)}"
        "\n$$",
        "",
        "The middle term couples the rotor to the tilt rate. Adding N^2 J_m to the wheel "
        "(1/2 N^2 J_m phi_dot^2) would put the reflected inertia on the absolute wheel rate and "
        "drop the coupling.",
        "",
    ]


def _mass_lines(mm: MotorModel) -> list[str]:
    missed = (mm.delta_mass - mm.naive_delta_mass).applyfunc(sp.factor)
    return [
        "## Mass matrix in nu = [omega_alpha, v, omega]",
        "",
        "Both rotors add (derived: the rotors' Lagrangian reduced on the robot's constraints, "
        "`derive.model.mechanics.derive_rotors`; it equals the Hessian of the rotors' energy, and "
        "`derive_lagrange(rotors)` minus `derive_lagrange()`, tests/test_actuators.py):",
        "",
        f"$$\n\\Delta M = {sp.latex(mm.delta_mass)}\n$$",
        "",
        "N^2 J_m on each wheel would add",
        "",
        f"$$\n\\Delta M_{{naive}} = {sp.latex(mm.naive_delta_mass)}\n$$",
        "",
        "and miss",
        "",
        f"$$\n\\Delta M - \\Delta M_{{naive}} = {sp.latex(missed)}\n$$",
        "",
    ]


STATIC_LINES = [
        "## Electrical and friction equations",
        "",
        "$$\nL \\frac{di}{dt} = V - R_a i - k_e N w, \\quad \\tau_{wheel} = N k_t i - "
        "\\tau_f(w), \\quad \\tau_f(w) = c_v w + c_c \\tanh(w / \\omega_s)\n$$",
        "",
        "The factor N of the torque is found by the Lagrangian (k_t i acts on the rotor, the "
        "reaction on the body). L = 0 is the first-order model (`dynamics_motors_l0`, current "
        "algebraic). The supply clips V to +-voltage_max.",
        "",
        "## Energy balance",
        "",
        "$$\n\\frac{d}{dt}\\left(E_{bodies} + T_m + \\tfrac{1}{2} L (i_r^2 + i_l^2)\\right) = "
        "\\sum (V i - R_a i^2 - \\tau_f(w) w - (k_e - k_t) N w i)\n$$",
        "",
        "## Output stage (`output_stage`)",
        "",
        "From the torque command tau and the measured relative wheel rate w (encoder on the body, "
        "per wheel): i_req = (tau + k_f tau_f(w)) / (N k_t), clipped to +-current_max; "
        "V = R_a i + k_e N w, clipped to +-min(supply, voltage_max); duty = V / supply. It also "
        "returns the current and the wheel torque the motor is expected to give at V (L "
        "neglected: the steady state of the electrical equation).",
        "",
    ]


def _layout_lines() -> list[str]:
    return [
        "## Layouts (`motors.json`)",
        "",
        "m = [" + ", ".join(mp.name for mp in MOTOR_PARAMS) + "]; gear_ratio and "
        "rotor_inertia are entries of p (the model's parameters, so that the controllers' model "
        "has the rotors); the state of "
        "`dynamics_motors` is the state (1) followed by [i_r, i_l]; `dynamics_motors_l0` keeps "
        "the 7 states of (1) and returns the algebraic currents.",
        "",
    ]


def _audit_lines(audit: dict[str, object]) -> list[str]:
    return [
        "## Audit (random points, 30 digits)",
        "",
        "| check | max abs difference | scale |",
        "|---|---|---|",
        f"| J_m = 0: dynamics_motors = form (2) with u = N k_t i - tau_f | "
        f"{audit['torque_input_max_abs']:.1e} | {audit['torque_input_scale']:.3g} |",
        f"| energy balance (W) | {audit['energy_balance_max_abs_W']:.1e} | "
        f"{audit['energy_balance_scale_W']:.3g} |",
        f"| L = 0 model = L > 0 model at the algebraic current | "
        f"{audit['l0_current_max_abs']:.1e} | |",
    ]

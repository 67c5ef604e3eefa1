"""The FBFN step on its active rules: the threshold of a bounded truncation (issue #21).

A rule i of a network (36) with s_i = omega_i d2_i > T is skipped: its membership Phi_i =
exp(-s_i) counts as 0 in the output and its parameters keep their values for the step. The
neglected parts, per step (a = T_s Delta S the network's adaptation signal; the update laws of
``derive.control.fbfn.network_steps``; proof in ``TRUNCATION_DERIVATION``):

* output: |sum over skipped W_i Phi_i| < exp(-T) sum_i |W_i| <= exp(-T) n W_max;
* dW_i: below exp(-T) times the largest update W_i can get at that step (Phi_i = 1);
* dc_ij: below sqrt(2 T) exp(1/2 - T) times the largest (omega_i d2_i = 1/2);
* domega_i: below T exp(1 - T) times the largest (omega_i d2_i = 1), for T >= 1.

T = max(T_rel, log(n W_max / ABSOLUTE)): T_rel keeps the three relative bounds within
RELATIVE (``relative_threshold``, a number), the logarithm keeps each network's neglected
output within ABSOLUTE N m whatever the weights (|W_i| <= W_max by the projection). It depends
on the gain W_max alone, so the C computes it once, at init and set_params (``pre``); the
learning rates cancel out of every relative bound.
"""

from __future__ import annotations

import math

import sympy as sp

from ..model import symbols as s

#: The stated bounds: every neglected update at most this fraction of its largest one ...
RELATIVE = 1e-3
#: ... and each network's neglected output at most this (N m).
ABSOLUTE = 1e-6


def relative_bounds(t: float) -> tuple[float, float, float]:
    """The neglected fractions of the W, c and omega updates at threshold t >= 1 (derived
    above): exp(-t), sqrt(2 t) exp(1/2 - t), t exp(1 - t)."""
    return math.exp(-t), math.sqrt(2.0 * t) * math.exp(0.5 - t), t * math.exp(1.0 - t)


def relative_threshold(relative: float = RELATIVE) -> float:
    """The least t >= 1 with every ``relative_bounds(t)`` <= ``relative`` (each decreases for
    t >= 1; bisection to the double's resolution, rounded up to 1e-9)."""
    lo, hi = 1.0, 200.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if max(relative_bounds(mid)) <= relative else (mid, hi)
    return math.ceil(hi * 1e9) / 1e9


def threshold(n_rules: int) -> sp.Expr:
    """T of one network with ``n_rules`` rules, in the gain W_max (module docstring)."""
    return sp.Max(sp.Float(repr(relative_threshold())),
                  sp.log(sp.Integer(n_rules) * s.W_max / sp.Rational(repr(ABSOLUTE))))


TRUNCATION_DERIVATION = """\
Skip rule i when s_i = omega_i d2_i > T (T >= 1), d2_i = |z - c_i|^2 in scaled inputs. Then
Phi_i = exp(-s_i) < exp(-T), and with a = T_s Delta S (the same for every rule of a network):
output: |sum over skipped W_i Phi_i| < exp(-T) sum_i |W_i| <= exp(-T) n W_max (projection).
dW_i = lambda_W a Phi_i: below exp(-T) lambda_W |a|, the update at Phi_i = 1.
dc_ij = lambda_C a W_i 2 omega_i (z_j - c_ij) Phi_i with |z_j - c_ij| <= sqrt(d2_i):
|dc_ij| <= lambda_C |a W_i| 2 sqrt(omega_i) sqrt(s_i) exp(-s_i); sqrt(s) exp(-s) peaks at
s = 1/2 and decreases beyond, so the skipped part is below sqrt(2 T) exp(1/2 - T) of the
largest update. domega_i = -lambda_omega a W_i d2_i Phi_i: |domega_i| <= lambda_omega |a W_i|
(s_i / omega_i) exp(-s_i); s exp(-s) peaks at s = 1: below T exp(1 - T) of the largest.
The learning rates and a cancel out of the relative bounds. T = max(T_rel, log(n W_max /
ABSOLUTE)) keeps all four within the stated bounds; the skipped rules are those whose centre
lies farther than sqrt(T / omega_i) from z, so at most the rules within sqrt(T / width_min)
stay active (the worst case; the widths' box), and a rule skipped keeps its parameters.
"""


def payload(n_rules: int) -> dict[str, object]:
    """The threshold for generated/controllers.json (an adaptive controller's entry)."""
    t_rel = relative_threshold()
    defaults = {gn.symbol: gn.default for gn in s.FBFN_GAINS}
    t_def = float(threshold(n_rules).xreplace({s.W_max: defaults[s.W_max]}))
    return {
        "rule": "skip rule i when omega_i * d2_i > T (its Phi_i counted as 0, its parameters "
                "kept for the step)",
        "threshold": str(threshold(n_rules)),
        "relative": RELATIVE,
        "absolute": ABSOLUTE,
        "T_relative": t_rel,
        "T_default_gains": t_def,
        "neglected_at_T_default": dict(zip(("W", "c", "omega"), relative_bounds(t_def),
                                           strict=True)),
        "derivation": TRUNCATION_DERIVATION,
        "source": "derive/control/truncation.py",
    }

"""Shared set-up of the "research script" baselines: the SymPy model and controller, lambdified.

This is what a researcher would write instead of using ``runtime``: derive the model in SymPy
(``derive.model.mechanics.derive_lagrange`` + ``derive.model.build_model``, form (2): the expanded
``model.f`` and ``model.g``), build the sliding-mode controller ``Program``
(``derive.control.laws.controller_program``) and inline it (``Program.inlined()``), then
``sympy.lambdify`` all three with the numpy backend (default options, no CSE). Done once per
process (``research()`` is cached); its cost is reported as ``setup_s``, never timed in a loop.

The closed loop simulated is the one of ``bench.closed_loop.circle_20s``: scenario "circle"
shortened to 20 s, Table I plant = controller model, default gains, controller sampled every
1 ms and held, torques clipped at 50 N m per wheel (``SimConfig().torque_limit``) as
``runtime.simulate`` does, RK4 plant steps of 1 ms.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from sbtwr.sim.loop import SimConfig

from .closed_loop import circle_20s

DT = SimConfig().dt  # control period and RK4 step [s]
TORQUE_LIMIT = SimConfig().torque_limit  # per wheel [N m]


@dataclass(frozen=True)
class Research:
    """The lambdified model and controller, and what producing them cost."""

    f: Callable[..., np.ndarray]  # f(x[7], p[11]) -> (7, 1)
    g: Callable[..., np.ndarray]  # g(x[7], p[11]) -> (7, 2)
    ctrl: Callable[..., np.ndarray]  # ctrl(x[7], ref[7], p[11], gains[17]) -> (2, 1)
    derive_s: float  # SymPy derivation of the model and the controller, inlining
    lambdify_s: float  # sympy.lambdify of f, g and the controller's u

    @property
    def setup_s(self) -> float:
        return self.derive_s + self.lambdify_s

    def dynamics(self, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        """x_dot = f(x) + g(x) u, form (2)."""
        return self.f(x, p)[:, 0] + self.g(x, p) @ u

    def control(self, x: np.ndarray, ref: np.ndarray, p: np.ndarray,
                gains: np.ndarray) -> np.ndarray:
        """The controller's torques, clipped at the actuator limit as runtime.simulate does."""
        return np.clip(self.ctrl(x, ref, p, gains)[:, 0], -TORQUE_LIMIT, TORQUE_LIMIT)

    def rk4(self, x: np.ndarray, u: np.ndarray, p: np.ndarray, h: float = DT) -> np.ndarray:
        """One classical RK4 step of the plant with u held."""
        k1 = self.dynamics(x, u, p)
        k2 = self.dynamics(x + h / 2 * k1, u, p)
        k3 = self.dynamics(x + h / 2 * k2, u, p)
        k4 = self.dynamics(x + h * k3, u, p)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@functools.cache
def research() -> Research:
    """Derive (SymPy) and lambdify once per process."""
    t0 = time.perf_counter()
    from sbtwr.derive.model.forms import build_model
    from sbtwr.derive.model.mechanics import derive_lagrange

    return research_of(build_model(derive_lagrange()), t0)


def research_of(model: object, t0: float | None = None) -> Research:
    """``research()`` from a model derived already (``build_model(derive_lagrange())``, e.g.
    the tests' session model): the controller derived, inlined and all lambdified; ``t0``
    [perf_counter s] is when the derivation began (None: now)."""
    t0 = time.perf_counter() if t0 is None else t0
    import sympy as sp
    from sbtwr.derive.control.kinematic import derive_kinematic
    from sbtwr.derive.control.laws import controller_program
    from sbtwr.derive.control.sliding import derive_sliding
    from sbtwr.derive.model import symbols as s

    prog = controller_program(model, derive_kinematic(), derive_sliding(model))
    u_expr, _diag = prog.inlined()
    t1 = time.perf_counter()
    f = sp.lambdify((s.STATE, s.PARAM_SYMBOLS), model.f, "numpy")
    g = sp.lambdify((s.STATE, s.PARAM_SYMBOLS), model.g, "numpy")
    ctrl = sp.lambdify((s.STATE, s.REF, s.PARAM_SYMBOLS, s.GAIN_SYMBOLS), u_expr, "numpy")
    t2 = time.perf_counter()
    from sbtwr.control import controllers

    names = tuple(gn.name for gn in s.GAINS)
    if controllers.load("smc").gain_names != names:
        raise RuntimeError("generated/controllers.json's gains differ from derive.symbols.GAINS "
                           "(run make derive)")
    return Research(f, g, ctrl, derive_s=t1 - t0, lambdify_s=t2 - t1)


@dataclass(frozen=True)
class Problem:
    """The 20 s circle closed loop of ``bench.closed_loop.circle_20s``, as plain arrays."""

    scenario: object  # runtime.scenarios.Scenario (for reference.sample(t))
    x0: np.ndarray  # (7,)
    ref: np.ndarray  # (n+1, 7) reference at t_k = k DT
    p: np.ndarray  # (11,) Table I, plant = controller model
    gains: np.ndarray  # (17,) default gains
    t: np.ndarray  # (n+1,) t_k [s]

    @property
    def steps(self) -> int:
        return self.ref.shape[0] - 1

    @property
    def duration(self) -> float:
        return self.steps * DT

    def shortened(self, steps: int) -> Problem:
        """The first ``steps`` control periods (same start, same reference samples)."""
        return Problem(self.scenario, self.x0, self.ref[:steps + 1], self.p, self.gains,
                       self.t[:steps + 1])


@functools.cache
def problem() -> Problem:
    sc, _ctl, p, ref, gains = circle_20s()
    if sc.sim != SimConfig() or sc.plant_events or sc.friction:
        raise RuntimeError(f"circle scenario no longer matches SimConfig(): {sc.sim}")
    return Problem(sc, np.asarray(sc.x0, dtype=float), np.asarray(ref), np.asarray(p),
                   np.asarray(gains), sc.times())


def ours(pr: Problem | None = None) -> np.ndarray:
    """Our compiled closed loop on the same problem: the (n+1, 7) states to compare against."""
    from sbtwr.control import controllers
    from sbtwr.sim.loop import ClosedLoop

    pr = pr or problem()
    res = ClosedLoop(controllers.load("smc"), SimConfig()).run(
        pr.x0, pr.ref, pr.p, pr.p, pr.gains)
    if res.fell:
        raise RuntimeError(res.message)
    return res.x


def max_abs_diff(x: np.ndarray, x_ours: np.ndarray) -> float:
    """max |x - x_ours| over all samples and states (inf if the shapes differ)."""
    if x.shape != x_ours.shape:
        return float("inf")
    return float(np.max(np.abs(x - x_ours)))

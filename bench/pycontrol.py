"""python-control: the 20 s circle closed loop as interconnected discrete-time ``nlsys``.

python-control cannot connect a continuous plant to a 1 ms discrete controller, so, as its users
do, the plant is discretised: a discrete-time ``nlsys`` (dt = 1 ms) whose update is one RK4 step
of the lambdified model (``bench.research_setup``) with the torques held, output its state. The
controller is a static discrete-time ``nlsys`` (the lambdified controller, torques clipped at
50 N m). ``control.interconnect`` joins them by signal name, the reference samples are the
external input, and ``control.input_output_response`` simulates 20000 periods. Same algorithm
as ours, so the states must agree to round-off.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from sbtwr.derive.model import symbols as s

from .research_setup import DT, Problem, Research, problem, research
from .timing import measure

TORQUE_NAMES = ["tau_r", "tau_l"]
STATE_NAMES = list(s.STATE_NAMES)
REF_NAMES = [f"ref_{n}" for n in s.REF_NAMES]

if TYPE_CHECKING:
    import control as ct


def closed_loop(R: Research, pr: Problem) -> ct.InterconnectedSystem:
    """Plant (RK4 step, dt = 1 ms) and controller (static) interconnected by signal name."""
    import control as ct  # here: it imports pyplot and scipy.signal (~1 s)


    def plant_update(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return R.rk4(x, u, params["p"], DT)

    def plant_output(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return x

    def ctrl_output(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        return R.control(u[:7], u[7:], params["p"], params["gains"])

    plant = ct.nlsys(plant_update, plant_output, name="plant", inputs=TORQUE_NAMES,
                     outputs=STATE_NAMES, states=STATE_NAMES, dt=DT, params={"p": pr.p})
    ctrl = ct.nlsys(None, ctrl_output, name="ctrl", inputs=STATE_NAMES + REF_NAMES,
                    outputs=TORQUE_NAMES, dt=DT, params={"p": pr.p, "gains": pr.gains})
    return ct.interconnect([plant, ctrl], inputs=REF_NAMES, outputs=STATE_NAMES,
                           name="closed_loop")


def simulate(sys: ct.InterconnectedSystem, pr: Problem) -> np.ndarray:
    """input_output_response over the reference samples; the (n+1, 7) states at t_k."""
    import control as ct  # here: it imports pyplot and scipy.signal (~1 s)

    resp = ct.input_output_response(sys, pr.t, pr.ref.T, pr.x0)
    return np.asarray(resp.states).T


def run(repeats: int = 5) -> list[dict[str, Any]]:
    import time

    import control as ct  # here: it imports pyplot and scipy.signal (~1 s)

    R, pr = research(), problem()
    t0 = time.perf_counter()
    sys = closed_loop(R, pr)
    build_s = time.perf_counter() - t0
    last: dict[str, np.ndarray] = {}

    def go() -> None:
        last["x"] = simulate(sys, pr)

    t = measure(go, repeats=repeats)
    return [{
        "name": f"python-control {ct.__version__}: RK4-step nlsys plant + static nlsys "
                "controller, dt = 1 ms",
        "command": "control.input_output_response(control.interconnect([plant, ctrl], "
                   "inputs=ref, outputs=x), np.arange(20001)*1e-3, ref.T, x0) with "
                   "plant = control.nlsys(rk4 step of lambdify'd f + g u, dt=1e-3), "
                   "ctrl = control.nlsys(None, clip(lambdify'd u), dt=1e-3) "
                   "(bench.pycontrol)",
        "wall_s": t.median, "spread": t.spread, "sim_s": pr.duration, "x": last["x"],
        "setup_s": R.setup_s + build_s,
        "setup": f"derive {R.derive_s:.1f} s + lambdify {R.lambdify_s:.2f} s "
                 f"(bench.research_setup.research) + nlsys/interconnect {build_s:.3f} s",
        "note": "about 6 controller and 4 RHS evaluations per step: the interconnection's "
                "static signals are solved by iterating every subsystem's output (3 passes), "
                "for the update and again for the output",
    }]

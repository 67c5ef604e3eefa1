"""The derived model linearised at an operating point, as a python-control ``StateSpace``.

At the upright (alpha = 0, omega_alpha = 0) with constant forward speed v and yaw rate omega the
derived model (2) is in a relative equilibrium with zero wheel torques: x, y and theta move
(x_dot = v cos theta, y_dot = v sin theta, theta_dot = omega), every other rate is zero
(``operating_point`` checks it). Around it

    d(x - x0)/dt = A (x - x0) + B (u - u0),   A = d xdot/dx,  B = d xdot/du at (x0, u0),

with A and B from the generated ``jacobians`` function: differentiated symbolically from the
derived model in ``derive/model/linear.py`` (not finite differences; the tests compare it with
CasADi's automatic differentiation of ``dynamics``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import artifacts, layout
from ..core.errors import InputError, describe
from ..robot import params

if TYPE_CHECKING:
    import control

#: Largest rate of the balanced states (alpha, omega_alpha, v, omega) accepted at an operating
#: point [SI units per second].
EQUILIBRIUM_TOL = 1e-9


def parameter_vector(p: Any = None) -> np.ndarray:
    """p (n_params,) from None (Table I), a ParameterSet, a mapping name -> value, a
    parameter file or "table1", or a vector in ``parameters.json`` order."""
    if p is None or isinstance(p, str | Mapping) or hasattr(p, "__fspath__"):
        return params.load(p).vector()
    if isinstance(p, params.ParameterSet):
        return p.vector()
    vec = np.asarray(p, dtype=float).ravel()
    n = len(layout.parameters())
    if vec.shape != (n,) or not np.all(np.isfinite(vec)):
        raise InputError(describe(None, "params", list(np.ravel(p)), f"must be {n} finite "
                                  f"numbers in the order {', '.join(layout.parameters().names)}"))
    return vec


def operating_point(v: float = 0.0, omega: float = 0.0, p: Any = None, heading: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(x0 (n_state,), u0 (n_input,)): upright at the origin, facing ``heading`` [rad], driving
    at ``v`` [m/s] and turning at ``omega`` [rad/s], with the torques that hold it there (zero:
    the derived model has no drag). InputError if it is not an equilibrium of the balanced
    states for these parameters."""
    for name, value in (("v", v), ("omega", omega), ("heading", heading)):
        if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(
                value):
            raise InputError(describe(None, name, value, "must be a finite number"))
    s = layout.state()
    x0 = np.zeros(len(s))
    x0[s.index("theta")], x0[s.index("v")], x0[s.index("omega")] = heading, v, omega
    u0 = np.zeros(len(layout.inputs()))
    xdot = np.asarray(artifacts.function("dynamics")(x0, u0, parameter_vector(p))).ravel()
    balanced = [s.index(n) for n in ("alpha", "omega_alpha", "v", "omega")]
    if np.max(np.abs(xdot[balanced])) > EQUILIBRIUM_TOL:
        raise InputError(describe(None, "operating point", {"v": v, "omega": omega},
                                  f"is not an equilibrium of the model (rates "
                                  f"{xdot[balanced].tolist()})"))
    return x0, u0


def jacobians(x: Sequence[float], u: Sequence[float], p: Any = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """(A (n_state, n_state), B (n_state, n_input)) of the derived model at (x, u) (the
    generated ``jacobians`` function)."""
    A, B = artifacts.function("jacobians")(np.asarray(x, dtype=float),
                                           np.asarray(u, dtype=float), parameter_vector(p))
    return np.asarray(A, dtype=float), np.asarray(B, dtype=float)


def linear_matrices(v: float = 0.0, omega: float = 0.0, params: Any = None, *,
                    heading: float = 0.0, states: Sequence[str] | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """(A (k, k), B (k, n_input), x0 (n_state,), u0 (n_input,), kept state names (k,)): the
    matrices of ``linearize`` without python-control (whose import costs a second of start-up;
    the LQR design needs only these). Arguments as ``linearize``."""
    x0, u0 = operating_point(v, omega, params, heading)
    A, B = jacobians(x0, u0, params)
    names = list(layout.state().names)
    keep = list(range(len(names)))
    if states is not None:
        unknown = [n for n in states if n not in names]
        if unknown or not states:
            raise InputError(describe(None, "states", list(states), "must be state names: "
                                      + ", ".join(names)))
        keep = [names.index(n) for n in states]
    A, B = A[np.ix_(keep, keep)], B[keep]
    return A, B, x0, u0, [names[k] for k in keep]


def linearize(v: float = 0.0, omega: float = 0.0, params: Any = None, *,
              heading: float = 0.0, states: Sequence[str] | None = None) -> control.StateSpace:
    """The derived model linearised at the upright, driving at ``v`` and turning at ``omega``.

    Parameters
    ----------
    v : float
        Forward speed of the operating point [m/s].
    omega : float
        Yaw rate of the operating point [rad/s].
    params : optional
        The robot: None (Table I), a ParameterSet, a mapping, a parameter file or a vector.
    heading : float
        Heading theta of the operating point [rad].
    states : sequence of str, optional
        Keep only these states (e.g. ``["alpha", "omega_alpha", "v", "omega"]``, the balance
        and speed/yaw subsystem): rows and columns of A, rows of B; default all.

    Returns
    -------
    control.StateSpace
        dx/dt = A dx + B du, y = dx: states, inputs (``tau_r``, ``tau_l`` [N m]) and outputs
        named as in ``generated/parameters.json``; A (k, k), B (k, 2), C = I (k, k), D = 0.
        ``sys.x0`` and ``sys.u0`` hold the operating point (full state and inputs).
    """
    import control

    A, B, x0, u0, kept = linear_matrices(v, omega, params, heading=heading, states=states)
    sys_ = control.ss(A, B, np.eye(len(kept)), np.zeros((len(kept), B.shape[1])),
                      states=kept, inputs=list(layout.inputs().names), outputs=kept,
                      name="sbtwr_upright")
    sys_.x0, sys_.u0 = x0, u0
    return sys_

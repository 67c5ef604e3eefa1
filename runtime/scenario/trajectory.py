"""The reference trajectory type every shape returns (``Reference``) and the error of a bad
``[reference]`` table; the shapes themselves are in ``references`` (curves, callables) and
``waypoints`` (splines through points, turns in place)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InputError


class ReferenceSpecError(InputError):
    """A reference specification is invalid (names the bad field)."""


@dataclass(frozen=True)
class Reference:
    """A reference trajectory: ``sample(t)`` gives rows of the controllers' ``ref`` layout.

    ``end_time`` is the time from which it holds still (None: it never stops);
    ``allow_infeasible`` lets runs skip the feasibility check (``sbtwr.scenario.feasibility``)."""

    shape: str
    spec: tuple[tuple[str, object], ...]
    allow_infeasible: bool = field(default=False, kw_only=True)

    def sample(self, t: np.ndarray | float) -> np.ndarray:
        """ref rows for times t [s]: shape (len(t), 7), or (7,) for a scalar t."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        out = self._rows(tt)
        return out[0] if np.ndim(t) == 0 else out

    def _rows(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    @property
    def end_time(self) -> float | None:
        return None

    def locate(self, row: np.ndarray) -> str:
        """Where a reference row is, for messages."""
        return f"(x_r, y_r) = ({row[0]:.3f}, {row[1]:.3f}) m"

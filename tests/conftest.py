"""Shared fixtures: the derived model (once per session) and the generated functions."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="session")
def mech():
    from sbtwr.derive.mechanics import derive_lagrange

    return derive_lagrange()


@pytest.fixture(scope="session")
def model(mech):
    from sbtwr.derive.model import build_model

    return build_model(mech)


@pytest.fixture(scope="session")
def p_table1() -> np.ndarray:
    from sbtwr.params import table_i

    return table_i().vector()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    """n random states (n x 7) over a generous range of the operating envelope."""
    lo = np.array([-5, -5, -np.pi, -1.2, -3.0, -3.0, -2.0])
    hi = -lo
    return rng.uniform(lo, hi, size=(n, 7))


def random_params(rng: np.random.Generator, n: int, p0: np.ndarray) -> np.ndarray:
    """n parameter vectors within +-40 % of p0 (n x n_params)."""
    return p0 * rng.uniform(0.6, 1.4, size=(n, p0.size))


class ProgramEvaluator:
    """Evaluates a ``Program`` with SymPy step by step (each assignment lambdified once), the
    reference the generated functions are compared with; inlining would blow the tree up."""

    def __init__(self, program) -> None:
        import sympy as sp

        self.program = program
        self.steps = []
        for sym, expr in program.steps:
            free = sorted(expr.free_symbols, key=sp.default_sort_key)
            self.steps.append((sym, free, sp.lambdify(free, expr, "math")))
        self.outs = []
        for out in program.outs:
            free = sorted(out.exprs.free_symbols, key=sp.default_sort_key)
            self.outs.append((free, sp.lambdify(free, list(out.exprs), "math"), out.exprs.shape))

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        env = {}
        for arg, val in zip(self.program.args, args, strict=True):
            env.update(zip(arg.symbols, (float(v) for v in np.ravel(val)), strict=True))
        for sym, free, fn in self.steps:
            env[sym] = fn(*(env[f] for f in free))
        return [np.array(fn(*(env[f] for f in free)), dtype=float).reshape(shape, order="F")
                for free, fn, shape in self.outs]

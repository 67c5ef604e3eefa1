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
    from derive.mechanics import derive_lagrange

    return derive_lagrange()


@pytest.fixture(scope="session")
def model(mech):
    from derive.model import build_model

    return build_model(mech)


@pytest.fixture(scope="session")
def p_table1() -> np.ndarray:
    from runtime.params import table_i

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
    """n parameter vectors within +-40 % of p0 (n x 11)."""
    return p0 * rng.uniform(0.6, 1.4, size=(n, p0.size))

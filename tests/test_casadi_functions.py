"""(f) Each generated CasADi function equals its SymPy expression at 1000 random states."""

from __future__ import annotations

import numpy as np
import sympy as sp
from conftest import random_params, random_states
from sbtwr.core import artifacts, layout
from sbtwr.derive.functions import model_programs, model_reference

N = 1000


def test_every_model_function_matches_sympy(model, rng, p_table1):
    xs = random_states(rng, N)
    ps = random_params(rng, N, p_table1)
    us = rng.uniform(-40, 40, size=(N, 2))
    references = model_reference(model)
    for prog in model_programs(model):
        fn = artifacts.function(prog.name)
        assert fn.name_in() == [a.name for a in prog.args]
        # The reference is the expanded form (2), not the program's own compact expressions.
        symbolic = [sp.lambdify([a.symbols for a in prog.args], o, "numpy")
                    for o in references[prog.name]]
        for x, p, u in zip(xs, ps, us, strict=True):
            vals = {"x": x, "u": u, "p": p}
            args = [vals[a.name] for a in prog.args]
            got = fn(*args)
            got = got if isinstance(got, tuple) else (got,)
            for out, ref in zip(got, symbolic, strict=True):
                want = np.asarray(ref(*args), dtype=float)
                np.testing.assert_allclose(np.asarray(out).reshape(want.shape), want,
                                           rtol=1e-12, atol=1e-12, err_msg=prog.name)


def test_function_layouts(p_table1):
    assert artifacts.function("dynamics").size_in(0) == (7, 1)
    assert artifacts.function("dynamics").size_in(1) == (2, 1)
    assert artifacts.function("dynamics").size_in(2) == (len(layout.parameters()), 1)
    assert artifacts.function("g").size_out(0) == (7, 2)
    dec = artifacts.function("decoupled")
    assert dec.size_out(0) == (3, 1) and dec.size_out(1) == (3, 2)
    # positive torques drive forward
    xdot = np.asarray(artifacts.function("dynamics")(np.zeros(7), [1.0, 1.0], p_table1)).ravel()
    assert xdot[5] > 0
    # tau_r > tau_l turns left (counter-clockwise)
    xdot = np.asarray(artifacts.function("dynamics")(np.zeros(7), [1.0, -1.0], p_table1)).ravel()
    assert xdot[6] > 0

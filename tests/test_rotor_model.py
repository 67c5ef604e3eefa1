"""The controllers' model has the motors' rotors (issue #11 phase 2): p carries rotor_inertia and
gear_ratio, every generated function that takes p is derived from the model with the rotors,
and at rotor_inertia = 0 each one equals the function derived from the paper's model (no
rotors), whatever the gear ratio."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_states
from sbtwr.control import controllers
from sbtwr.core import artifacts, layout
from sbtwr.derive.codegen import casadi_backend
from sbtwr.derive.control.adaptive import fbfn_program
from sbtwr.derive.control.kinematic import derive_kinematic
from sbtwr.derive.control.laws import controller_program
from sbtwr.derive.control.sliding import derive_sliding
from sbtwr.derive.functions import model_programs
from sbtwr.derive.model import symbols as s
from sbtwr.derive.model.linear import jacobians_program
from sbtwr.derive.model.steady import steady_program
from sbtwr.robot import params

HOBBY = params.load("hobby")


@pytest.fixture(scope="module")
def paper_functions(model):
    """The functions as main derived them before the rotors joined p: from the paper's model
    (``build_model(derive_lagrange())``), built in memory."""
    kin, sl = derive_kinematic(), derive_sliding(model)
    progs = [controller_program(model, kin, sl), fbfn_program(model, kin, sl).program,
             *model_programs(model), jacobians_program(model), steady_program(model)]
    return {p.name: casadi_backend.build_function(p) for p in progs}


def _inputs(fn, rng, p):
    out = []
    for k, name in enumerate(fn.name_in()):
        n = fn.size1_in(k)
        if name == "p":
            out.append(p)
        elif name == "gains":
            out.append(controllers.load(fn.name()).gains())
        elif name == "theta":
            out.append(controllers.initial_theta(controllers.load(fn.name()))
                       + rng.uniform(-0.1, 0.1, n))
        elif name == "x":
            out.append(random_states(rng, 1)[0])
        else:
            out.append(rng.uniform(-1, 1, n))
    return out


def test_p_has_the_rotor_entries_last_with_the_paper_defaults():
    names = layout.parameters().names
    assert names[-2:] == ("rotor_inertia", "gear_ratio")
    tab = params.table_i()
    assert tab["rotor_inertia"] == 0.0 and tab["gear_ratio"] == 1.0
    assert [p.name for p in s.PARAMS] == list(names)


@pytest.mark.parametrize("name", ["smc", "fbfn", "dynamics", "f", "g", "energy", "decoupled",
                                  "jacobians", "steady"])
def test_equal_to_the_paper_model_at_zero_rotor_inertia(paper_functions, rng, name):
    """Generated (with rotors, J_m = 0, any N) == derived from the paper's model, to rounding;
    and with the hobby robot's rotors they differ (the terms are really there)."""
    new, old = artifacts.function(name), paper_functions[name]
    assert new.name_in() == old.name_in()
    differs = 0.0
    for _ in range(40):
        p = params.table_i().vector() * rng.uniform(0.7, 1.3, len(layout.parameters()))
        p[layout.parameters().index("rotor_inertia")] = 0.0
        p[layout.parameters().index("gear_ratio")] = rng.uniform(1.0, 60.0)
        args = _inputs(new, rng, p)
        for a, b in zip(new(*args) if new.n_out() > 1 else [new(*args)],
                        old(*args) if old.n_out() > 1 else [old(*args)], strict=True):
            a, b = np.asarray(a), np.asarray(b)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(b).max()),
                                       err_msg=name)
        args_h = _inputs(new, rng, HOBBY.vector())
        for a, b in zip(new(*args_h) if new.n_out() > 1 else [new(*args_h)],
                        old(*args_h) if old.n_out() > 1 else [old(*args_h)], strict=True):
            differs = max(differs, float(np.abs(np.asarray(a) - np.asarray(b)).max()))
    if name not in ("energy",):  # energy: a tilt-rate-free state still has rotor energy
        assert differs > 1e-6, name


def test_rotor_terms_enter_the_controllers_model_as_derived():
    """The hobby robot's rotors through dynamics (2) at rest: the reflected inertia N^2 J_m
    (3.4e-3 kg m^2 per wheel, ~70x the wheel's own) cuts the forward acceleration per unit
    wheel torque several-fold."""
    p = HOBBY.vector()
    pz = p.copy()
    pz[layout.parameters().index("rotor_inertia")] = 0.0
    x = np.zeros(7)
    dyn = artifacts.function("dynamics")
    u = np.array([0.05, 0.05])
    with_r = np.asarray(dyn(x, u, p)).ravel()
    without = np.asarray(dyn(x, u, pz)).ravel()
    assert 2.0 < without[5] / with_r[5] < 20.0

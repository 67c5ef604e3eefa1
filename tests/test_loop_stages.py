"""The one loop's optional stages (sbtwr.sim.step, sbtwr.host_c.sil) and the one C binding
(sbtwr.host_c.library): a combination the stages allow that no twin loop had (the SIL loop
measured with voltage output), every flat generated C function through the binding, and the
layout of the loop state z."""

from __future__ import annotations

import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.core import artifacts, layout
from sbtwr.host_c import library as clib
from sbtwr.host_c.sil import SilLoop
from sbtwr.run import gains_for
from sbtwr.scenario import scenarios
from sbtwr.sim.config import LoopShape, SimConfig, SimulationError
from sbtwr.sim.loop import ClosedLoop, Sensing, initial_state
from sbtwr.sim.step import build_step, z_parts

STEPS = 1500


@pytest.mark.tools("cc")
@pytest.mark.parametrize("kind", ["smc", "fbfn"])
def test_measured_voltage_sil_equals_the_compiled_loop(kind):
    """Sensors, EKF, delay and the motors' output stage in one SIL run (double): the compiled
    loop's states and motor series to 1e-9."""
    sc = scenarios.load("hobby_figure8_sensors")
    assert sc.sim.output == "voltage" and sc.sensors is not None
    ctl = controllers.load(kind)
    th = controllers.initial_theta(ctl) if ctl.adaptive else None
    args = (sc.x0, sc.reference_samples()[:STEPS + 1], sc.plant.vector(),
            sc.controller_params.vector(), gains_for(sc, kind), th)
    sensing = Sensing(sc.sensors, sc.estimator)
    a = ClosedLoop(ctl, sc.sim, sensing).run(*args, drive=sc.drive)
    b = SilLoop(kind, sc.sim, sensing=sensing).run(*args, drive=sc.drive)
    assert a.status == b.status == "completed"
    assert b.x.shape == a.x.shape == (STEPS + 1, len(layout.state()))
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.motor, a.motor, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.readings, a.readings, rtol=0, atol=1e-9)
    if a.est is not None:
        np.testing.assert_allclose(b.est, a.est, rtol=0, atol=1e-9)
    with pytest.raises(SimulationError, match="MotorDrive is required"):
        SilLoop(kind, sc.sim, sensing=sensing).run(*args)


@pytest.mark.tools("cc")
@pytest.mark.parametrize("real", ["double", "float"])
def test_every_flat_c_function_equals_casadi(real, rng):
    """Each model, sensor, motor and drive function of the manifest, through
    ``CLibrary.function``, at random points."""
    lib = clib.library(real)
    api = lib.api
    names = [n for g in ("model", "sensors", "motors", "drive") for n in api[g]]
    assert {"dynamics", "sensors", "wheel_rates", "output_stage"} <= set(names)
    tol = 1e-12 if real == "double" else 1e-4
    p = np.array([float(r["default"]) if r.get("default") is not None else 1.0
                  for r in artifacts.load_json("parameters.json")["parameters"]])
    for name in names:
        fn, cf = artifacts.function(name), lib.function(name)
        assert [n for _, n in cf.args] == [fn.size1_in(i) for i in range(fn.n_in())]
        for _ in range(20):
            ins = [rng.uniform(0.5, 1.5, n) if a in ("p", "m") else rng.uniform(-1, 1, n)
                   for a, n in cf.args]
            if name == "output_stage":
                ins[-1] = [rng.uniform(6, 14), rng.uniform(0, 1)]  # supply, compensation
            if name == "dynamics" or name.startswith("dynamics_motors") or name == "f":
                ins[[a for a, _ in cf.args].index("p")] = p * rng.uniform(0.9, 1.1, p.size)
            status, outs = cf(*ins)
            assert status == 0, (name, lib.status_name(status))
            res = fn(*ins)
            for got, want in zip(outs, res if isinstance(res, tuple) else (res,), strict=True):
                want = np.asarray(want, float).ravel(order="F")  # CasADi: column-major
                assert np.abs(got - want).max() <= tol * max(1.0, np.abs(want).max()), name
    with pytest.raises(KeyError, match="no generated C function"):
        lib.function("no_such_function")
    with pytest.raises(ValueError, match="must have"):
        lib.function("dynamics")(np.zeros(3), np.zeros(2), p)


@pytest.mark.parametrize("shape", [LoopShape(), LoopShape("ekf", 3), LoopShape("ideal", 0)])
@pytest.mark.parametrize("cfg", [SimConfig(), SimConfig(substeps=2, output="voltage",
                                                        inductive=True)])
def test_the_loop_state_is_laid_out_once(shape, cfg):
    """``z_parts`` sizes the step's z, and ``initial_state`` builds z0 by those parts."""
    ctl = controllers.load("fbfn")
    parts = dict(z_parts(ctl, cfg, shape))
    step = build_step(ctl, cfg, shape)
    assert step.size1_in(0) == step.size1_out(0) == sum(parts.values())
    assert parts["x"] == len(layout.state()) and parts["theta"] == ctl.n_theta
    assert ("phi" in parts) == shape.measured
    x0 = np.arange(parts["x"], dtype=float)
    z0 = initial_state(ctl, cfg, shape, x=x0)
    assert z0.size == step.size1_in(0)
    np.testing.assert_array_equal(z0[:parts["x"] + 1], [*x0, 1.0])
    with pytest.raises(SimulationError, match="no state part"):
        initial_state(ctl, cfg, shape, y=x0)
    with pytest.raises(SimulationError, match="must have"):
        initial_state(ctl, cfg, shape, x=x0[:3])

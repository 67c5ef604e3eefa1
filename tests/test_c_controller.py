"""The generated C controllers on the host: warnings, equality with CasADi, the error contract.

Tolerances:

* double: relative 1e-12, measured against max(|r|, 1e-3 s_j), s_j the RMS of output j over the
  samples: an output that happens to be 1000x smaller than its typical size (a cancellation, e.g.
  e1 near 0) is compared at that floor, where a relative error says nothing about the code.
  The C and CasADi evaluate the same expressions, folded in the same order, differing only in
  CSE and in a/b vs a*(1/b), so they agree to a few ulp of the terms involved.
* float: |c - r| <= 1e-3 (|r| + s_j), and at the 99th percentile 1e-5 (|r| + s_j). Float32 has a
  unit roundoff of 6e-8, but the laws divide by a regularised small denominator (Delta_p^2 +
  eps_delta^2) and subtract nearly equal terms, so at some random states merely rounding the
  *inputs* to float32 moves the exact (double) outputs by up to ~2e-4 of s_j
  (``test_float_tolerance_is_the_laws_conditioning`` measures it); no float implementation can
  do better there. Typical errors are ~1e-7 of s_j.
"""

from __future__ import annotations

import ctypes

import c_support
import c_toy
import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.derive.codegen import casadi_backend
from sbtwr.host_c import controllers as cctl
from sbtwr.robot import params
from sbtwr.robot.params import table_i

pytestmark = pytest.mark.tools("cc")  # the generated C, compiled on the host (runtime.cctl)

N = 1000
CONTROLLERS = ("smc", "fbfn")


@pytest.fixture(scope="module")
def cdir():
    return c_support.cdir()


@pytest.fixture(scope="module")
def libs(cdir):
    return {real: cctl.library(real) for real in c_support.REALS}


@pytest.mark.parametrize("cc", c_support.COMPILERS)
@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize("name", ["sbtwr_controller.c", "sbtwr_model.c", "sbtwr_sensors.c"])
def test_builds_clean_with_strict_warnings(cdir, tmp_path, cc, real, name):
    proc = c_support.compile_c(cc, real, [cdir / name], tmp_path / "out.o", include=cdir)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr


@pytest.mark.parametrize("cc", c_support.COMPILERS)
@pytest.mark.parametrize("real", c_support.REALS)
def test_toy_adaptive_controller_builds_clean(tmp_path, cc, real):
    d = c_toy.write(tmp_path / "toy")
    proc = c_support.compile_c(cc, real, [d / "sbtwr_controller.c"], tmp_path / "t.o",
                               include=d)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr


def test_float_build_really_is_float(cdir, tmp_path):
    """No double arithmetic in the float build: no call to a double libm function, no
    float<->double conversion instruction (x86-64: cvtss2sd / cvtsd2ss)."""
    proc = c_support.compile_c("gcc", "float", [cdir / "sbtwr_controller.c"],
                               tmp_path / "f.s", include=cdir, extra=("-O2", "-S"))
    assert proc.returncode == 0, proc.stderr
    asm = (tmp_path / "f.s").read_text()
    assert "cvtss2sd" not in asm and "cvtsd2ss" not in asm
    for fn in ("sin", "cos", "atan2", "exp", "sqrt", "fmin", "fmax"):
        assert f"call\t{fn}\n" not in asm and f"call\t{fn}@PLT" not in asm


def _casadi_outputs(ctl, x, ref, p, g, theta):
    u, th_next, diag = ctl.step(x, ref, p, g, theta)
    return np.concatenate([u, th_next if ctl.adaptive else [], diag])


def _compare(name, real, libs, seed):
    ctl = controllers.load(name)
    c = libs[real].controller(name)
    rng = np.random.default_rng(seed)
    x, ref, p, g = c_support.random_inputs(rng, N, table_i().vector(), ctl.gains())
    theta = (c_support.random_theta(rng, controllers.initial_theta(ctl), N) if ctl.adaptive
             else [None] * N)
    if ctl.adaptive:  # set_theta accepts only a theta inside the update's projection box
        theta = [c_support.project_theta(theta[k], g[k], c.spec["theta_bounds"])
                 for k in range(N)]
    R, C = [], []
    for k in range(N):
        R.append(_casadi_outputs(ctl, x[k], ref[k], p[k], g[k], theta[k]))
        status, u, th, diag = c.evaluate(x[k], ref[k], p[k], g[k], theta[k])
        assert status == 0, (k, libs[real].status_name(status))
        C.append(np.concatenate([u, th, diag]))
    return np.array(R), np.array(C), (x, ref, p, g, theta)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_double_build_equals_casadi_at_1000_states(libs, name):
    R, C, _ = _compare(name, "double", libs, 20240601)
    s = np.sqrt(np.mean(R**2, axis=0))
    rel = np.abs(C - R) / np.maximum(np.abs(R), 1e-3 * s)
    assert rel.max() < 1e-12, (rel.max(), np.unravel_index(rel.argmax(), rel.shape))


@pytest.mark.parametrize("name", CONTROLLERS)
def test_float_build_matches_casadi_within_its_stated_tolerance(libs, name):
    R, C, _ = _compare(name, "float", libs, 20240602)
    s = np.sqrt(np.mean(R**2, axis=0))
    err = np.abs(C - R) / (np.abs(R) + s)
    assert err.max() < 1e-3, err.max()
    assert np.quantile(err, 0.99) < 1e-5


def test_float_tolerance_is_the_laws_conditioning(libs):
    """Rounding only the inputs to float32 (exact arithmetic otherwise) already moves the
    sliding-mode law's outputs by more than 1e-5 of their RMS at some of the states: the
    tolerance above reflects the law, not the C."""
    ctl = controllers.load("smc")
    rng = np.random.default_rng(20240602)
    x, ref, p, g = c_support.random_inputs(rng, N, table_i().vector(), ctl.gains())

    def f32(a):
        return a.astype(np.float32).astype(float)

    R = np.array([_casadi_outputs(ctl, x[k], ref[k], p[k], g[k], None) for k in range(N)])
    R32 = np.array([_casadi_outputs(ctl, f32(x[k]), f32(ref[k]), f32(p[k]), f32(g[k]), None)
                    for k in range(N)])
    s = np.sqrt(np.mean(R**2, axis=0))
    moved = (np.abs(R32 - R) / (np.abs(R) + s)).max()
    assert 1e-5 < moved < 1e-3


def test_toy_adaptive_controller_equals_casadi(tmp_path):
    """The adaptive path (theta in the state, theta_next committed) on a Program of our own."""
    d = c_toy.write(tmp_path / "toy")
    lib = cctl.CLibrary("double", d)
    c = lib.controller("toy_adaptive")
    fn = casadi_backend.build_function(c_toy.toy_program())
    rng = np.random.default_rng(3)
    np.testing.assert_array_equal(c.theta0, c_toy.THETA0)
    for _ in range(200):
        x = rng.uniform(-1, 1, 7)
        ref = rng.uniform(-1, 1, 7)
        p = table_i().vector() * rng.uniform(0.7, 1.3, len(table_i().vector()))
        g = np.array(c_toy.GAINS0) * rng.uniform(0.5, 2, 4)
        th = np.array(c_toy.THETA0) + rng.uniform(-0.5, 0.5, 6)
        u, th_next, diag = (np.asarray(v).ravel() for v in fn(x, ref, p, g, th))
        st = c.new_state()
        assert c.init(st, p, g) == 0 and c.set_theta(st, th) == 0
        status, uc, dc = c.step(st, x, ref)
        assert status == 0
        np.testing.assert_allclose(uc, u, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(dc, diag, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(st.theta, th_next, rtol=1e-12, atol=1e-14)


def test_toy_guard_reports_an_overflow_the_saturation_would_hide(tmp_path):
    """w0 = 1e307 makes the pre-saturation torque -inf; fmin/fmax would give -tau_max and no
    output shows it, so only the guard catches it: SBTWR_ERR_NUMERIC, zero torque, theta kept."""
    d = c_toy.write(tmp_path / "toy")
    lib = cctl.CLibrary("double", d)
    c = lib.controller("toy_adaptive")
    st = c.new_state()
    th = np.array(c_toy.THETA0)
    th[0] = 1e307
    assert c.init(st, table_i().vector(), c_toy.GAINS0) == 0 and c.set_theta(st, th) == 0
    before = st.current()  # numeric error: the inactive theta half is scratch
    status, u, diag = c.step(st, np.array([0, 0, 0, -0.5, 0, 0, 0.0]), np.zeros(7), 7.0)
    assert lib.status_name(status) == "SBTWR_ERR_NUMERIC"
    assert np.all(u == 0) and np.all(diag == 7.0) and st.current() == before


# -- the error contract --------------------------------------------------------------------


def _setup(libs, real, name):
    lib = libs[real]
    c = lib.controller(name)
    st = c.new_state()
    assert c.init(st, table_i().vector(), c.default_gains) == 0
    x = np.array([0.0, -0.3, -0.2, 0.02, 0.1, 0.3, 0.05])
    ref = np.array([0.1, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    return lib, c, st, x, ref


@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize("name", CONTROLLERS)
def test_non_finite_input_gives_error_zero_torque_and_untouched_state(libs, real, name):
    lib, c, st, x, ref = _setup(libs, real, name)
    status, u, _ = c.step(st, x, ref)
    assert status == 0 and np.any(u != 0)
    for which in ("x", "ref"):
        for i in range(7):
            for bad in (np.nan, np.inf, -np.inf):
                xb, rb = x.copy(), ref.copy()
                (xb if which == "x" else rb)[i] = bad
                before = st.raw()
                status, u, diag = c.step(st, xb, rb, diag_init=12345.0)
                assert lib.status_name(status) == "SBTWR_ERR_INPUT", (which, i, bad)
                assert np.all(u == 0.0) and np.all(diag == 12345.0)
                assert st.raw() == before


@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize("name", CONTROLLERS)
def test_overflow_gives_numeric_error_zero_torque_and_untouched_state(libs, real, name):
    lib, c, st, x, ref = _setup(libs, real, name)
    x[5] = x[6] = 3e38 if real == "float" else 1e300  # v * omega overflows
    before = st.current()
    status, u, diag = c.step(st, x, ref, diag_init=-1.0)
    assert lib.status_name(status) == "SBTWR_ERR_NUMERIC"
    assert np.all(u == 0.0) and np.all(diag == -1.0) and st.current() == before


@pytest.mark.parametrize("name", CONTROLLERS)
def test_successive_steps_follow_casadi_and_advance_theta(libs, name):
    _, c, st, x, ref = _setup(libs, "double", name)
    ctl = controllers.load(name)
    theta = controllers.initial_theta(ctl) if ctl.adaptive else None
    for _ in range(5):  # five steps agree with CasADi's recursion
        u, theta_next, diag = ctl.step(x, ref, table_i().vector(), c.default_gains, theta)
        status, uc, dc = c.step(st, x, ref)
        assert status == 0
        np.testing.assert_allclose(uc, u, rtol=1e-12)
        np.testing.assert_allclose(dc, diag, rtol=1e-12, atol=1e-15)
        if ctl.adaptive:
            np.testing.assert_allclose(st.theta, theta_next, rtol=1e-12, atol=1e-15)
            theta = theta_next
    assert not ctl.adaptive or not np.array_equal(st.theta, controllers.initial_theta(ctl))


@pytest.mark.parametrize("name", CONTROLLERS)
def test_init_copies_validated_params_gains_and_theta0(libs, name):
    c = libs["double"].controller(name)
    ctl = controllers.load(name)
    st = c.new_state()
    p = table_i().vector() * 1.1
    assert c.init(st, p, c.default_gains) == 0
    np.testing.assert_array_equal(st.params, p)
    np.testing.assert_array_equal(st.gains, c.default_gains)
    np.testing.assert_array_equal(c.default_gains, ctl.gains())  # controllers.json defaults
    np.testing.assert_array_equal(c.gain_names, ctl.gain_names)
    assert c.diag_names == ctl.diag_names
    if ctl.adaptive:
        np.testing.assert_array_equal(st.theta, controllers.initial_theta(ctl))
        np.testing.assert_array_equal(c.theta0, controllers.initial_theta(ctl))
    lib = libs["double"]
    n_p = len(table_i().vector())
    table = (ctypes.c_double * n_p).in_dll(lib.cdll, lib.symbol("sbtwr_table1_params"))
    np.testing.assert_array_equal(table[:], table_i().vector())


@pytest.mark.parametrize("name", CONTROLLERS)
def test_init_rejects_bad_params_and_gains_and_invalidates_the_state(libs, name):
    lib = libs["double"]
    c = lib.controller(name)
    ctl = controllers.load(name)
    p0, g0 = table_i().vector(), c.default_gains
    # cz signed; rotor_inertia >= 0 (C checks it finite only: a negative one is no robot)
    positive_params = [i for i, rec in enumerate(params.layout_records()) if rec["positive"]]
    cases = []
    for i in range(p0.size):
        for bad in (np.nan, np.inf):
            cases.append(("SBTWR_ERR_PARAM", i, bad, None))
    for i in positive_params:
        for bad in (0.0, -1.0):
            cases.append(("SBTWR_ERR_PARAM", i, bad, None))
    for j, gname in enumerate(c.gain_names):
        cases.append(("SBTWR_ERR_GAIN", None, None, (j, np.nan)))
        if gname in ctl.gain_positive:
            cases += [("SBTWR_ERR_GAIN", None, None, (j, 0.0)),
                      ("SBTWR_ERR_GAIN", None, None, (j, -1.0))]
    for want, pi, pv, gj in cases:
        p, g = p0.copy(), g0.copy()
        if pi is not None:
            p[pi] = pv
        if gj is not None:
            g[gj[0]] = gj[1]
        st = c.new_state()
        assert c.init(st, p0, g0) == 0
        assert lib.status_name(c.init(st, p, g)) == want, (pi, pv, gj)
        status, u, _ = c.step(st, np.zeros(7), np.zeros(7))
        assert lib.status_name(status) == "SBTWR_ERR_STATE" and np.all(u == 0)
    # sign-free entries accept any finite value
    p = p0.copy()
    p[4] = -0.1
    g = g0.copy()
    for j, gname in enumerate(c.gain_names):
        if gname not in ctl.gain_positive:
            g[j] = -0.5 if gname != "nominal_weight" else 0.0
    assert c.init(c.new_state(), p, g) == 0


@pytest.mark.parametrize("name", CONTROLLERS)
def test_set_params_and_set_theta_validate_and_keep_the_state_on_error(libs, name):
    lib = libs["double"]
    c = lib.controller(name)
    st = c.new_state()
    assert lib.status_name(c.set_params(st, table_i().vector())) == "SBTWR_ERR_STATE"
    assert c.init(st, table_i().vector(), c.default_gains) == 0
    before = st.raw()
    bad = table_i().vector()
    bad[7] = -70.0
    assert lib.status_name(c.set_params(st, bad)) == "SBTWR_ERR_PARAM" and st.raw() == before
    good = table_i().vector() * 1.2
    assert c.set_params(st, good) == 0
    np.testing.assert_array_equal(st.params, good)
    if c.n_theta:
        before = st.raw()
        th = np.zeros(c.n_theta)
        th[3] = np.nan
        assert lib.status_name(c.set_theta(st, th)) == "SBTWR_ERR_INPUT"
        assert st.raw() == before
        assert c.set_theta(st, np.ones(c.n_theta)) == 0
        np.testing.assert_array_equal(st.theta, np.ones(c.n_theta))


def test_null_pointers_are_refused(libs):
    lib = libs["double"]
    c = lib.controller("smc")
    st = c.new_state()
    assert c.init(st, table_i().vector(), c.default_gains) == 0
    real2 = (ctypes.c_double * 2)()
    x = (ctypes.c_double * 7)()
    assert lib.status_name(c._step(None, x, x, real2, None)) == "SBTWR_ERR_NULL"
    assert lib.status_name(c._step(ctypes.byref(st.struct), None, x, real2, None)) \
        == "SBTWR_ERR_NULL"
    assert lib.status_name(c._step(ctypes.byref(st.struct), x, x, None, None)) \
        == "SBTWR_ERR_NULL"
    assert c._step(ctypes.byref(st.struct), x, x, real2, None) == 0  # diag_out may be NULL
    assert lib.status_name(c._init(None, None, ctypes.byref(st.struct))) == "SBTWR_ERR_NULL"
    assert lib.status_name(c._init(x, x, None)) == "SBTWR_ERR_NULL"

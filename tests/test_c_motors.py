"""The generated C of the motors (issue #11): the output stage (sbtwr_drive.c, checked) and the
plant with motors (sbtwr_motors.c) equal their CasADi functions to 1e-12 in double; the float
build within float rounding; the output stage's refusals (the flag matrix is in
test_c_flags.py)."""

from __future__ import annotations

import ctypes

import c_support
import numpy as np
import pytest
from sbtwr.core import artifacts, cbuild
from sbtwr.host_c import controllers as cctl
from test_actuators import M_SMALL, P_SMALL, m_vector

pytestmark = pytest.mark.tools("cc")  # the generated C, compiled on the host

REAL = {"double": (ctypes.c_double, np.float64), "float": (ctypes.c_float, np.float32)}


@pytest.fixture(scope="module", params=["double", "float"])
def lib(request):
    d = c_support.cdir()
    srcs = {f: (d / f).read_text() for f in ("sbtwr_common.h", "sbtwr_drive.h", "sbtwr_drive.c",
                                              "sbtwr_motors.h", "sbtwr_motors.c")}
    so = cbuild.build_shared(srcs, f"motors_{request.param}",
                             extra_flags=cctl.real_flags(request.param))
    return request.param, ctypes.CDLL(str(so))


def _fn(lib, name):
    real, cdll = lib
    return getattr(cdll, name + cctl.manifest()["abi_suffix"][real])


def _arr(real, v):
    ct, nt = REAL[real]
    a = np.ascontiguousarray(np.asarray(v, dtype=nt))
    return a, a.ctypes.data_as(ctypes.POINTER(ct))


def _call(lib, name, args, n_outs):
    real = lib[0]
    keep, ptrs = [], []
    for a in args:
        arr, ptr = _arr(real, a)
        keep.append(arr)
        ptrs.append(ptr)
    outs = [_arr(real, np.zeros(k)) for k in n_outs]
    status = _fn(lib, name)(*ptrs, *(p for _, p in outs))
    return status, [o.astype(float) for o, _ in outs]


def _inputs(rng):
    return (rng.uniform(-1.2, 1.2, 2), rng.uniform(-40, 40, 2),
            P_SMALL * rng.uniform(0.7, 1.3, P_SMALL.size),
            m_vector() * rng.uniform(0.7, 1.3, len(M_SMALL)),
            [rng.uniform(6, 14), rng.uniform(0, 1)])


def test_output_stage_equals_casadi(lib, rng):
    real = lib[0]
    fn = artifacts.function("output_stage")
    tol = 1e-12 if real == "double" else 2e-5
    worst = 0.0
    for _ in range(1000):
        args = _inputs(rng)
        st, got = _call(lib, "sbtwr_output_stage", args, [2, 2, 2, 2])
        assert st == 0
        want = [np.asarray(o).ravel() for o in fn(*args)]
        for g, w in zip(got, want, strict=True):
            scale = max(1.0, float(np.abs(w).max()))
            worst = max(worst, float(np.abs(g - w).max()) / scale)
    print(f"output_stage {real}: max relative difference {worst:.2e}")
    assert worst < tol, worst


@pytest.mark.parametrize("name", ["dynamics_motors", "dynamics_motors_l0", "wheel_rates",
                                  "energy_motors", "power_motors"])
def test_motor_plant_functions_equal_casadi(lib, rng, name):
    real = lib[0]
    if real == "float":
        pytest.skip("the SIL plant is compiled in double")
    fn = artifacts.function(name)
    spec = cctl.manifest()["motors"][name]
    worst = 0.0
    for _ in range(300):
        _, _, p, m, _ = _inputs(rng)
        n_x = dict(spec["args"])["x"]
        vals = {"x": rng.uniform(-2, 2, n_x), "V": rng.uniform(-14, 14, 2), "p": p, "m": m}
        args = [vals[a] for a, _ in spec["args"]]
        keep, ptrs = [], []
        for a in args:
            arr, ptr = _arr(real, a)
            keep.append(arr)
            ptrs.append(ptr)
        outs = [_arr(real, np.zeros(k)) for _, k in spec["outs"]]
        getattr(lib[1], spec["function"] + "_f64")(*ptrs, *(q for _, q in outs))
        res = fn(*args)
        res = res if isinstance(res, tuple) else (res,)
        for (o, _), want in zip(outs, res, strict=True):
            want = np.asarray(want).ravel(order="F")
            scale = max(1.0, float(np.abs(want).max()))
            worst = max(worst, float(np.abs(o - want).max()) / scale)
    print(f"{name}: max relative difference {worst:.2e}")
    assert worst < 1e-12, worst


def test_output_stage_refuses_bad_parameters_and_inputs(lib):
    real = lib[0]
    status = cctl.manifest()["status"]
    tau, w, p, m = [0.3, -0.2], [5.0, -3.0], P_SMALL.copy(), m_vector()
    drive = [12.0, 1.0]
    st, out = _call(lib, "sbtwr_output_stage", (tau, w, p, m, drive), [2, 2, 2, 2])
    assert st == status["SBTWR_OK"] and np.all(np.isfinite(np.concatenate(out)))
    for arg, k, bad, want in ((2, 3, 0.0, "SBTWR_ERR_PARAM"),        # R = 0
                              (2, 12, 0.0, "SBTWR_ERR_PARAM"),       # gear_ratio = 0
                              (2, 12, -0.0, "SBTWR_ERR_PARAM"),      # (any sign but 0)
                              (3, 0, 0.0, "SBTWR_ERR_PARAM"),        # resistance = 0
                              (3, 1, np.nan, "SBTWR_ERR_PARAM"),
                              (0, 1, np.inf, "SBTWR_ERR_INPUT"),
                              (1, 0, np.nan, "SBTWR_ERR_INPUT"),
                              (4, 0, np.nan, "SBTWR_ERR_INPUT")):
        args = [np.array(a, dtype=float) for a in (tau, w, p, m, drive)]
        args[arg][k] = bad
        st, out = _call(lib, "sbtwr_output_stage", args, [2, 2, 2, 2])
        assert st == status[want], (arg, k, bad, real)
        assert np.all(np.concatenate(out) == 0.0)
    # no supply: zero voltage and duty, a valid call (as CasADi)
    st, out = _call(lib, "sbtwr_output_stage", (tau, w, p, m, [0.0, 1.0]), [2, 2, 2, 2])
    assert st == status["SBTWR_OK"] and np.all(out[0] == 0.0) and np.all(out[1] == 0.0)

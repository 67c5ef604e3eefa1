"""The generated C of the gyro's track filter (issue #22): ``sbtwr_track`` and
``sbtwr_track_init`` (sbtwr_track.c, a checked unit) equal their CasADi functions (the same
derivation, derive/estimation/track.py) to 1e-12 in double, within float rounding in float,
over random states, windows, parameters and settings; their refusals. The flag matrix is in
test_c_flags.py, the C track stage in the SIL in test_c_sil.py."""

from __future__ import annotations

import ctypes

import c_support
import numpy as np
import pytest
from sbtwr.core import artifacts, cbuild
from sbtwr.estimation import track
from sbtwr.host_c import controllers as cctl
from test_actuators import P_SMALL

pytestmark = pytest.mark.tools("cc")  # the generated C, compiled on the host

REAL = {"double": (ctypes.c_double, np.float64), "float": (ctypes.c_float, np.float32)}
#: est's entries: [b, e, b_z] then P's upper triangle row by row (generated/track.json)
PAIRS = [(i, j) for i in range(3) for j in range(i, 3)]


@pytest.fixture(scope="module", params=["double", "float"])
def lib(request):
    d = c_support.cdir()
    srcs = {f: (d / f).read_text() for f in ("sbtwr_common.h", "sbtwr_track.h",
                                              "sbtwr_track.c")}
    so = cbuild.build_shared(srcs, f"track_{request.param}",
                             extra_flags=cctl.real_flags(request.param))
    return request.param, ctypes.CDLL(str(so))


def _call(lib, name, args, n_outs):
    real, cdll = lib
    ct, nt = REAL[real]
    arrs = [np.ascontiguousarray(np.asarray(a, dtype=nt)) for a in args]
    outs = [np.zeros(k, dtype=nt) for k in n_outs]
    fn = getattr(cdll, name + cctl.manifest()["abi_suffix"][real])
    status = fn(*(a.ctypes.data_as(ctypes.POINTER(ct)) for a in (*arrs, *outs)))
    # CasADi evaluates the inputs as the C saw them (rounded to sbtwr_real)
    return status, [a.astype(float) for a in arrs], [o.astype(float) for o in outs]


def _est(rng):
    """A state the filter reaches: b near 0.1 m, e and the bias small, P positive definite with
    standard deviations 1e-5..1e-2 and correlations up to 0.9."""
    sd = 10 ** rng.uniform(-5, -2, 3)
    corr = np.eye(3)
    for i, j in ((0, 1), (0, 2), (1, 2)):
        corr[i, j] = corr[j, i] = rng.uniform(-0.5, 0.5)
    P = corr * np.outer(sd, sd)
    s = [0.1 * rng.uniform(0.9, 1.1), rng.uniform(-0.02, 0.02), rng.uniform(-0.03, 0.03)]
    return np.array([*s, *(P[i, j] for i, j in PAIRS)])


def _inputs(rng):
    """(est, dphi, yaw, alpha, p, config): a 50 ms window of driving up to 20 rad/s per
    wheel, parameters within +-30 %, settings within a factor of 2."""
    dphi = rng.uniform(-1.0, 1.0, 2)
    return (_est(rng), dphi, [rng.uniform(-0.15, 0.15)], [rng.uniform(-0.2, 0.2)],
            P_SMALL * rng.uniform(0.7, 1.3, P_SMALL.size),
            track.config() * rng.uniform(0.5, 2.0, track.config().size))


def _relative(est_in, got, want):
    """The worst difference of est (and of track's b, ratio, bias) on each entry's scale before
    the update (the Joseph form's terms are of the prior's size, its result can be far smaller):
    the states and track's entries on max(|value|, their prior standard deviation), P's (i, j)
    on the prior's sqrt(P_ii P_jj)."""
    est_g, est_w = got[0], want[0]
    var = {i: est_in[3 + PAIRS.index((i, i))] for i in range(3)}
    out = 0.0
    for k in range(3):
        out = max(out, abs(est_g[k] - est_w[k]) / max(abs(est_w[k]), np.sqrt(var[k])))
    for k, (i, j) in enumerate(PAIRS):
        out = max(out, abs(est_g[3 + k] - est_w[3 + k]) / np.sqrt(var[i] * var[j]))
    trk_g, trk_w = got[1], want[1]
    sd = [np.sqrt(var[0]), 2 * np.sqrt(var[1]), np.sqrt(var[2])]  # ratio ~ 1 + 2 e
    for k in range(3):
        out = max(out, abs(trk_g[k] - trk_w[k]) / max(abs(trk_w[k]), sd[k]))
    return out


def test_track_equals_casadi(lib, rng):
    """1000 random windows: the C step equals the CasADi step on each entry's own scale. Double:
    within 1e-12 (the other C units' tolerance; measured 6e-15). Float: the other units' 2e-5
    holds for the 99th percentile (measured 5e-6; median 1.5e-7, a few float roundings); the
    tail is the innovation's cancellation, G (up to 0.15 rad) minus its model against a window
    noise sqrt(S) down to ~2e-5 rad, where float's rounding of G (~1e-8 rad) moves the update
    by up to ~1e-4 of a prior standard deviation (measured 7.8e-5 over 2000 windows), so the
    worst case is bounded at 1e-3."""
    real = lib[0]
    fn = artifacts.function("track")
    errs = []
    for _ in range(1000):
        st, args, got = _call(lib, "sbtwr_track", _inputs(rng), [9, 3])
        assert st == 0
        want = [np.asarray(o, float).ravel() for o in fn(*args)]
        errs.append(_relative(args[0], got, want))
    worst, p99 = max(errs), float(np.quantile(errs, 0.99))
    print(f"track {real}: relative difference max {worst:.2e}, 99th percentile {p99:.2e}, "
          f"median {np.median(errs):.2e}")
    if real == "double":
        assert worst < 1e-12, worst
    else:
        assert p99 < 2e-5 and worst < 1e-3, (p99, worst)


def test_track_init_equals_casadi(lib, rng):
    real = lib[0]
    fn = artifacts.function("track_init")
    for _ in range(50):
        s0 = [0.1 * rng.uniform(0.9, 1.1), rng.uniform(-0.02, 0.02), rng.uniform(-0.03, 0.03)]
        cfg = track.config() * rng.uniform(0.5, 2.0, track.config().size)
        st, args, (got,) = _call(lib, "sbtwr_track_init", (s0, cfg), [9])
        assert st == 0
        want = np.asarray(fn(*args), float).ravel()
        assert np.allclose(got, want, rtol=1e-15 if real == "double" else 1e-7, atol=0)


def test_track_refuses_bad_settings_and_inputs(lib, rng):
    """A setting <= 0 (every one is a window, a noise or a standard deviation) is
    SBTWR_ERR_PARAM, as is a parameter <= 0 where p's must be positive; a non-finite input
    SBTWR_ERR_INPUT; every output zero then."""
    status = cctl.manifest()["status"]
    args = list(_inputs(rng))
    for k in range(args[5].size):
        cfg = args[5].copy()
        cfg[k] = 0.0
        st, _, outs = _call(lib, "sbtwr_track", (*args[:5], cfg), [9, 3])
        assert st == status["SBTWR_ERR_PARAM"], k
        assert all(not o.any() for o in outs)
    p = args[4].copy()
    p[3] = -p[3]  # R
    st, _, _ = _call(lib, "sbtwr_track", (*args[:4], p, args[5]), [9, 3])
    assert st == status["SBTWR_ERR_PARAM"]
    est = args[0].copy()
    est[4] = np.nan
    st, _, outs = _call(lib, "sbtwr_track", (est, *args[1:]), [9, 3])
    assert st == status["SBTWR_ERR_INPUT"] and all(not o.any() for o in outs)

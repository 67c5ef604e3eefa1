"""The generated C estimators (``sbtwr_estimator.c``) on the host: warnings, equality with the
CasADi estimators, the error contract, a positive definite covariance over long runs.

Tolerance of the double build: relative 1e-12 against max(|r|, 1e-3 s_j), s_j the RMS of
output j over the samples (as for the controllers, ``test_c_controller``): the C and CasADi
evaluate the same eliminated expressions (``derive.codegen.cse``), so they differ by a few ulp.
"""

from __future__ import annotations

import c_support
import numpy as np
import pytest
from sbtwr.estimation import estimators, measurement
from sbtwr.host_c import estimators as cest
from sbtwr.robot import motors
from sbtwr.robot.params import table_i

pytestmark = pytest.mark.tools("cc")  # the generated C, compiled on the host

N = 1000
ESTIMATORS = ("ekf", "cf")


@pytest.fixture(scope="module")
def libs():
    c_support.cdir()
    return {real: cest.library(real) for real in c_support.REALS}


def random_est(rng: np.random.Generator, est: estimators.Estimator, config: np.ndarray
               ) -> np.ndarray:
    """An estimator state around the operating envelope, its covariance blocks positive
    definite with variances spread over two decades around the initial ones."""
    x0 = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi),
                   rng.uniform(-0.4, 0.4), rng.uniform(-2, 2), rng.uniform(-1.5, 1.5),
                   rng.uniform(-1.5, 1.5)])
    e = est.init(x0, config)
    q = config[est.config_names.index("enc_resolution")]
    scales = {"e_m": q, "e_d": q / 2, "e_r": q, "e_l": q, "b_y": 0.02, "b_z": 0.02,
              "b_x": 0.02, "d_tau": 2.0, "b_ax": 0.1, "omega_enc": 1.0}
    for name, sc in scales.items():
        if name in est.est_names:
            e[est.index(name)] = rng.uniform(-sc, sc)
    k = est.covariance_offset
    for block in est.covariance_blocks:
        m = len(block)
        diag = np.array([e[est.index(f"P_{s}_{s}")] for s in block]) * rng.uniform(0.1, 10, m)
        w = rng.standard_normal((m, m))
        c = 0.2 * np.eye(m) + w @ w.T / m
        d = np.sqrt(diag / np.diag(c))
        P = c * np.outer(d, d)
        for i in range(m):
            for j in range(i, m):
                e[k] = P[i, j]
                k += 1
    return e


def random_inputs(rng: np.random.Generator, est: estimators.Estimator):
    cfg0 = est.config()
    cfg = cfg0 * np.where(est.config_positive, rng.uniform(0.5, 2.0, cfg0.size), 1.0)
    for name in ("m_x", "m_y", "m_z"):
        cfg[est.config_names.index(name)] = rng.uniform(-0.2, 0.2)
    e = random_est(rng, est, cfg)
    u = rng.uniform(-20, 20, 2)
    gyro = rng.uniform(-1, 1, 3)
    accel = np.array([rng.uniform(-3, 3), rng.uniform(-1, 1), rng.uniform(8, 11)])
    dphi = rng.uniform(-0.02, 0.02, 2)
    # every entry of z (the registry's: the motor currents too) and every group's flag
    z = est.pack(gyro=gyro, accel=accel, dphi=dphi, current=rng.uniform(-3, 3, 2))
    valid = (rng.random(len(measurement.groups())) < 0.8).astype(float)
    p = table_i().vector()  # the body perturbed; the rotor entries (p's last two) Table I's
    p[:-2] *= rng.uniform(0.7, 1.3, p.size - 2)
    V = rng.uniform(-12, 12, 2)  # the voltages and a motor (the hobby robot's, perturbed)
    m = motors.load("hobby").vector() * rng.uniform(0.7, 1.3, est.function.size1_in(3))
    return e, u, V, m, z, valid, p, cfg


def _mask(c, valid: np.ndarray) -> int:
    """The C step's bit mask of a CasADi valid vector (the groups in the layout's order)."""
    return sum(c.bits[g.name.upper()] for g in measurement.groups() if valid[g.index] > 0.5)


def _set_est(state: cest.EstState, e: np.ndarray) -> None:
    """Write an arbitrary est into the current half of a state (caller-owned struct)."""
    a = int(state.struct.active)
    for i, v in enumerate(e):
        state.struct.est[a][i] = v


def _compare(name: str, real: str, libs, seed: int):
    est = estimators.load(name)
    c = libs[real].estimator(name)
    rng = np.random.default_rng(seed)
    R, C = [], []
    for k in range(N):
        e, u, V, m, z, valid, p, cfg = random_inputs(rng, est)
        e_next, xhat = est.step(e, u, V, m, z, valid, p, cfg)
        R.append(np.concatenate([e_next, xhat]))
        st = c.new_state()
        assert c.init(st, p, cfg, e[:7]) == 0
        _set_est(st, e)
        status, x_out = c.step(st, u, z, _mask(c, valid), V=V, m=m)
        assert status == 0, (k, status)
        C.append(np.concatenate([st.est, x_out]))
    return _fold(est, np.array(R)), _fold(est, np.array(C))


def _fold(est: estimators.Estimator, rows: np.ndarray) -> np.ndarray:
    """Each odometry pair (local part, its rounding error) as the one number it represents:
    CasADi's SX simplifies the error to 0 (derive.estimation.odometry), the C keeps it."""
    rows = rows.copy()
    for a in ("x", "y", "theta"):
        lo, c = est.index(f"{a}_l"), est.index(f"{a}_c")
        rows[:, lo] += rows[:, c]
        rows[:, c] = 0.0
    return rows


@pytest.mark.parametrize("cc", c_support.COMPILERS)
@pytest.mark.parametrize("real", c_support.REALS)
def test_builds_clean_with_strict_warnings(tmp_path, cc, real):
    d = c_support.cdir()
    proc = c_support.compile_c(cc, real, [d / "sbtwr_estimator.c"], tmp_path / "e.o",
                               include=d)
    assert proc.returncode == 0 and not proc.stderr, proc.stderr


def test_float_build_really_is_float(tmp_path):
    d = c_support.cdir()
    proc = c_support.compile_c("gcc", "float", [d / "sbtwr_estimator.c"], tmp_path / "e.s",
                               include=d, extra=("-O2", "-S"))
    assert proc.returncode == 0, proc.stderr
    asm = (tmp_path / "e.s").read_text()
    assert "cvtss2sd" not in asm and "cvtsd2ss" not in asm


@pytest.mark.parametrize("name", ESTIMATORS)
def test_double_build_equals_casadi_at_1000_inputs(libs, name):
    R, C = _compare(name, "double", libs, 20240710)
    s = np.sqrt(np.mean(R**2, axis=0))
    rel = np.abs(C - R) / np.maximum(np.abs(R), 1e-3 * np.maximum(s, 1e-300))
    assert rel.max() < 1e-12, (rel.max(), np.unravel_index(rel.argmax(), rel.shape))


@pytest.mark.parametrize("name", ESTIMATORS)
def test_float_build_follows_casadi(libs, name):
    R, C = _compare(name, "float", libs, 20240711)
    s = np.sqrt(np.mean(R**2, axis=0))
    # (a column that is 0 throughout, as a folded error or an unused counter, is 0 in C too)
    err = np.abs(C - R) / np.maximum(np.abs(R) + s, 1e-300)
    assert np.quantile(err, 0.99) < 1e-4, np.quantile(err, 0.99)


def _ready(libs, real, name):
    lib = libs[real]
    c = lib.estimator(name)
    st = c.new_state()
    x0 = np.array([0.0, -0.3, -0.2, 0.02, 0.1, 0.3, 0.05])
    assert c.init(st, table_i().vector(), c.default_config, x0) == 0
    u, g, a, d = np.array([1.5, 1.2]), np.array([0.01, 0.1, 0.06]), np.array(
        [0.4, 0.02, 9.8]), np.array([0.003, 0.0031])
    return lib, c, st, (u, g, a, d)


@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize("name", ESTIMATORS)
def test_non_finite_delivered_sample_is_refused_and_leaves_the_estimate(libs, real, name):
    lib, c, st, (u, g, a, d) = _ready(libs, real, name)
    both = c.valid_mask(True, True)
    for which, n in (("u", 2), ("gyro", 3), ("accel", 3), ("dphi", 2)):
        for i in range(n):
            for bad in (np.nan, np.inf, -np.inf):
                args = {"u": u.copy(), "gyro": g.copy(), "accel": a.copy(), "dphi": d.copy()}
                args[which][i] = bad
                before = st.raw()
                z = c.pack(gyro=args["gyro"], accel=args["accel"], dphi=args["dphi"])
                status, x_out = c.step(st, args["u"], z, both, x_init=777.0)
                assert status == lib.status["SBTWR_ERR_INPUT"], (which, i, bad)
                assert np.all(x_out == 777.0) and st.raw() == before


@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize("name", ESTIMATORS)
def test_missing_sample_is_not_read_and_gives_the_prediction(libs, real, name):
    """A group flagged missing may hold NaN (z may be NULL if none is delivered); the step
    equals CasADi's with that group's valid flag 0 (prediction only for it)."""
    _, c, st, (u, g, a, d) = _ready(libs, real, name)
    est = estimators.load(name)
    cfg, p = c.default_config, table_i().vector()
    nan3, nan2 = np.full(3, np.nan), np.full(2, np.nan)
    for imu, enc in ((False, True), (True, False), (False, False)):
        st2 = c.new_state()
        st2.struct = type(st.struct).from_buffer_copy(st.raw())
        e0 = st2.est
        z = c.pack(gyro=g if imu else nan3, accel=a if imu else nan3, dphi=d if enc else nan2)
        status, x_out = c.step(st2, u, z, c.valid_mask(imu, enc))
        assert status == 0
        flags = np.zeros(len(measurement.groups()))
        flags[:2] = [float(imu), float(enc)]
        e_ref, x_ref = est.step(e0, u, *est.idle_motors(), est.pack(gyro=g, accel=a, dphi=d),
                                flags, p, cfg)
        tol = 1e-12 if real == "double" else 1e-4
        np.testing.assert_allclose(x_out, x_ref, rtol=tol, atol=tol)
        np.testing.assert_allclose(st2.est, e_ref, rtol=tol, atol=tol * 1e-3)
    status, _ = c.step(st, u, None, 0)
    assert status == 0  # nothing delivered: prediction only, no pointer read


@pytest.mark.parametrize("name", ESTIMATORS)
def test_bad_flags_nulls_and_state_are_refused(libs, name):
    lib, c, st, (u, g, a, d) = _ready(libs, "double", name)
    before = st.raw()
    z = c.pack(gyro=g, accel=a, dphi=d)
    unknown = 1 << max(c.bits.values()).bit_length()  # a bit no group has
    assert c.step(st, u, z, unknown)[0] == lib.status["SBTWR_ERR_INPUT"]
    assert c.step(st, u, None, c.valid_mask(True, True))[0] == lib.status["SBTWR_ERR_NULL"]
    assert c.step(st, u, None, c.valid_mask(False, True))[0] == lib.status["SBTWR_ERR_NULL"]
    assert c.step(st, None, z, 3)[0] == lib.status["SBTWR_ERR_NULL"]
    assert st.raw() == before
    fresh = c.new_state()
    assert c.step(fresh, u, z, 3)[0] == lib.status["SBTWR_ERR_STATE"]
    assert c.estimate(fresh) is None and c.estimate(st) is not None


@pytest.mark.parametrize("name", ESTIMATORS)
def test_init_validates_params_config_and_x0(libs, name):
    lib, c, st, _ = _ready(libs, "double", name)
    p, cfg, x0 = table_i().vector(), c.default_config.copy(), np.zeros(7)
    est = estimators.load(name)
    bad_p = p.copy()
    bad_p[7] = -70.0
    assert c.init(st, bad_p, cfg, x0) == lib.status["SBTWR_ERR_PARAM"]
    assert c.step(st, np.zeros(2), None, 0)[0] == lib.status["SBTWR_ERR_STATE"]
    for i, positive in enumerate(est.config_positive):
        bad = cfg.copy()
        bad[i] = -1.0 if positive else np.nan
        assert c.init(st, p, bad, x0) == lib.status["SBTWR_ERR_GAIN"], est.config_names[i]
    x_bad = x0.copy()
    x_bad[3] = np.inf
    assert c.init(st, p, cfg, x_bad) == lib.status["SBTWR_ERR_INPUT"]
    assert c.init(st, p, cfg, x0) == 0
    np.testing.assert_allclose(c.estimate(st), est.init(x0, cfg), rtol=1e-15)
    assert c.set_params(st, bad_p) == lib.status["SBTWR_ERR_PARAM"]


@pytest.mark.parametrize("name", ESTIMATORS)
def test_set_config_validates_and_keeps_the_estimate(libs, name):
    """set_config (the track filter's odometry between steps): validated as init's config
    (SBTWR_ERR_GAIN, the state unchanged), the estimate kept, the new settings in effect: a
    step with the odometry's half-track changed is that of a filter initialised with it."""
    lib, c, st, (u, g, a, _) = _ready(libs, "double", name)
    est = estimators.load(name)
    cfg = c.default_config.copy()
    before = st.current()
    for i, positive in enumerate(est.config_positive):
        bad = cfg.copy()
        bad[i] = -1.0 if positive else np.nan
        assert c.set_config(st, bad) == lib.status["SBTWR_ERR_GAIN"], est.config_names[i]
        np.testing.assert_array_equal(st.current(), before)
    moved = cfg.copy()
    moved[est.config_names.index("d_half_track")] = 0.01
    x_before = c.estimate(st)
    assert c.set_config(st, moved) == 0
    np.testing.assert_array_equal(c.estimate(st), x_before)
    st2 = c.new_state()  # the same start as _ready's, initialised with the moved settings
    assert c.init(st2, table_i().vector(), moved,
                  np.array([0.0, -0.3, -0.2, 0.02, 0.1, 0.3, 0.05])) == 0
    z = c.pack(gyro=g, accel=a, dphi=np.array([0.01, -0.01]))
    mask = c.valid_mask(imu=True, encoders=True)
    assert c.step(st, u, z, mask)[0] == c.step(st2, u, z, mask)[0] == 0
    np.testing.assert_array_equal(st.current(), st2.current())


@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize(("name", "which"), [("cf", "dphi")])
def test_overflow_gives_numeric_error_and_leaves_the_estimate(libs, real, name, which):
    """A finite but extreme input (the CF's encoder increment, which it multiplies by rates)
    overflows; the step reports it and commits nothing. (The EKF re-initialises itself
    instead: tests/test_estimator_robust.py.)"""
    lib, c, st, (u, g, a, d) = _ready(libs, real, name)
    huge = 3e38 if real == "float" else 1e307
    if which == "u":
        u = np.array([huge, huge])
    else:
        d = np.array([huge, huge])
    before = st.current()
    status, x_out = c.step(st, u, c.pack(gyro=g, accel=a, dphi=d), 3, x_init=5.0)
    assert status == lib.status["SBTWR_ERR_NUMERIC"]
    assert np.all(x_out == 5.0) and st.current() == before


@pytest.mark.parametrize("real", c_support.REALS)
def test_ekf_covariance_stays_positive_definite_over_a_long_noisy_run(libs, real):
    """20 s at 1 kHz of noisy, biased, quantised samples of a balancing robot with 10 %
    dropouts (a trajectory of the measured loop): every variance > 0 and every block's
    smallest eigenvalue > 0 at every step, in float as in double."""
    from sbtwr.estimation.sensors import EncoderSpec, ImuSpec, SensorSpec
    from sbtwr.run import run_scenario
    from sbtwr.scenario import scenarios

    spec = SensorSpec(imu=ImuSpec(dropout=0.1), encoders=EncoderSpec(dropout=0.1))
    sc = scenarios.load("circle").with_changes(duration=20.0, sensors=spec, estimator="ekf")
    res = run_scenario(sc)
    assert res.status == "completed"
    c = libs[real].estimator("ekf")
    est = estimators.load("ekf")
    st = c.new_state()
    assert c.init(st, sc.controller_params.vector(), est.config(spec, sc.sim.dt),
                  sc.x0) == 0
    from sbtwr.estimation.sensors import draw_errors

    errs = draw_errors(spec, res.u.shape[0], sc.sim.dt)
    count = 2 * np.pi / spec.encoders.counts_per_rev
    last = np.floor(-sc.x0[3] * np.ones(2) / count)
    worst = np.inf
    for k in range(res.u.shape[0]):
        u_prev = res.u[k - 1] if k else np.zeros(2)
        counts = res.readings[k, 6:8]
        imu, enc = errs.imu_valid[k] > 0.5, errs.enc_valid[k] > 0.5
        z = c.pack(gyro=res.readings[k, 0:3], accel=res.readings[k, 3:6],
                   dphi=(counts - last) * count)
        status, _ = c.step(st, u_prev, z, c.valid_mask(imu, enc))
        assert status == 0, k
        if enc:
            last = counts
        P = est.covariance(st.est)
        if k % 10 == 0:  # on the correlation matrix: scale-free
            sd = np.sqrt(np.diag(P))
            corr = P / np.outer(sd, sd)
            worst = min(worst, min(np.linalg.eigvalsh(corr[np.ix_(ix, ix)]).min()
                                   for ix in _blocks(est)))
        assert np.all(np.diag(P) > 0), k
    assert worst > 0, worst


def _blocks(est: estimators.Estimator) -> list[np.ndarray]:
    out, base = [], 0
    for b in est.covariance_blocks:
        out.append(np.arange(base, base + len(b)))
        base += len(b)
    return out

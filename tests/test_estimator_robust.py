"""An estimator that survives a glitch (issue #20 item 4), in the closed loop: CasADi's
compiled loop and the C SIL loop in float and double, with glitches injected into the run's
sensor errors; and the EKF's re-initialisation on a corrupted state, in C and in CasADi.

Targets: one `accel = {1e30, 0, 9.81}` or one `gyro_y = 1000 rad/s` sample -> the tilt estimate
is within 0.05 rad of the truth 0.1 s later (here: it never leaves it, the sample is out of
range); a 5 ms burst of gyro_y = 30 rad/s (within the gyro's range) after convergence -> the
tilt error stays < 0.05 rad (the innovation gate rejects it); an indefinite covariance (every
variance positive) or a step that overflows -> SBTWR_REINIT and the tilt recovered within
0.1 s.
"""

from __future__ import annotations

import c_support
import numpy as np
import pytest
from sbtwr.control import controllers
from sbtwr.estimation import estimators, measurement
from sbtwr.estimation.sensors import SensorErrors, draw_errors
from sbtwr.host_c import estimators as cest
from sbtwr.host_c.sil import SilLoop
from sbtwr.robot.params import table_i
from sbtwr.run import gains_for, sensing_for
from sbtwr.scenario import scenarios
from sbtwr.sim.loop import ClosedLoop

T_GLITCH = 1.5  # s, after the filter has converged
GYRO_Y, ACCEL_X = 1, 3  # columns of the sensor error table (SensorErrors)


def _run(loop: str, errors: SensorErrors):
    sc = scenarios.load("line_sensors").with_changes(duration=2.5)
    kind = "smc"
    ctl = controllers.load(kind)
    args = (sc.x0, sc.reference_samples(), sc.plant_schedule(),
            sc.controller_params.vector(), gains_for(sc, kind), None)
    if loop == "casadi":
        return ClosedLoop(ctl, sc.sim, sensing_for(sc)).run(*args, errors=errors)
    return SilLoop(kind, sc.sim, real=loop, sensing=sensing_for(sc)).run(*args, errors=errors)


def _glitched(column: int, value: float, periods: int, absolute: bool) -> SensorErrors:
    """The scenario's errors with ``periods`` samples from T_GLITCH on changed: ``value``
    added to the error (``absolute``: the reading becomes about ``value``)."""
    sc = scenarios.load("line_sensors").with_changes(duration=2.5)
    n = round(sc.duration / sc.sim.dt)
    table = draw_errors(sc.sensors, n, sc.sim.dt).table.copy()
    k = round(T_GLITCH / sc.sim.dt)
    table[k:k + periods, column] = value if absolute else table[k:k + periods, column] + value
    return SensorErrors(table)


LOOPS = [pytest.param("casadi"),
         pytest.param("double", marks=pytest.mark.tools("cc")),
         pytest.param("float", marks=pytest.mark.tools("cc"))]
GLITCHES = {  # (column, value, periods, the reading is the value rather than offset by it)
    "accel_1e30": (ACCEL_X, 1e30, 1, True),
    "gyro_1000": (GYRO_Y, 1000.0, 1, False),
    "gyro_burst_30": (GYRO_Y, 30.0, 5, False),
}


@pytest.mark.parametrize("loop", LOOPS)
@pytest.mark.parametrize("glitch", list(GLITCHES))
def test_a_glitch_leaves_the_tilt_estimate_within_5_cm_rad(loop, glitch):
    """The loop runs on, the tilt error stays < 0.05 rad from the glitch on and is back under
    the error before the glitch 0.1 s after it; the glitch was counted as rejected and the
    filter did not need to re-initialise."""
    res = _run(loop, _glitched(*GLITCHES[glitch]))
    assert res.status == "completed"
    t = res.t[:-1]
    err = np.abs(res.xhat[:, 3] - res.x[:-1, 3])
    before = err[(t > T_GLITCH - 0.5) & (t < T_GLITCH)].max()
    assert err[t >= T_GLITCH].max() < 0.05, err[t >= T_GLITCH].max()
    assert err[t >= T_GLITCH + 0.1].max() < max(2 * before, 0.01)
    names = res.est_names
    assert res.est[-1, names.index("n_rejected")] >= 1
    assert res.est[-1, names.index("n_resets")] == 0


@pytest.mark.parametrize("loop", LOOPS)
def test_without_a_glitch_nothing_is_rejected_or_reset(loop):
    """The gates are wide enough for a consistent filter: the default sensors' run rejects
    (almost) nothing and never re-initialises, so the glitch tests above see the glitch."""
    sc = scenarios.load("line_sensors").with_changes(duration=2.5)
    n = round(sc.duration / sc.sim.dt)
    res = _run(loop, draw_errors(sc.sensors, n, sc.sim.dt))
    names = res.est_names
    assert res.est[-1, names.index("n_rejected")] <= 2
    assert res.est[-1, names.index("n_resets")] == 0


# -- the re-initialisation, on the estimator alone --------------------------------------------

def _samples(alpha: float, k: int, count: float) -> tuple[np.ndarray, ...]:
    """A robot standing still at tilt ``alpha``: the torque and z (gyro 0, accel g along the
    body's tilt, no encoder increment); k is unused (the samples are constant)."""
    g = 9.81
    accel = np.array([-g * np.sin(alpha), 0.0, g * np.cos(alpha)])
    return np.zeros(2), estimators.load("ekf").pack(accel=accel)


def _step(est: estimators.Estimator, e, u, z, p, cfg):
    """The CasADi step without motors, every group delivered that does not read them."""
    valid = np.array([0.0 if g.motors else 1.0 for g in measurement.groups()])
    return est.step(e, u, *est.idle_motors(), z, valid, p, cfg)


def _indefinite(est: estimators.Estimator, e: np.ndarray) -> np.ndarray:
    """``e`` with its pitch block made indefinite while every variance stays positive: the
    covariance of alpha and omega_alpha twice the geometric mean of their variances."""
    e = e.copy()
    i, j = (est.index(f"P_{a}_{a}") for a in ("alpha", "omega_alpha"))
    e[est.index("P_alpha_omega_alpha")] = 2.0 * np.sqrt(e[i] * e[j])
    return e


def _converged(est: estimators.Estimator, cfg: np.ndarray, alpha: float) -> np.ndarray:
    p = table_i().vector()
    e = est.init(np.array([0, 0, 0, alpha, 0, 0, 0.0]), cfg)
    for k in range(500):
        u, z = _samples(alpha, k, 0.0)
        e, _ = _step(est, e, u, z, p, cfg)
    return e


def test_casadi_ekf_reinitialises_on_an_indefinite_covariance():
    est = estimators.load("ekf")
    cfg = est.config()
    p = table_i().vector()
    e = _converged(est, cfg, 0.05)
    cov = est.covariance(_indefinite(est, e))
    assert np.all(np.diag(cov) > 0) and np.linalg.eigvalsh(cov).min() < 0  # what it tests
    e_next, xhat = _step(est, _indefinite(est, e), *_samples(0.05, 0, 0.0), p, cfg)
    assert e_next[est.index("n_resets")] == e[est.index("n_resets")] + 1
    assert np.linalg.eigvalsh(est.covariance(e_next)).min() > 0
    assert abs(xhat[3] - 0.05) < 0.05


def test_casadi_ekf_reinitialises_after_reject_limit_steps_in_a_row():
    """A sample the gate rejects step after step (an accelerometer that reads 3 g forward)
    re-initialises the filter after reject_limit steps, and only then."""
    est = estimators.load("ekf")
    cfg = est.config()
    p = table_i().vector()
    limit = int(cfg[est.config_names.index("reject_limit")])
    e = _converged(est, cfg, 0.0)
    u, z = _samples(0.0, 0, 0.0)
    z[measurement.entry("accel").slice.start] += 30.0  # accel_x reads 3 g forward
    for k in range(1, limit + 1):
        e, _ = _step(est, e, u, z, p, cfg)
        assert e[est.index("n_resets")] == (1 if k == limit else 0), k
    assert e[est.index("reject_run")] == 0


@pytest.fixture(scope="module")
def libs():
    c_support.cdir()
    return {real: cest.library(real) for real in c_support.REALS}


def _c_converged(libs, real: str, alpha: float):
    lib = libs[real]
    c = lib.estimator("ekf")
    st = c.new_state()
    assert c.init(st, table_i().vector(), c.default_config,
                  np.array([0, 0, 0, alpha, 0, 0, 0.0])) == 0
    for k in range(500):
        status, _ = c.step(st, *_samples(alpha, k, 0.0), c.valid_mask(True, True))
        assert status == lib.status["SBTWR_OK"]
    return lib, c, st


def _set_est(st: cest.EstState, e: np.ndarray) -> None:
    a = int(st.struct.active)
    for i, v in enumerate(e):
        st.struct.est[a][i] = v


def _recovers(lib, c, st, alpha: float, first: int) -> None:
    """The step returned ``first`` (SBTWR_REINIT); the next 100 ms are SBTWR_OK and the tilt
    is within 0.05 rad at their end."""
    assert first == lib.status["SBTWR_REINIT"]
    x = None
    for k in range(100):
        status, x = c.step(st, *_samples(alpha, k, 0.0), c.valid_mask(True, True))
        assert status == lib.status["SBTWR_OK"], k
    assert abs(x[3] - alpha) < 0.05


@pytest.mark.tools("cc")
@pytest.mark.parametrize("real", c_support.REALS)
def test_c_ekf_reinitialises_on_an_indefinite_covariance(libs, real):
    lib, c, st = _c_converged(libs, real, 0.05)
    est = estimators.load("ekf")
    _set_est(st, _indefinite(est, st.est))
    status, x = c.step(st, *_samples(0.05, 0, 0.0), c.valid_mask(True, True))
    assert np.all(np.isfinite(x))
    assert st.est[est.index("n_resets")] == 1
    _recovers(lib, c, st, 0.05, status)


@pytest.mark.tools("cc")
@pytest.mark.parametrize("real", c_support.REALS)
def test_c_ekf_reinitialises_when_its_step_overflows(libs, real):
    """A finite but extreme torque overflows the model inside the step: the C step falls back
    on ekf_reset (the state it commits is the re-initialised one), never a lock-up."""
    lib, c, st = _c_converged(libs, real, -0.03)
    huge = 3e38 if real == "float" else 1e307
    _, z = _samples(-0.03, 0, 0.0)
    status, x = c.step(st, np.array([huge, huge]), z, c.valid_mask(True, True))
    assert np.all(np.isfinite(x)) and abs(x[3] + 0.03) < 0.05
    _recovers(lib, c, st, -0.03, status)

"""The extended Kalman filter (``derive/estimation/filters.py``'s docstring), derived: the
prediction, the registry's gated updates (``measurements``), the health test and the
re-initialisation (``robust``), the float-exact odometry (``odometry``).

Health and recovery (issue #20 item 4): a step's result is kept if every pivot of each
covariance block's L D L^T is > 0 (positive definite), the filter's states are finite and
fewer than ``reject_limit`` steps in a row had a rejected sample (a gate or a range check);
otherwise the step re-initialises the filter (``_reset``): alpha from the accelerometer's tilt
atan2(-(accel_x - b_ax), accel_z) (the static specific force g [-sin alpha, 0, cos alpha],
``derive.model.sensor_models``), omega_alpha and omega from the gyro less its biases, v from
the encoders' mean increment, R (mean dphi / dt + omega_alpha); the biases are kept (they
change slowly and a failed step never committed them), d_tau = 0, the residuals and the
covariance as at init; the odometry continues. A sample the re-initialisation needs but does
not have (the IMU missing or out of range, the encoders missing) keeps the previous value of
what it would give. ``n_resets`` counts the re-initialisations, ``n_rejected`` the rejected
scalar updates (out of range or gated), ``reject_run`` the steps in a row with a rejection.
``ekf_reset`` is the re-initialisation on its own: the C step runs it when the generated step
itself fails (a NaN or an overflow inside it).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..codegen.program import Arg, Out, Program
from ..functions import compact_model
from ..model import symbols as s
from ..model.forms import Model
from ..model.sensor_models import SensorModel
from . import odometry
from .common import (
    SOURCE,
    X0,
    Estimator,
    forward_derivatives,
    settings,
    step_args,
    total_derivative,
)
from .measurements import GATE_SETTINGS, MEASUREMENTS, SAMPLES, Context, valid_of, z_of
from .robust import LIMIT, Steps, flag, gated_update, in_range, ldl_pivots

EKF_FILTER = ("alpha", "omega_alpha", "v", "e_m", "b_y", "d_tau", "b_ax", "omega", "e_d", "b_z")
#: The covariance's blocks (indices into EKF_FILTER): pitch and forward motion, yaw.
EKF_BLOCKS = ((0, 1, 2, 3, 4, 5, 6), (7, 8, 9))
BLOCK_NAMES = ("pitch", "yaw")
#: The diagnostics in est (module docstring).
COUNTERS = ("n_rejected", "reject_run", "n_resets")
SETTINGS: tuple[s.Gain, ...] = (*s.EKF_SETTINGS, *GATE_SETTINGS)

_e_m, _e_d, _b_y, _b_z, _b_x, _d_tau, _b_ax = sp.symbols("e_m e_d b_y b_z b_x d_tau b_ax",
                                                        real=True)
FILT: tuple[sp.Symbol, ...] = (s.alpha, s.omega_alpha, s.v, _e_m, _b_y, _d_tau, _b_ax,
                               s.omega, _e_d, _b_z)
BIASES = ("e_m", "e_d", "b_y", "b_z", "d_tau", "b_ax", "b_x")  # est's order after x
COUNTER_SYMBOLS = tuple(sp.Symbol(n, real=True) for n in COUNTERS)


@dataclass(frozen=True)
class _Layout:
    """The EKF's state est: means, then the covariance's stored entries."""

    pairs: tuple[tuple[int, int], ...]
    P: dict[tuple[int, int], sp.Symbol]
    est: Arg
    n_means: int

    @staticmethod
    def build() -> _Layout:
        n = len(EKF_FILTER)
        block = {i: b for b, members in enumerate(EKF_BLOCKS) for i in members}
        pairs = tuple((i, j) for i in range(n) for j in range(i, n) if block[i] == block[j])
        P_syms = {(i, j): sp.Symbol(f"P_{EKF_FILTER[i]}_{EKF_FILTER[j]}", real=True)
                  for i, j in pairs}
        sym = dict(zip(EKF_FILTER, FILT, strict=True)) | {"b_x": _b_x}
        means = (*s.STATE, *(sym[b] for b in BIASES), *odometry.SYMBOLS, *COUNTER_SYMBOLS)
        est = Arg("est", (*means, *(P_syms[k] for k in pairs)),
                  "EKF state: " + ", ".join(map(str, means)) +
                  ", then P's blocks (upper triangles, row by row)")
        return _Layout(pairs, P_syms, est, len(means))


@dataclass
class _Samples:
    """The step's samples after the range checks: each z entry's checked values (name ->
    components) and the 0/1 flag of each range check (its full-scale setting -> flag)."""

    z: dict[str, list[sp.Expr]]
    ok: dict[str, sp.Expr]

    @staticmethod
    def check(st: Steps, cfg: dict[str, sp.Symbol]) -> _Samples:
        z: dict[str, list[sp.Expr]] = {}
        ok: dict[str, sp.Expr] = {}
        for x in SAMPLES:
            if x.full_scale is None:
                z[x.name] = list(x.symbols)
                continue
            ok[x.full_scale], z[x.name] = in_range(st, x.name, x.symbols, cfg[x.full_scale],
                                                   valid_of(x.group))
        return _Samples(z, ok)

    def delivered(self, full_scale: str | None, group: str) -> sp.Expr:
        """1 if the group is delivered and (with a range) its sample in range, else 0."""
        return valid_of(group) if full_scale is None else self.ok[full_scale]

    @property
    def gyro(self) -> list[sp.Expr]:
        return self.z["gyro"]

    @property
    def accel(self) -> list[sp.Expr]:
        return self.z["accel"]

    @property
    def gyro_ok(self) -> sp.Expr:
        return self.ok["gyro_range"]

    @property
    def accel_ok(self) -> sp.Expr:
        return self.ok["accel_range"]


def _half(e: sp.Expr) -> sp.Basic:
    return e > sp.Rational(1, 2)


def _shift(n: int) -> list[sp.Expr]:
    """What the encoder increments subtract from the residuals (nothing if they are missing)."""
    dphi_r, dphi_l = z_of("dphi")
    valid_enc = valid_of("encoders")
    shift = [sp.Integer(0)] * n
    shift[EKF_FILTER.index("e_m")] = sp.Piecewise(((dphi_r + dphi_l) / 2, _half(valid_enc)),
                                                  (0, True))
    shift[EKF_FILTER.index("e_d")] = sp.Piecewise(((dphi_r - dphi_l) / 2, _half(valid_enc)),
                                                  (0, True))
    return shift


def _predict(st: Steps, model: Model, sensors: SensorModel, cfg: dict[str, sp.Symbol],
             lay: _Layout):
    """The model at the previous estimate, the prediction s_pred and P_pred = F P F^T + Q
    over the stored entries, F = I + dt df/ds (forward mode through the model's steps).
    Returns (s_pred, P_pred, J, acc)."""
    dt, n = cfg["dt"], len(EKF_FILTER)
    cm = compact_model(model)
    st.items += list(cm.steps)
    # the torque at the wheels: the commanded one plus the estimated disturbance on each
    nu_dot = cm.f2 + cm.g2 * (sp.Matrix(s.INPUT) + sp.Matrix([_d_tau, _d_tau]))
    acc = (s.omega_alpha_dot, s.v_dot, s.omega_dot)
    st.items += [(acc[i], sp.expand(nu_dot[i])) for i in range(3)]
    wrt = [s.alpha, s.omega_alpha, s.v, s.omega, _d_tau]  # what the model depends on
    dsteps, deriv = forward_derivatives(st.items, wrt, "f")
    st.items += dsteps
    rel = odometry.encoder_rates(sensors.wheel_rates_relative)
    rates = {s.alpha: s.omega_alpha, s.omega_alpha: acc[0], s.v: acc[1], s.omega: acc[2],
             _e_m: sp.expand((rel[0] + rel[1]) / 2), _e_d: sp.expand((rel[0] - rel[1]) / 2)}
    f_s = [rates.get(sym, sp.Integer(0)) for sym in FILT]
    J = [[total_derivative(f_s[i], FILT[k], deriv) if FILT[k] in wrt else sp.Integer(0)
          for k in range(n)] for i in range(n)]
    shift = _shift(n)
    s_pred = [st.add(f"pred_{EKF_FILTER[i]}", FILT[i] + dt * f_s[i] - shift[i])
              for i in range(n)]

    def Pf(i: int, j: int) -> sp.Expr:
        return lay.P.get((min(i, j), max(i, j)), sp.Integer(0))

    M = {(i, j): st.add(f"JP_{i}_{j}", sp.Add(*(J[i][k] * Pf(k, j) for k in range(n)
                                                if J[i][k] != 0)))
         for i in range(n) for j in range(n)}
    noise = {"omega_alpha": cfg["q_pitch"], "v": cfg["q_speed"], "omega": cfg["q_yaw"],
             "e_m": cfg["q_slip"], "e_d": cfg["q_slip"], "b_y": cfg["q_bias"],
             "b_z": cfg["q_bias"], "d_tau": cfg["q_dist"], "b_ax": cfg["q_accel_bias"]}
    P_pred = {}
    for i, j in lay.pairs:  # F P F^T + Q over the stored entries (F's zeros drop out)
        jpj = sp.Add(*(M[(i, k)] * J[j][k] for k in range(n) if J[j][k] != 0))
        e = Pf(i, j) + dt * (M[(i, j)] + M[(j, i)]) + dt**2 * jpj
        if i == j and EKF_FILTER[i] in noise:
            e += noise[EKF_FILTER[i]] ** 2 * dt
        P_pred[(i, j)] = st.add(f"Ppred_{i}_{j}", e)
    return s_pred, P_pred, J, acc


def _update(st: Steps, sensors: SensorModel, cfg: dict[str, sp.Symbol], smp: _Samples,
            s_pred: list[sp.Expr], P_pred: dict, J: list[list[sp.Expr]],
            acc: tuple[sp.Symbol, ...]):
    """The registry's measurements as gated sequential scalar updates, each linearised at the
    prediction (rows dh/ds within its block, nu_dot's dependence through J; the other block's
    entries are dropped with the covariance between the blocks). Returns (s, P, rejected,
    accepted): the counts of this step's rejected and accepted updates."""
    n = len(EKF_FILTER)
    block = {i: b for b, members in enumerate(EKF_BLOCKS) for i in members}
    at_pred = dict(zip(FILT, s_pred, strict=True))
    ctx = Context(sensors, cfg, {k: tuple(v) for k, v in smp.z.items()},
                  dict(zip(EKF_FILTER, FILT, strict=True)))
    s_cur, P_cur = list(s_pred), dict(P_pred)
    rejected, accepted = [], []
    for m in MEASUREMENTS:
        z, h, r = m.model(ctx)
        b = BLOCK_NAMES.index(m.block)
        row = []
        for k in range(n):
            d = sp.Integer(0)
            if block[k] == b:
                d = sp.diff(h, FILT[k]) + sp.Add(*(sp.diff(h, acc[i]) * J[1 + i][k]
                                                   for i in range(3)))
            row.append(st.add(f"H_{m.name}_{k}", sp.expand(d).xreplace(at_pred)))
        h_lin = st.add(f"h_{m.name}", h.xreplace(at_pred))
        got = smp.delivered(m.full_scale, m.group)
        s_cur, P_cur, ok = gated_update(st, m.name, s_cur, s_pred, P_cur, row, z, h_lin, r,
                                        got, cfg[f"gate_{m.name}"])
        # delivered (in range, for a group with a range) but not accepted: gated
        rejected.append(got - ok)
        accepted.append(ok)
    # a sample out of range is a rejection of each of its updates as well
    for m in MEASUREMENTS:
        if m.full_scale is not None:
            rejected.append(valid_of(m.group) - smp.delivered(m.full_scale, m.group))
    return (s_cur, P_cur, st.add("n_rejected_step", sp.Add(*rejected)),
            st.add("n_accepted_step", sp.Add(*accepted)))


def _reset(st: Steps, cfg: dict[str, sp.Symbol], smp: _Samples) -> list[sp.Expr]:
    """The filter's states (EKF_FILTER's order) re-initialised from the samples (module
    docstring)."""
    dphi_r, dphi_l = z_of("dphi")
    g_ok, a_ok, enc = _half(smp.gyro_ok), _half(smp.accel_ok), _half(valid_of("encoders"))
    tilt = sp.atan2(-(smp.accel[0] - _b_ax), smp.accel[2])
    alpha = st.add("reset_alpha", sp.Piecewise((tilt, a_ok), (s.alpha, True)))
    rate = st.add("reset_omega_alpha",
                  sp.Piecewise((smp.gyro[1] - _b_y, g_ok), (s.omega_alpha, True)))
    yaw = sp.Piecewise(((smp.gyro[2] - _b_z) / sp.cos(alpha), g_ok), (s.omega, True))
    # the mean wheel rate relative to the body is v / R - omega_alpha (derive.model.mechanics)
    v = sp.Piecewise((s.R * ((dphi_r + dphi_l) / (2 * cfg["dt"]) + rate), enc), (s.v, True))
    vals = {"alpha": alpha, "omega_alpha": rate, "v": v, "omega": yaw,
            "e_m": cfg["enc_resolution"] / 2, "e_d": sp.Integer(0), "b_y": _b_y, "b_z": _b_z,
            "d_tau": sp.Integer(0), "b_ax": _b_ax}
    return [st.add(f"reset_{k}", sp.sympify(vals[k])) for k in EKF_FILTER]


def _initial_covariance(cfg: dict[str, sp.Symbol], lay: _Layout) -> dict:
    r_enc = cfg["enc_resolution"] ** 2 / 24
    sig0 = {"alpha": cfg["sigma0_alpha"], "omega_alpha": cfg["sigma0_rate"],
            "v": cfg["sigma0_speed"], "omega": cfg["sigma0_rate"], "e_m": sp.sqrt(r_enc),
            "e_d": sp.sqrt(r_enc), "b_y": cfg["sigma0_bias"], "b_z": cfg["sigma0_bias"],
            "d_tau": cfg["sigma0_dist"], "b_ax": cfg["sigma0_accel_bias"]}
    return {(i, j): (sig0[EKF_FILTER[i]] ** 2 if i == j else sp.Integer(0))
            for i, j in lay.pairs}


def _finish(st: Steps, means: list[sp.Expr], bx: sp.Expr, counters: list[sp.Expr],
            P_new: dict, lay: _Layout) -> list[sp.Expr]:
    """est_next from the filter's new states (EKF_FILTER's order): the odometry from the
    increments of the estimated wheel angles (measured increment + change of the residual)
    and of alpha, then the biases, the odometry's parts, the counters, P."""
    fin = dict(zip(EKF_FILTER, means, strict=True))
    shift = _shift(len(EKF_FILTER))
    dw_m = shift[EKF_FILTER.index("e_m")] + fin["e_m"] - _e_m
    dw_d = shift[EKF_FILTER.index("e_d")] + fin["e_d"] - _e_d
    pose, parts = odometry.step(st, dw_m + dw_d, dw_m - dw_d, fin["alpha"] - s.alpha)
    return [*pose, *(fin[k] for k in ("alpha", "omega_alpha", "v", "omega")),
            *(fin[k] for k in BIASES[:-1]), bx, *parts, *counters,
            *(P_new[k] for k in lay.pairs)]


def _bx(st: Steps, cfg: dict[str, sp.Symbol], smp: _Samples, alpha: sp.Expr,
        omega: sp.Expr) -> sp.Expr:
    # the roll gyro's bias: gyro_x = -omega sin(alpha) + b_x, low-passed (module docstring)
    new = _b_x + cfg["dt"] / cfg["tau_bias_x"] * (smp.gyro[0] + omega * sp.sin(alpha) - _b_x)
    return st.add("bx_next", sp.Piecewise((new, _half(smp.gyro_ok)), (_b_x, True)))


def _program(name: str, lay: _Layout, cfg_arg: Arg, st: Steps, est_next: list[sp.Expr],
             doc: str, title: str) -> Program:
    return Program(
        name, step_args(lay.est, cfg_arg),
        (Out("est_next", sp.Matrix(est_next), "the EKF state after the step"),
         Out("xhat", sp.Matrix(est_next[:7]),
             "estimate [x, y, theta, alpha, omega_alpha, v, omega]")),
        tuple(st.items), doc=doc, source=f"{SOURCE}/ekf.py", title=title)


def _step(model: Model, sensors: SensorModel, cfg: dict[str, sp.Symbol], lay: _Layout,
          cfg_arg: Arg) -> Program:
    st = Steps()
    smp = _Samples.check(st, cfg)
    s_pred, P_pred, J, acc = _predict(st, model, sensors, cfg, lay)
    s_upd, P_upd, rejected, accepted = _update(st, sensors, cfg, smp, s_pred, P_pred, J, acc)
    n_rej, run, n_res = COUNTER_SYMBOLS
    run_next = st.add("reject_run_next", sp.Piecewise((run + 1, _half(rejected)),
                                                      (0, _half(accepted)), (run, True)))
    pivots = [d for b, members in enumerate(EKF_BLOCKS)
              for d in ldl_pivots(st, BLOCK_NAMES[b], P_upd, members)]
    size = st.add("filter_size", sp.Add(*(sp.Abs(v) for v in s_upd)))
    healthy = st.add("healthy", flag(sp.And(*(d > 0 for d in pivots), size < LIMIT,
                                            run_next < cfg["reject_limit"])))
    s_rst = _reset(st, cfg, smp)
    P0 = _initial_covariance(cfg, lay)
    means = [st.add(f"fin_{k}", sp.Piecewise((u, _half(healthy)), (r, True)))
             for k, u, r in zip(EKF_FILTER, s_upd, s_rst, strict=True)]
    P_fin = {k: sp.Piecewise((P_upd[k], _half(healthy)), (P0[k], True)) for k in lay.pairs}
    fin = dict(zip(EKF_FILTER, means, strict=True))
    counters = [n_rej + rejected, run_next * healthy, n_res + 1 - healthy]
    est_next = _finish(st, means, _bx(st, cfg, smp, fin["alpha"], fin["omega"]), counters,
                       P_fin, lay)
    return _program("ekf", lay, cfg_arg, st, est_next,
                    "extended Kalman filter on the derived model, sensors and odometry",
                    "extended Kalman filter (derived model, IMU, encoders)")


def _reset_program(cfg: dict[str, sp.Symbol], lay: _Layout, cfg_arg: Arg) -> Program:
    st = Steps()
    smp = _Samples.check(st, cfg)
    means = _reset(st, cfg, smp)
    fin = dict(zip(EKF_FILTER, means, strict=True))
    n_rej, _, n_res = COUNTER_SYMBOLS
    est_next = _finish(st, means, _bx(st, cfg, smp, fin["alpha"], fin["omega"]),
                       [n_rej, sp.Integer(0), n_res + 1], _initial_covariance(cfg, lay), lay)
    return _program("ekf_reset", lay, cfg_arg, st, est_next,
                    "the EKF re-initialised from the samples (the step's recovery)",
                    "EKF re-initialisation")


def ekf(model: Model, sensors: SensorModel) -> Estimator:
    """The extended Kalman filter (module docstring), derived."""
    cfg = settings(SETTINGS)
    lay = _Layout.build()
    cfg_arg = Arg("config", tuple(cfg.values()), "EKF settings (estimators.json 'config')")
    step = _step(model, sensors, cfg, lay, cfg_arg)
    P0 = _initial_covariance(cfg, lay)
    init_est = [*X0.symbols, cfg["enc_resolution"] / 2, 0, 0, 0, 0, 0, 0,
                *odometry.initial(*X0.symbols[:3]), 0, 0, 0, *(P0[k] for k in lay.pairs)]
    init = Program(
        "ekf_init", (X0, cfg_arg),
        (Out("est", sp.Matrix(init_est), "the EKF state at x0 with the initial covariance"),),
        doc="initial EKF state", source=f"{SOURCE}/ekf.py", title="EKF initial state")
    cov = tuple(tuple(EKF_FILTER[i] for i in members) for members in EKF_BLOCKS)
    registry = tuple({"name": m.name, "group": m.group, "block": m.block,
                      "noise": list(m.noise), "full_scale": m.full_scale,
                      "gate": f"gate_{m.name}"} for m in MEASUREMENTS)
    return Estimator(step, init, tuple(map(str, lay.est.symbols)), SETTINGS, cov,
                     lay.n_means,
                     "extended Kalman filter: derived model, gyro, accelerometer, encoders; "
                     "gated updates, re-initialisation; odometry for x, y, theta",
                     reset=_reset_program(cfg, lay, cfg_arg), measurements=registry)

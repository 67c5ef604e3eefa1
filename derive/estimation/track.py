"""The track width from the gyro: a small second filter beside the EKF (derived).

The gyro's yaw rate against the encoders' difference determines b / R: by the rolling
constraint (derive/model/mechanics.py, derive/model/wheels.py) the heading turns by

    dtheta = (R_r dphi_r - R_l dphi_l) / (2 b),   R_r = R (1 + e),   R_l = R (1 - e)

(R the mean radius, e = (R_r - R_l) / (R_r + R_l) the radii's asymmetry, dphi the absolute
wheel angles' increments) and the gyro measures gyro_z = omega cos(alpha) + b_z
(derive/model/sensor_models.py). Over a window of T seconds the gyro's integral is therefore

    G = cos(alpha_mean) R ((1 + e) dphi_r - (1 - e) dphi_l) / (2 b) + b_z T + noise,

one scalar measurement of the states s = [b, e, b_z]: the effective half-track, the asymmetry
(the right/left ratio is (1 + e) / (1 - e)) and the yaw gyro's bias, each a random walk. A
straight run sees e / b (and b_z), turns see 1 / b, standing still b_z. The mean radius R is
not observable here (the scale: ``sbtwr calibrate distance``); b is the half-track on p's R.

An extended Kalman filter on s: prediction P + Q T (the states are constant but for their
random walks), then the update linearised at the prediction in the Joseph form (derived
entry by entry; only the upper triangle of P is stored). Noise of G: the gyro's white noise
over T (density^2 T) and the encoders' quantisation of the difference (two counts' variance,
count^2 / 6, through R / (2 b)).

    track(est[9], dphi[2], yaw[1], alpha[1], p[13], config[C]) -> (est_next[9], track[3])
    track_init(s0[3], config[C]) -> (est[9])

est = [b, e, b_z, P's upper triangle row by row]; track = [b, ratio R_r / R_l, b_z].
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..codegen.program import Arg, Out, Program
from ..functions import P
from ..model import symbols as s

SOURCE = "derive/estimation/track.py (track_programs)"

STATES = ("b", "e", "b_z")
b_h, e_h, bz_h = sp.symbols("bhat ehat bzhat", real=True)
_S = (b_h, e_h, bz_h)
_PAIRS = tuple((i, j) for i in range(3) for j in range(i, 3))
_P = {k: sp.Symbol(f"P_{STATES[k[0]]}_{STATES[k[1]]}", real=True) for k in _PAIRS}


@dataclass(frozen=True)
class Setting:
    """One entry of the track filter's config: name, default, unit, what it is."""

    name: str
    default: float
    unit: str
    doc: str

    @property
    def symbol(self) -> sp.Symbol:
        # every setting is a window, a noise density or a standard deviation: > 0 (the C
        # unit's track and track_init refuse config entries <= 0: SBTWR_ERR_PARAM)
        return sp.Symbol(f"trk_{self.name}", positive=True)


SETTINGS: tuple[Setting, ...] = (
    Setting("window", 0.05, "s", "the window T one measurement integrates over"),
    Setting("gyro_noise", 8.7e-5, "rad/s/sqrt(Hz)", "gyro white-noise density (MPU-6050)"),
    Setting("enc_resolution", 3.0679615757712823e-3, "rad", "one encoder count"),
    Setting("q_b", 1e-6, "m/sqrt(s)", "random-walk density of the effective half-track"),
    Setting("q_e", 1e-6, "1/sqrt(s)", "random-walk density of the radii's asymmetry"),
    Setting("q_bias", 1e-4, "rad/s/sqrt(s)", "random-walk density of the yaw gyro's bias"),
    Setting("sigma0_b", 0.01, "m", "initial standard deviation of b"),
    Setting("sigma0_e", 0.01, "1", "initial standard deviation of e"),
    Setting("sigma0_bias", 0.02, "rad/s", "initial standard deviation of the bias"),
)
_CFG = {st.name: st.symbol for st in SETTINGS}

EST = Arg("est", (*_S, *(_P[k] for k in _PAIRS)),
          "track filter state: b, e, b_z, then P's upper triangle row by row")
DPHI = Arg("dphi", sp.symbols("dphiabs_r dphiabs_l", real=True),
           "absolute wheel angle increments over the window [dphi_r, dphi_l] (rad): the "
           "encoders' increments plus the tilt's")
YAW = Arg("yaw", (sp.Symbol("G_z", real=True),),
          "the gyro's yaw integral over the window, sum of gyro_z dt (rad)")
ALPHA = Arg("alpha", (sp.Symbol("alpha_mean", real=True),), "mean tilt over the window (rad)")
S0 = Arg("s0", sp.symbols("b0 e0 bz0", real=True), "initial [b, e, b_z] (m, 1, rad/s)")
CONFIG = Arg("config", tuple(_CFG.values()), "track filter settings (track.json 'config')")


def _update(h: sp.Expr, z: sp.Expr, r: sp.Expr, Pp: dict[tuple[int, int], sp.Expr]
            ) -> tuple[list[tuple[sp.Symbol, sp.Expr]], list[sp.Expr], dict]:
    """One scalar EKF update of s (Joseph form, derived): steps, s+ and P+ (upper)."""
    def Pf(i: int, j: int) -> sp.Expr:
        return Pp[(min(i, j), max(i, j))]

    H = [sp.diff(h, x) for x in _S]
    names = [sp.Symbol(f"trk_H{i}", real=True) for i in range(3)]
    PH = [sp.Symbol(f"trk_PH{i}", real=True) for i in range(3)]
    S_, y = sp.symbols("trk_S trk_y", real=True)
    K = [sp.Symbol(f"trk_K{i}", real=True) for i in range(3)]
    steps = [*zip(names, H, strict=True),
             *((PH[i], sp.Add(*(Pf(i, k) * names[k] for k in range(3)))) for i in range(3)),
             (S_, sp.Add(*(names[i] * PH[i] for i in range(3))) + r),
             (y, z - h), *((K[i], PH[i] / S_) for i in range(3))]
    s_new = [_S[i] + K[i] * y for i in range(3)]
    # (I - K H) P (I - K H)^T + K r K^T = P - K PH^T - PH K^T + K S K^T
    P_new = {(i, j): Pf(i, j) - K[i] * PH[j] - PH[i] * K[j] + K[i] * S_ * K[j]
             for (i, j) in _PAIRS}
    return steps, s_new, P_new


def track_programs() -> list[Program]:
    """``track`` and ``track_init`` (module docstring)."""
    T = _CFG["window"]
    dr, dl = DPHI.symbols
    (G,), (a,) = YAW.symbols, ALPHA.symbols
    # G's model (module docstring), derived from the rolling constraint and the gyro model
    h = sp.cos(a) * s.R * ((1 + e_h) * dr - (1 - e_h) * dl) / (2 * b_h) + bz_h * T
    noise = {0: _CFG["q_b"], 1: _CFG["q_e"], 2: _CFG["q_bias"]}
    Pp = {(i, j): _P[(i, j)] + (noise[i] ** 2 * T if i == j else 0) for (i, j) in _PAIRS}
    q = _CFG["enc_resolution"]
    r = _CFG["gyro_noise"] ** 2 * T + (s.R / (2 * b_h)) ** 2 * q**2 / 6
    steps, s_new, P_new = _update(h, G, r, Pp)
    est_next = sp.Matrix([*s_new, *(P_new[k] for k in _PAIRS)])
    out = sp.Matrix([s_new[0], (1 + s_new[1]) / (1 - s_new[1]), s_new[2]])
    step = Program(
        "track", (EST, DPHI, YAW, ALPHA, P, CONFIG),
        (Out("est_next", est_next, "the track filter's state after the window"),
         Out("track", out, "[b (m), R_right / R_left, b_z (rad/s)]")),
        tuple(steps), doc="the effective half-track and the radius ratio from the gyro",
        source=SOURCE, title="track width from the gyro")
    sig0 = (_CFG["sigma0_b"], _CFG["sigma0_e"], _CFG["sigma0_bias"])
    init = Program(
        "track_init", (S0, CONFIG),
        (Out("est", sp.Matrix([*S0.symbols, *((sig0[i] ** 2 if i == j else 0)
                                              for i, j in _PAIRS)]),
             "the track filter's initial state"),),
        doc="initial track filter state", source=SOURCE, title="track filter initial state")
    return [step, init]


def track_payload() -> dict[str, object]:
    """``generated/track.json``: the state's and the config's layouts."""
    return {
        "signature": f"track(est[{len(EST.symbols)}], dphi[2], yaw[1], alpha[1], "
                     f"p[{len(s.PARAMS)}], config[{len(SETTINGS)}]) -> "
                     f"(est_next[{len(EST.symbols)}], track[3])",
        "est": [str(x) for x in EST.symbols],
        "states": list(STATES),
        "config": [{"index": i, "name": st.name, "default": st.default, "unit": st.unit,
                    "doc": st.doc} for i, st in enumerate(SETTINGS)],
    }

"""Grey-box fit of a sensor log by multiple shooting on the generated model (``model``).

The estimation rows are cut into segments (``select_segments``: the most excited windows),
each segment into shooting intervals of ``interval_rows`` rows; the unknowns are the free
entries of q (scaled: q = q_prior + scale * delta) and the state at the start of every
interval (tilt, speeds, currents, wheel angles: nothing unmeasured is assumed). The objective
is the output error: the sum over rows and channels of ((y_measured - y_model) / sigma)^2, the
model's readings simulated from each interval's start state under the logged drive; the
intervals join by equality constraints (continuity). CasADi's ``nlpsol`` with IPOPT solves it
with exact derivatives of the composed generated functions.

Output error, not equation error (the issue's measured pitfalls): the Coulomb friction's stick
phases, the encoders' quantisation and their differentiated noise need no masking when the
model simulates them; the intervals are short enough that the unstable plant stays near the
data (20 ms: the tilt mode's time constant is about 50 ms on the hobby robot).
"""

from __future__ import annotations

import functools
import math
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..core import cbuild
from .model import CHANNELS, Model


@dataclass(frozen=True)
class Segment:
    """Rows [start, stop) of the log fitted as one multiple-shooting segment."""

    start: int
    stop: int


@dataclass(frozen=True)
class Problem:
    """What a fit needs, in arrays.

    ``Y`` (n, n_channels) the measured readings (NaN: missing), ``U`` (n, 2) the drive of each
    row, ``sigma`` (n_channels,) the channels' standard deviations (inf: not used), ``q0``
    (n_q,) the prior, ``free`` indices of q to fit, ``scale`` (n_free,) their scales,
    ``lower``/``upper`` (n_free,) bounds on q, ``S0`` a function giving initial states of rows.
    """

    model: Model
    Y: np.ndarray
    U: np.ndarray
    sigma: np.ndarray
    q0: np.ndarray
    free: tuple[int, ...]
    scale: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    S0: np.ndarray  # (n, n_s) initial guess of the state at every row
    interval_rows: int = 20
    #: rows of A with A q >= 0 that must hold (physical inequalities among q's entries)
    inequalities: np.ndarray | None = None


@dataclass
class FitResult:
    """The optimum: ``q`` (n_q,), ``delta`` (n_free,), the node states, the weighted
    residuals ``r`` (flat), the per-channel residuals, IPOPT's status and the cost."""

    q: np.ndarray
    delta: np.ndarray
    nodes: list[np.ndarray]
    status: str
    cost: float
    seconds: float
    iterations: int
    residuals: np.ndarray  # (n_rows_fitted, n_channels) y_measured - y_model (NaN: unused)
    cov_delta: np.ndarray  # (n_free, n_free) covariance of delta, unit-weight (sigma) scale
    chi2_dof: float  # residual variance factor: r'r / (N - dof)
    n_residuals: int
    segments: list[Segment] = field(default_factory=list)

    @property
    def cov_q(self) -> np.ndarray:
        """Covariance of the free entries of q, scaled by the residual variance."""
        return self.cov_delta * self.chi2_dof


def _segment_data(pb: Problem, seg: Segment) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """(intervals, U blocks (2, n_int (M+1)), Y (n_ch, n_int M), W (n_ch, n_int M))."""
    M = pb.interval_rows
    n_int = (seg.stop - seg.start) // M
    blocks, ys, ws = [], [], []
    for j in range(n_int):
        a = seg.start + j * M
        before = pb.U[a - 1] if a > 0 else pb.U[a]
        blocks.append(np.vstack([before, pb.U[a:a + M]]).T)
        y = pb.Y[a:a + M].T
        w = np.where(np.isfinite(y), 1.0 / pb.sigma[:, None], 0.0)
        ys.append(np.where(np.isfinite(y), y, 0.0))
        ws.append(w)
    return n_int, np.hstack(blocks), np.hstack(ys), np.hstack(ws)


def build(pb: Problem, segments: Sequence[Segment]) -> tuple[dict, dict, list[int], ca.Function]:
    """The NLP (x, f, g), its variable bounds and initial guess, the node counts per segment
    and the weighted residual function r(x)."""
    m = pb.model
    n_free, n_s, M = len(pb.free), m.n_s, pb.interval_rows
    delta = ca.MX.sym("delta", n_free)
    sel = np.zeros((m.n_q, n_free))
    for j, i in enumerate(pb.free):
        sel[i, j] = pb.scale[j]
    q = ca.DM(pb.q0) + ca.mtimes(ca.DM(sel), delta)
    F = interval_function(m, M)
    xs, res, gs, x0, counts = [delta], [], [], [np.zeros(n_free)], []
    for k, seg in enumerate(segments):
        n_int, U, Y, W = _segment_data(pb, seg)
        S = ca.MX.sym(f"S{k}", n_s, n_int)
        s_end, Yp = F.map(n_int, "thread", 2)(S, ca.DM(U), ca.repmat(q, 1, n_int))
        res.append(ca.vec(ca.DM(W) * (Yp - ca.DM(Y))))
        if n_int > 1:
            gs.append(ca.vec(s_end[:, :-1] - S[:, 1:]))
        xs.append(ca.vec(S))
        x0.append(pb.S0[seg.start:seg.start + n_int * M:M].T.ravel(order="F"))
        counts.append(n_int)
    x = ca.vertcat(*xs)
    # the prior, weakly: delta ~ N(0, PRIOR_SPREAD^2), so an entry the log cannot determine
    # stays near its prior instead of wandering to a bound (and the problem stays regular)
    r = ca.vertcat(*res, delta / PRIOR_SPREAD)
    g = ca.vertcat(*gs)
    n_eq = g.shape[0]
    if pb.inequalities is not None and len(pb.inequalities):
        g = ca.vertcat(g, ca.mtimes(ca.DM(pb.inequalities), q))
    lo = np.full(x.shape[0], -np.inf)
    hi = np.full(x.shape[0], np.inf)
    q_free = pb.q0[list(pb.free)]
    lo[:n_free] = (pb.lower - q_free) / pb.scale
    hi[:n_free] = (pb.upper - q_free) / pb.scale
    nlp = {"x": x, "f": 0.5 * ca.dot(r, r), "g": g, "r": r}
    ubg = np.r_[np.zeros(n_eq), np.full(g.shape[0] - n_eq, np.inf)]
    lbg = np.zeros(g.shape[0])
    if g.shape[0] > n_eq:  # a margin of 1e-6 of the terms: IPOPT's tolerance stays inside
        lbg[n_eq:] = INEQUALITY_MARGIN * (np.abs(pb.inequalities) @ np.abs(pb.q0))
    start = {"x0": np.concatenate(x0), "lbx": lo, "ubx": hi, "lbg": lbg, "ubg": ubg}
    return nlp, start, counts, ca.Function("r", [x], [r, g[:n_eq]])


def solve(pb: Problem, segments: Sequence[Segment], *, max_iter: int = 200,
          verbose: bool = False, covariance: bool = True) -> FitResult:
    """Fit ``pb`` on ``segments`` with IPOPT; the covariance from the linearised problem
    (``covariance``; without it, a state-only fit, NaN)."""
    t0 = time.perf_counter()
    nlp, start, counts, rfun = build(pb, segments)
    opts = {"ipopt.max_iter": max_iter, "ipopt.tol": 1e-8,
            "ipopt.print_level": 5 if verbose else 0, "print_time": verbose,
            "ipopt.sb": "yes", "ipopt.mu_strategy": "adaptive"}
    opts["hess_lag"] = _gauss_newton(nlp)
    solver = ca.nlpsol("identify", "ipopt", {k: nlp[k] for k in ("x", "f", "g")}, opts)
    sol = solver(**start)
    stats = solver.stats()
    xo = np.asarray(sol["x"]).ravel()
    n_free = len(pb.free)
    # IPOPT may end a hair outside a bound (its bound relaxation): back onto it
    q_free = pb.q0[list(pb.free)]
    delta = np.clip(xo[:n_free], (pb.lower - q_free) / pb.scale, (pb.upper - q_free) / pb.scale)
    q = pb.q0.copy()
    q[list(pb.free)] += pb.scale * delta
    if covariance:
        cov, chi2, n_r = _covariance(rfun, xo, n_free)
    else:
        cov, chi2, n_r = np.full((n_free, n_free), np.nan), np.nan, 0
    nodes, k = [], n_free
    for n_int in counts:
        nodes.append(xo[k:k + n_int * pb.model.n_s].reshape(n_int, pb.model.n_s))
        k += n_int * pb.model.n_s
    return FitResult(q=q, delta=delta, nodes=nodes, status=str(stats["return_status"]),
                     cost=float(sol["f"]), seconds=time.perf_counter() - t0,
                     iterations=int(stats["iter_count"]),
                     residuals=_residuals(pb, segments, q, nodes), cov_delta=cov,
                     chi2_dof=chi2, n_residuals=n_r, segments=list(segments))


@functools.cache
def _compiled_row(model: Model) -> ca.Function:
    """``model.row`` and its Jacobian as compiled C, loaded with ``casadi.external``."""
    row = model.row
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("identify_row.c")
        cg.add(row)
        cg.add(row.jacobian())
        cg.generate(tmp + "/")
        text = Path(tmp, "identify_row.c").read_text()
    lib = cbuild.build_shared({"identify_row.c": text}, "identify_row",
                              flags=("-O1", "-fPIC", "-shared", "-std=c99"))
    return ca.external(row.name(), str(lib))


def _gauss_newton(nlp: dict) -> ca.Function:
    """IPOPT's Hessian of the Lagrangian replaced by the Gauss-Newton matrix lam_f J'J of the
    weighted residuals (J their Jacobian; the constraints' curvature left out): the second
    derivatives of the model cost the most and vanish at a zero-residual fit. IPOPT still
    solves the problem (its line search and barrier); only its Hessian is approximated."""
    x = nlp["x"]
    r = nlp["r"]
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", nlp["g"].shape[0])
    J = ca.jacobian(r, x)
    H = ca.triu(lam_f * ca.mtimes(J.T, J))
    return ca.Function("hess_lag", [x, ca.MX.sym("p", 0), lam_f, lam_g], [H],
                       ["x", "p", "lam:f", "lam:g"], ["hess:gamma:x:x"])


@functools.cache
def interval_function(model: Model, rows: int) -> ca.Function:
    """One shooting interval (``Model.interval``'s signature). With a host compiler: the
    generated row function and its Jacobian as C (CasADi's code generator, compiled by
    ``core.cbuild``, cached by content), chained ``rows`` times in an MX graph (about 5x
    faster than the VM); without one, ``Model.interval`` in CasADi's VM."""
    try:
        cbuild.host_compiler()
    except cbuild.CompileError:
        return model.interval(rows)
    ext = _compiled_row(model)
    s0, q = ca.MX.sym("s0", model.n_s), ca.MX.sym("q", model.n_q)
    U = ca.MX.sym("U", 2, rows + 1)
    s, ys = s0, []
    for j in range(rows):
        s, y = ext(s, U[:, j], U[:, j + 1], q)
        ys.append(y)
    return ca.Function("interval", [s0, U, q], [s, ca.horzcat(*ys)],
                       ["s0", "U", "q"], ["s_end", "Y"])


#: Physical inequalities hold with this relative margin (``build``).
INEQUALITY_MARGIN = 1e-6
#: The prior's spread in units of each entry's scale (100 %: a prior 30-50 % off is well
#: inside it); its information, 1 / PRIOR_SPREAD^2 per entry, is negligible beside a log's
#: for what the log determines.
PRIOR_SPREAD = 1.0


def information(cov_delta: np.ndarray) -> np.ndarray:
    """The Fisher information of delta (unit weights) the log alone gives: the posterior's
    less the prior's."""
    return np.linalg.inv(cov_delta) - np.eye(cov_delta.shape[0]) / PRIOR_SPREAD ** 2


def covariance_at(rfun: ca.Function, x: np.ndarray, n_free: int) -> np.ndarray:
    """The covariance of delta (unit weights) expected at the point ``x`` of the NLP (the
    true states and the prior's values): what ``sbtwr excite`` scores designs by."""
    return _covariance(rfun, x, n_free, per_channel=False)[0]


def _covariance(rfun: ca.Function, xo: np.ndarray, n_free: int, per_channel: bool = True
                ) -> tuple[np.ndarray, float, int]:
    """Covariance of delta from the linearised constrained least squares: the delta block of
    the inverse of the KKT matrix [[J'J, C'], [C, 0]] (J the weighted residuals' Jacobian, C
    the continuity constraints'), and the residual variance factor r'r / (N - dof).

    With ``per_channel``, each channel's rows of J are first divided by the square root of
    its own variance factor times its correlation time (``channel_factors``): the residuals
    of a channel are neither of the assumed variance nor white (the encoders' quantisation
    error is correlated while a wheel turns slowly), and treating them as white would make
    the intervals too narrow; the factor returned is then 1."""
    x = ca.MX.sym("x", xo.size)
    r, g = rfun(x)
    jac = ca.Function("jacobians", [x], [ca.jacobian(r, x), ca.jacobian(g, x), r])
    J, C, rv = (v for v in jac(xo))
    J, C = _sparse(J), _sparse(C)
    rv = np.asarray(rv).ravel()[:-n_free or None]  # the data's residuals, not the prior's
    n_r = int(np.count_nonzero(J[:rv.size].getnnz(axis=1)))
    if per_channel:
        f = channel_factors(rv, len(CHANNELS))
        rows = np.r_[np.tile(1.0 / np.sqrt(f), rv.size // len(CHANNELS)), np.ones(n_free)]
        J = sp.diags(rows) @ J
    n_x, n_g = xo.size, C.shape[0]
    K = sp.bmat([[J.T @ J, C.T], [C, None]], format="csc")  # J holds the prior's rows
    rhs = np.zeros((n_x + n_g, n_free))
    rhs[:n_free, :n_free] = np.eye(n_free)
    try:
        sol = spla.splu(K).solve(rhs)
        cov = sol[:n_free, :n_free]
    except RuntimeError:  # singular: some direction is not determined at all
        cov = np.full((n_free, n_free), np.inf)
    dof = max(1, n_r - (n_x - n_g))
    chi2 = 1.0 if per_channel else float(rv @ rv) / dof
    return 0.5 * (cov + cov.T), chi2, n_r


#: Lags summed for a channel's correlation time (``channel_factors``), at most.
MAX_LAG = 200


def channel_factors(rv: np.ndarray, n_ch: int) -> np.ndarray:
    """Per channel: mean(r^2) (the variance factor of its weighted residuals) times its
    correlation time 1 + 2 sum_k rho(k), summed over the lags until rho first drops below
    0.05 (the effective number of independent samples is N over it), at least 1."""
    out = np.ones(n_ch)
    for c in range(n_ch):
        z = rv[c::n_ch]
        z = z[z != 0.0]  # weight 0: missing samples, unused channels
        if z.size < 10:
            continue
        var = float(np.mean(z ** 2))
        zc = z - z.mean()
        denom = float(zc @ zc)
        tau = 1.0
        for k in range(1, min(MAX_LAG, z.size // 4)):
            rho = float(zc[k:] @ zc[:-k]) / denom
            if rho < 0.05:
                break
            tau += 2.0 * rho
        # never trusted beyond its stated noise: a channel fitted below it (a noise-free
        # simulated current) would otherwise make the intervals as narrow as the model bias
        out[c] = max(var * tau, 1.0)
    return out


def _sparse(m: ca.DM) -> sp.csc_matrix:
    m = ca.DM(m)
    colind, row = m.sparsity().get_ccs()
    return sp.csc_matrix((np.asarray(m.nonzeros()), row, colind), shape=m.shape)


def _residuals(pb: Problem, segments: Sequence[Segment], q: np.ndarray,
               nodes: list[np.ndarray]) -> np.ndarray:
    """y_measured - y_model on every fitted row (rows of all segments, in order)."""
    F = interval_function(pb.model, pb.interval_rows)
    out = []
    for seg, S in zip(segments, nodes, strict=True):
        n_int, U, _, _ = _segment_data(pb, seg)
        _, Yp = F.map(n_int)(S.T, U, ca.repmat(ca.DM(q), 1, n_int))
        rows = slice(seg.start, seg.start + n_int * pb.interval_rows)
        out.append(pb.Y[rows] - np.asarray(Yp).T)
    return np.vstack(out) if out else np.zeros((0, len(CHANNELS)))


def select_segments(score: np.ndarray, rows: range, seconds: float, count: int, dt: float
                    ) -> list[Segment]:
    """The ``count`` non-overlapping windows of ``seconds`` within ``rows`` with the highest
    summed ``score`` (per-row excitation), in time order."""
    n = max(1, round(seconds / dt))
    lo, hi = rows.start + 1, rows.stop  # row 0 has no drive before it
    if hi - lo < n:
        return []
    csum = np.concatenate([[0.0], np.cumsum(score[lo:hi])])
    window = csum[n:] - csum[:-n]
    chosen: list[Segment] = []
    order = np.argsort(window)[::-1]
    for i in order:
        a = lo + int(i)
        if all(a + n <= s.start or a >= s.stop for s in chosen):
            chosen.append(Segment(a, a + n))
            if len(chosen) == count:
                break
    return sorted(chosen, key=lambda s: s.start)


def count_intervals(seconds: float, dt: float, interval_rows: int) -> int:
    """Shooting intervals of a segment of ``seconds``."""
    return max(1, math.floor(round(seconds / dt) / interval_rows))

"""What keeps a derived estimator alive through a glitch (issue #20 item 4), as expressions.

* ``in_range``: a sample group's full-scale check. A component beyond the range (a saturated
  or corrupted sample: ``accel = {1e30, 0, 9.81}``) makes the whole group missing for this
  step, and the sample is replaced by zeros before anything reads it, so no arithmetic on it
  can overflow (in float 1e30^2 is infinite).
* ``gated_update``: a sequential scalar update with an innovation gate (chi-squared test with
  one degree of freedom): accepted if delivered and y^2 <= gate S. A rejected update applies a
  zero gain, which leaves the state and covariance exactly as they were (s + 0 y = s,
  P - 0 c - c 0 = P for finite y, c).
* ``ldl_pivots``: the pivots of P = L D L^T of a covariance block. P is positive definite if and
  only if every pivot is > 0 (Sylvester; the pivots are ratios of leading principal minors), so
  this catches an indefinite covariance whose variances are all positive (issue #20: min
  eigenvalue -4e277 after a burst in double); a NaN pivot fails the test as well.
* ``limit``: a bound far beyond any physical value and below float's overflow, for the test
  that the filter's states are finite (a NaN or an infinity fails the comparison).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import sympy as sp

#: Far beyond any physical value of a filter state, below float's overflow (3.4e38).
LIMIT = sp.Float(1e15)


class Steps:
    """An ordered list of assignments with fresh, readable symbols."""

    def __init__(self) -> None:
        self.items: list[tuple[sp.Symbol, sp.Expr]] = []

    def add(self, name: str, expr: sp.Expr) -> sp.Expr:
        """``name := expr``; returns the symbol (or the expression itself if it is atomic)."""
        if expr.is_Atom:
            return expr
        sym = sp.Symbol(name, real=True)
        self.items.append((sym, expr))
        return sym


def flag(cond: sp.Basic) -> sp.Expr:
    """1 where ``cond`` holds, else 0."""
    return sp.Piecewise((sp.Integer(1), cond), (sp.Integer(0), True))


def in_range(st: Steps, tag: str, sample: Sequence[sp.Expr], full_scale: sp.Expr,
             delivered: sp.Expr) -> tuple[sp.Expr, list[sp.Expr]]:
    """(ok, checked sample): ok = 1 if the group is delivered (``delivered`` > 1/2) and every
    component is within +-full_scale, else 0; the checked sample is the sample where ok, else
    zeros (module docstring)."""
    cond = sp.And(delivered > sp.Rational(1, 2),
                  *(sp.Abs(v) <= full_scale for v in sample))
    ok = st.add(f"{tag}_ok", flag(cond))
    out = [st.add(f"{tag}_checked_{i}", sp.Piecewise((v, ok > sp.Rational(1, 2)),
                                                      (sp.Integer(0), True)))
           for i, v in enumerate(sample)]
    return ok, out


def gated_update(st: Steps, tag: str, s_cur: list[sp.Expr], s_lin: list[sp.Expr],
                 Pm: Mapping[tuple[int, int], sp.Expr], H: list[sp.Expr], z: sp.Expr,
                 h_lin: sp.Expr, r: sp.Expr, delivered: sp.Expr, gate: sp.Expr
                 ) -> tuple[list[sp.Expr], dict[tuple[int, int], sp.Expr], sp.Expr]:
    """One scalar measurement z = h(s) + noise (variance r), h linearised at s_lin:
    h(s) ~ h_lin + H (s - s_lin), in the Joseph form P+ = P - K c^T - c K^T with
    c = P h^T - (S/2) K (``derive.estimation.filters``' docstring), gated (module docstring).

    Pm holds the stored entries (i <= j) of P; an entry it lacks is structurally zero and
    stays so. Returns (s_new, P_new, accepted), accepted 1 or 0."""
    n = len(s_cur)
    nz = [k for k in range(n) if H[k] != 0]

    def P(i: int, j: int) -> sp.Expr:
        return Pm.get((min(i, j), max(i, j)), sp.Integer(0))

    pht = [st.add(f"PHt_{tag}_{i}", sp.Add(*(P(i, k) * H[k] for k in nz))) for i in range(n)]
    S = st.add(f"S_{tag}", sp.Add(*(H[k] * pht[k] for k in nz)) + r)
    y = st.add(f"y_{tag}", z - h_lin - sp.Add(*(H[k] * (s_cur[k] - s_lin[k]) for k in nz)))
    ok = st.add(f"ok_{tag}", flag(sp.And(delivered > sp.Rational(1, 2), y**2 <= gate * S)))
    inv_s = st.add(f"invS_{tag}", ok / S)  # a rejected update has zero gain
    K = [st.add(f"K_{tag}_{i}", pht[i] * inv_s) for i in range(n)]
    c = [st.add(f"c_{tag}_{i}", pht[i] - sp.Rational(1, 2) * S * K[i]) for i in range(n)]
    s_new = [st.add(f"s_{tag}_{i}", s_cur[i] + K[i] * y) for i in range(n)]
    P_new = {(i, j): st.add(f"P_{tag}_{i}_{j}", P(i, j) - K[i] * c[j] - c[i] * K[j])
             for (i, j) in Pm}
    return s_new, P_new, ok


def ldl_pivots(st: Steps, tag: str, Pm: Mapping[tuple[int, int], sp.Expr],
               members: Sequence[int]) -> list[sp.Expr]:
    """The pivots D of the block ``members`` of P = L D L^T (module docstring):
    D_j = P_jj - sum_{k<j} L_jk^2 D_k, L_ij = (P_ij - sum_{k<j} L_ik L_jk D_k) / D_j."""
    m = len(members)
    L: dict[tuple[int, int], sp.Expr] = {}
    D: list[sp.Expr] = []

    def P(a: int, b: int) -> sp.Expr:
        i, j = members[a], members[b]
        return Pm[(min(i, j), max(i, j))]

    for j in range(m):
        d = P(j, j) - sp.Add(*(L[(j, k)] ** 2 * D[k] for k in range(j)))
        D.append(st.add(f"ldl_{tag}_d{j}", d))
        if j == m - 1:
            break
        inv = st.add(f"ldl_{tag}_inv{j}", 1 / D[j])
        for i in range(j + 1, m):
            e = P(i, j) - sp.Add(*(L[(i, k)] * L[(j, k)] * D[k] for k in range(j)))
            L[(i, j)] = st.add(f"ldl_{tag}_l{i}_{j}", e * inv)
    return D

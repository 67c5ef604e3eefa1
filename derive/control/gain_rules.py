"""Relations between the controllers' gains that their sign constraints cannot express.

Each is validated by the generated C init (``SBTWR_ERR_GAIN``, ``<prefix>_gain_check`` names
the gain) and by the runtime (``sbtwr.control.gain_rules``, from ``controllers.json``), so neither
accepts gains with which every step would fail or the law would degenerate:

* the projection box of the FBFN widths must not be empty: width_min <= width_max
  (``derive.control.fbfn.network_steps``);
* r1 and r2 not both 0: S1 = r1 S_v + r2 S_alpha (``derive.control.sliding``) would vanish and
  with it Delta_p, so the C_theta law would command nothing (0 / eps_delta^2);
* regularisation floors, which depend on the precision: a regularised reciprocal
  d / (d^2 + eps^2) (``derive.control.kinematic.reg_inv``) at d = 0 is 0 / eps^2, so eps^power
  (power: how often the denominator multiplies itself, 2 here) must be a normal number of the
  evaluating precision, or the denominator underflows to 0 and the step returns
  SBTWR_ERR_NUMERIC where d = 0: eps_delta (1/Delta_p, power 2). The floor is FLT_MIN^(1/2) =
  1.1e-19 in float, DBL_MIN^(1/2) = 1.5e-154 in double. (The kinematic law of
  ``derive.control.kinematic`` has no regularisation left; the earlier (15) had two, eps_e3_floor
  and eps_den, each power 4 through the rate of phi3, and a float eps_e3_floor of 1e-20 made
  every zero-error step fail.)
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp

from ..codegen.program import Relation
from ..model import symbols as s

RELATIONS: tuple[Relation, ...] = (
    Relation("le", (s.width_min, s.width_max),
             "the projection box of the FBFN widths would be empty"),
    Relation("not_all_zero", (s.r1, s.r2),
             "S1 = r1 S_v + r2 S_alpha and Delta_p would vanish: C_theta would command nothing"),
    Relation("floor", (s.eps_delta,),
             "1/Delta_p -> Delta_p/(Delta_p^2 + eps_delta^2) must not underflow at Delta_p = 0",
             power=2),
)

#: The smallest normal number of each precision the generated code evaluates in.
REAL_MIN: dict[str, float] = {"float": float(np.finfo(np.float32).tiny),
                              "double": sys.float_info.min}


def for_symbols(symbols: Sequence[sp.Symbol]) -> tuple[Relation, ...]:
    """The relations among ``symbols`` (a controller's gains)."""
    have = set(symbols)
    return tuple(r for r in RELATIONS if set(r.symbols) <= have)


def payload_for(gains: Sequence[s.Gain]) -> list[dict[str, Any]]:
    """The JSON form of the relations among ``gains`` (a controller's gain vector), for
    controllers.json: what the runtime checks (``sbtwr.control.gain_rules``)."""
    symbols = [g.symbol for g in gains]
    return payload(for_symbols(symbols), [g.name for g in gains], symbols)


def payload(relations: Sequence[Relation], names: Sequence[str],
            symbols: Sequence[sp.Symbol]) -> list[dict[str, Any]]:
    """JSON form: kind, gain names and indices, the floor per precision, why."""
    index = {sym: i for i, sym in enumerate(symbols)}
    out = []
    for r in relations:
        entry: dict[str, Any] = {"kind": r.kind, "gains": [names[index[x]] for x in r.symbols],
                                 "indices": [index[x] for x in r.symbols], "why": r.why}
        if r.kind == "floor":
            entry["power"] = r.power
            entry["floor"] = {real: r.floor(m) for real, m in REAL_MIN.items()}
        out.append(entry)
    return out

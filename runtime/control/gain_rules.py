"""Relations between gains beyond their signs, as generated (``controllers.json``
``gain_rules``, from ``derive/control/gain_rules.py``): the same rules the generated C init
checks, so the runtime refuses what the C would (``SBTWR_ERR_GAIN``).

Kinds: ``le`` (gains[0] <= gains[1]), ``not_all_zero``, ``floor`` (gains[0] >= floor of the
precision, here the CasADi functions' double unless ``real`` says otherwise).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..core import artifacts


def violations(rules: list[dict[str, Any]], values: Mapping[str, float],
               real: str = "double") -> list[str]:
    """One message per rule of ``rules`` that ``values`` (gain name -> value) break."""
    out = []
    for r in rules:
        names = r["gains"]
        v = [values[n] for n in names]
        if r["kind"] == "le" and not v[0] <= v[1]:
            out.append(f"{names[0]} = {v[0]!r} must be <= {names[1]} = {v[1]!r} ({r['why']})")
        elif r["kind"] == "not_all_zero" and all(x == 0 for x in v):
            out.append(f"{' and '.join(names)} must not all be 0 ({r['why']})")
        elif r["kind"] == "floor" and not v[0] >= r["floor"][real]:
            out.append(f"{names[0]} = {v[0]!r} must be >= {r['floor'][real]!r} in {real} "
                       f"({r['why']})")
    return out


def check(controller: str, values: Mapping[str, float], real: str = "double") -> list[str]:
    """``violations`` for the generated controller ``controller`` ("smc", "fbfn", ...); a
    controller controllers.json does not list (a test's variant) has no relations."""
    spec = artifacts.load_json("controllers.json").get(controller, {})
    return violations(spec.get("gain_rules", []), values, real)

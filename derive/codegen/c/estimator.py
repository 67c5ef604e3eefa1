"""The "estimator" kind of the C target: render contexts of state estimators and their manifest.

An estimator unit lists step Programs with the signature

    <name>(est[E], u[2], gyro[3], accel[3], dphi[2], valid[2], p[13], config[C])
        -> (est_next[E], xhat[7])

each with its ``<name>_init(x0[7], config[C]) -> (est[E])`` among the Programs. The C API
(``templates/c/estimator.{h,c}.j2``) keeps est in a caller-owned, double-buffered state; its
config entries carry units and sign constraints from ``derive.model.symbols`` (like gains). The
entries of est are named by their symbols; a covariance is the trailing block of symbols
``P_<a>_<b>`` (upper triangle, row by row, as ``derive.estimation.filters`` lays it out), and the
step
checks that every variance ``P_<a>_<a>`` stays > 0.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp

from ..program import Program
from .config import CConfig, CUnit
from .lower import CBody, lower
from .render import (
    Entry,
    SymbolInfo,
    common_context,
    entries,
    environment,
    macro,
    program_source,
    program_title,
    render,
)

STEP_ARGS = ("est", "u", "gyro", "accel", "dphi", "valid", "p", "config")
STEP_OUTS = ("est_next", "xhat")
INIT_ARGS = ("x0", "config")
INIT_OUTS = ("est",)
#: Bits of the step's ``valid`` argument (C macros ``SBTWR_SAMPLE_*``).
SAMPLE_BITS = (("IMU", 1, "gyro and accel hold a new sample"),
               ("ENCODERS", 2, "dphi holds the encoder increments since the last delivered one"))


@dataclass(frozen=True)
class EstimatorSpec:
    """One estimator as the templates see it."""

    name: str
    prefix: str
    upper: str
    title: str
    source: str
    doc: str
    n_est: int
    est: tuple[Entry, ...]  # the entries before the covariance (named macros)
    config: tuple[Entry, ...]
    cov_offset: int
    cov_states: tuple[str, ...]
    cov_diagonal: tuple[int, ...]  # indices in est of the variances
    body: CBody
    init_body: CBody
    magic: str

    @property
    def ops(self) -> int:
        return self.body.ops

    @property
    def n_cov(self) -> int:
        return len(self.cov_states)

    @property
    def symbols(self) -> tuple[str, ...]:
        """Every external symbol of the estimator (the ABI guard renames them)."""
        names = ("default_config", "init", "set_params", "step", "estimate")
        return tuple(f"{self.prefix}_{n}" for n in names)


def _check(program: Program, args: tuple[str, ...], outs: tuple[str, ...]) -> None:
    got_a = tuple(a.name for a in program.args)
    got_o = tuple(o.name for o in program.outs)
    if got_a != args or got_o != outs:
        raise ValueError(f"Program {program.name!r} is not an estimator step/init: arguments "
                         f"{got_a}, outputs {got_o}; want {args} -> {outs}")


def _covariance(names: Sequence[str]) -> tuple[int, tuple[str, ...], tuple[int, ...]]:
    """(offset, states, indices of the variances) of the trailing block of ``P_<a>_<b>``
    entries: the variances are the entries whose name is ``P_<a>_<a>``."""
    first = next((i for i, n in enumerate(names) if n.startswith("P_")), len(names))
    if any(not n.startswith("P_") for n in names[first:]):
        raise ValueError("the covariance entries P_* must come last in est")
    states, diag = [], []
    for k in range(first, len(names)):
        body = names[k][2:]
        half = (len(body) - 1) // 2
        if len(body) % 2 == 1 and body[:half] == body[half + 1:] and body[half] == "_":
            states.append(body[:half])
            diag.append(k)
    return first, tuple(states), tuple(diag)


def estimator_spec(program: Program, by_name: Mapping[str, Program], config: CConfig,
                   table: Mapping[sp.Symbol, SymbolInfo]) -> EstimatorSpec:
    """The spec of an estimator step Program and its ``<name>_init`` (in ``by_name``)."""
    _check(program, STEP_ARGS, STEP_OUTS)
    init = by_name.get(f"{program.name}_init")
    if init is None:
        raise ValueError(f"estimator {program.name!r}: no Program {program.name}_init")
    _check(init, INIT_ARGS, INIT_OUTS)
    est_arg = program.arg("est")
    assert est_arg is not None
    est_names = [str(sym) for sym in est_arg.symbols]
    prefix = config.prefix(program.name)
    offset, states, diag = _covariance(est_names)
    cfg_arg = program.arg("config")
    assert cfg_arg is not None
    mean = tuple(Entry(i, n, macro(n), "", False, "", "")
                 for i, n in enumerate(est_names[:offset]))
    body = lower(program, {a.name: a.name for a in program.args},
                 {o.name: o.name for o in program.outs}, config.printer)
    init_body = lower(init, {a.name: a.name for a in init.args},
                      {o.name: o.name for o in init.outs}, config.printer)
    magic = int(hashlib.sha256(prefix.encode()).hexdigest()[:8], 16) | 1
    return EstimatorSpec(
        name=program.name, prefix=prefix, upper=prefix.upper(),
        title=program_title(program), source=program_source(program), doc=program.doc,
        n_est=len(est_names), est=mean,
        config=entries(cfg_arg.symbols, table, f"{program.name} config", need_info=True),
        cov_offset=offset, cov_states=states, cov_diagonal=diag,
        body=body, init_body=init_body, magic=f"0x{magic:08X}u")


def render_estimators(specs: Sequence[EstimatorSpec], config: CConfig, unit: CUnit
                      ) -> dict[str, str]:
    """``<stem>.h`` and ``.c`` of an estimator unit."""
    env = environment(config)
    sources = ", ".join(dict.fromkeys(e.source for e in specs))
    ctx = {**common_context(config), "unit": unit, "estimators": specs,
           "sources": sources + "; rendered by derive/codegen/c/backend.py",
           "sample_bits": SAMPLE_BITS}
    return {f"{unit.stem}{ext}": render(env, f"estimator{ext}.j2", **ctx)
            for ext in (".h", ".c")}


def manifest(e: EstimatorSpec) -> dict[str, Any]:
    """The estimator's entry of the API manifest ``sbtwr_c.json``."""
    return {
        "prefix": e.prefix,
        "state_type": f"{e.prefix}_state",
        "init": f"{e.prefix}_init",
        "set_params": f"{e.prefix}_set_params",
        "step": f"{e.prefix}_step",
        "estimate": f"{e.prefix}_estimate",
        "default_config": f"{e.prefix}_default_config",
        "n_est": e.n_est,
        "n_config": len(e.config),
        "config": [c.name for c in e.config],
        "config_positive": [c.positive for c in e.config],
        "covariance": {"offset": e.cov_offset, "states": list(e.cov_states),
                       "diagonal": list(e.cov_diagonal)},
        "sample_bits": {name: bit for name, bit, _ in SAMPLE_BITS},
        "magic": int(e.magic.rstrip("u"), 16),
        "ops": e.ops,
        "init_ops": e.init_body.ops,
    }

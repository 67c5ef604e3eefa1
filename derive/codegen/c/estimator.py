"""The "estimator" kind of the C target: render contexts of state estimators and their manifest.

An estimator unit lists step Programs with the signature

    <name>(est[E], u[2], V[2], m[M], z[Z], valid[G], p[13], config[C])
        -> (est_next[E], xhat[7])

z the measurement vector and valid its sample groups, both laid out by the registry
``derive.estimation.measurements`` (C macros ``SBTWR_Z_*``, ``SBTWR_SAMPLE_*``; the C step takes
the groups as a bit mask and reads only the delivered groups' entries of z),

each with its ``<name>_init(x0[7], config[C]) -> (est[E])`` among the Programs, and optionally
``<name>_reset`` with the step's signature: the estimator's re-initialisation, which the C step
runs when the generated step itself fails (``derive.estimation.ekf``); a step that
re-initialised (either way: the step's count ``n_resets`` grew) returns ``SBTWR_REINIT``. The C
API (``templates/c/estimator.{h,c}.j2``) keeps est in a caller-owned, double-buffered state; its
config entries carry units and sign constraints from ``derive.model.symbols`` (like gains). The
entries of est are named by their symbols; a covariance is the trailing block of symbols
``P_<a>_<b>`` (upper triangle, row by row, as ``derive.estimation`` lays it out), and the step
checks that every variance ``P_<a>_<a>`` stays > 0.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp

from ...estimation.measurements import GROUPS, z_layout
from ...model.actuators import VIN, M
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

STEP_ARGS = ("est", "u", "V", "m", "z", "valid", "p", "config")
STEP_OUTS = ("est_next", "xhat")
INIT_ARGS = ("x0", "config")
INIT_OUTS = ("est",)
#: Bits of the step's ``valid`` argument (C macros ``SBTWR_SAMPLE_*``), from the registry.
SAMPLE_BITS = tuple((g.name.upper(), g.bit, g.doc) for g in GROUPS)


@dataclass(frozen=True)
class ZEntry:
    """An entry of z as the templates see it: ``SBTWR_Z_<MACRO>`` its first index."""

    macro: str
    index: int
    size: int
    unit: str
    doc: str


@dataclass(frozen=True)
class GroupSpec:
    """A sample group as the templates see it: its bit, its entries of z, whether it reads
    the motor inputs V and m."""

    name: str
    bit: int
    doc: str
    ranges: tuple[tuple[int, int], ...]  # (first index, size) of each of its z entries
    motors: bool


def z_entries() -> tuple[ZEntry, ...]:
    """The registry's layout of z."""
    return tuple(ZEntry(str(r["name"]).upper(), int(r["index"]), int(r["size"]), str(r["unit"]),
                        str(r["doc"])) for r in z_layout())


def group_specs() -> tuple[GroupSpec, ...]:
    """The registry's sample groups with their entries of z."""
    rows = z_layout()
    return tuple(GroupSpec(g.name.upper(), g.bit, g.doc,
                           tuple((int(r["index"]), int(r["size"])) for r in rows
                                 if r["group"] == g.name), g.motors) for g in GROUPS)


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
    reset_body: CBody | None = None  # <name>_reset, if the estimator re-initialises itself
    resets_index: int | None = None  # index in est of n_resets (with a reset)

    @property
    def ops(self) -> int:
        return self.body.ops

    @property
    def n_cov(self) -> int:
        return len(self.cov_states)

    @property
    def symbols(self) -> tuple[str, ...]:
        """Every external symbol of the estimator (the ABI guard renames them)."""
        names = ("default_config", "init", "set_params", "set_config", "step", "estimate")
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
    reset = by_name.get(f"{program.name}_reset")
    reset_body = None
    if reset is not None:
        _check(reset, STEP_ARGS, STEP_OUTS)
        reset_body = lower(reset, {a.name: a.name for a in reset.args},
                           {o.name: o.name for o in reset.outs}, config.printer)
    magic = int(hashlib.sha256(prefix.encode()).hexdigest()[:8], 16) | 1
    return EstimatorSpec(
        name=program.name, prefix=prefix, upper=prefix.upper(),
        title=program_title(program), source=program_source(program), doc=program.doc,
        n_est=len(est_names), est=mean,
        config=entries(cfg_arg.symbols, table, f"{program.name} config", need_info=True),
        cov_offset=offset, cov_states=states, cov_diagonal=diag,
        body=body, init_body=init_body, magic=f"0x{magic:08X}u", reset_body=reset_body,
        resets_index=est_names.index("n_resets") if reset is not None else None)


def render_estimators(specs: Sequence[EstimatorSpec], config: CConfig, unit: CUnit
                      ) -> dict[str, str]:
    """``<stem>.h`` and ``.c`` of an estimator unit."""
    env = environment(config)
    sources = ", ".join(dict.fromkeys(e.source for e in specs))
    ctx = {**common_context(config), "unit": unit, "estimators": specs,
           "sources": sources + "; rendered by derive/codegen/c/backend.py",
           "sample_bits": SAMPLE_BITS, "z_entries": z_entries(), "groups": group_specs(),
           "n_z": sum(e.size for e in z_entries()), "n_v": len(VIN.symbols),
           "n_m": len(M.symbols)}
    return {f"{unit.stem}{ext}": render(env, f"estimator{ext}.j2", **ctx)
            for ext in (".h", ".c")}


def manifest(e: EstimatorSpec) -> dict[str, Any]:
    """The estimator's entry of the API manifest ``sbtwr_c.json``."""
    return {
        "prefix": e.prefix,
        "state_type": f"{e.prefix}_state",
        "init": f"{e.prefix}_init",
        "set_params": f"{e.prefix}_set_params",
        "set_config": f"{e.prefix}_set_config",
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
        "z": {e.macro.lower(): {"index": e.index, "size": e.size} for e in z_entries()},
        "n_z": sum(e.size for e in z_entries()),
        "n_v": len(VIN.symbols),
        "n_m": len(M.symbols),
        "motor_groups": [g.name for g in group_specs() if g.motors],
        "magic": int(e.magic.rstrip("u"), 16),
        "ops": e.ops,
        "init_ops": e.init_body.ops,
        "reset_ops": None if e.reset_body is None else e.reset_body.ops,
        "resets_index": e.resets_index,
    }

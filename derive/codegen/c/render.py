"""Render contexts for the C templates, and the rendering itself (Jinja2, ``templates/c/``).

The templates hold layout only; every arithmetic expression comes from ``c_lower`` (CSE,
ordering) and ``c_printer`` (text). This module gathers what the templates show: layouts with
units and sign constraints (from ``derive.model.symbols``), default values, the lowered bodies and
their operation counts, and the C API manifest the runtime binds to (``sbtwr_c.json``).

A controller Program must have the arguments ``x[7], ref[7], p[13], gains[G]`` and optionally
``theta[T]`` (adaptive), and the outputs ``u[2]``, optionally ``diag[D]``, and ``theta_next[T]``
exactly when it has ``theta``; any other name is an error, so a new Program either renders
correctly or not at all.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import jinja2
import numpy as np
import sympy as sp

from ...estimation import measurements
from ...model import actuators
from ...model import symbols as s
from ...output import header_line
from ..program import Program
from . import prepare as prep
from . import rules as c_rules
from .config import CConfig, CUnit
from .lower import CBody, c_identifier, lower, without_output
from .printer import MATH_MACROS, c_literal
from .reuse import FunctionCall, reuse_outputs

CONTROLLER_ARGS = ("x", "ref", "p", "gains", "theta")
CONTROLLER_OUTS = ("u", "diag", "theta_next")

#: Status codes of every init/step function: (name, value, meaning). The header documents them.
STATUS_CODES: tuple[tuple[str, int, str], ...] = (
    ("SBTWR_OK", 0, "success: outputs written (an adaptive theta, an estimator's state updated)"),
    ("SBTWR_ERR_NULL", 1,
     "a required pointer is NULL; a controller's u_out is zeroed if it is not"),
    ("SBTWR_ERR_PARAM", 2,
     "a parameter is NaN or infinite, or not > 0 where it must be positive"),
    ("SBTWR_ERR_GAIN", 3, "a gain or estimator setting is NaN/inf, or not > 0 where it must be"),
    ("SBTWR_ERR_STATE", 4, "the state was not set up by a successful init"),
    ("SBTWR_ERR_INPUT", 5,
     "an input (x, reference, delivered sample, x0, theta) is NaN/inf, or a bad sample flag"),
    ("SBTWR_ERR_NUMERIC", 6,
     "the result overflowed or is NaN (finite but extreme input), or a variance is not > 0"),
    ("SBTWR_ERR_BUSY", 7,
     "a step called while a step on the same state runs (re-entry, e.g. from an interrupt), "
     "or copy_theta: steps kept replacing theta during every attempt; nothing was changed "
     "or copied"),
    ("SBTWR_REINIT", 8,
     "not an error: an estimator re-initialised itself (from the accelerometer's tilt and the "
     "encoders) after a numeric error, an indefinite covariance or too many rejected samples "
     "in a row; outputs written, the state is valid"),
)

#: Symbol suffix of each precision (the ABI guard: ``SBTWR_ABI`` in the headers).
ABI_SUFFIX: dict[str, str] = {"float": "_f32", "double": "_f64"}


@dataclass(frozen=True)
class CRelation:
    """A Relation between gains, as the C init tests it (indices into gains)."""

    kind: str
    indices: tuple[int, ...]
    names: tuple[str, ...]
    why: str
    floor_float: str = ""  # C literal (kind "floor")
    floor_double: str = ""
    power: int = 0

    def payload(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "gains": list(self.names),
                               "indices": list(self.indices), "why": self.why}
        if self.kind == "floor":
            out["floor"] = {"float": float(self.floor_float), "double": float(self.floor_double)}
        return out


def c_relations(program: Program, gains: Sequence[sp.Symbol], names: Sequence[str]
                ) -> tuple[CRelation, ...]:
    index = {sym: i for i, sym in enumerate(gains)}
    out = []
    for r in program.relations:
        missing = [str(x) for x in r.symbols if x not in index]
        if missing:
            raise ValueError(f"{program.name}: relation on {missing}, not gains")
        idx = tuple(index[x] for x in r.symbols)
        floors = ("", "")
        if r.kind == "floor":
            floors = tuple(repr(r.floor(m)) for m in (
                float(np.finfo(np.float32).tiny), float(np.finfo(np.float64).tiny)))
        out.append(CRelation(r.kind, idx, tuple(names[i] for i in idx), r.why, *floors,
                             power=r.power))
    return tuple(out)


@dataclass(frozen=True)
class SymbolInfo:
    """What the header says about one input entry."""

    name: str
    unit: str = ""
    positive: bool = False
    default: float | None = None
    description: str = ""
    nonzero: bool = False  # must be != 0 (the gear ratio)


@dataclass(frozen=True)
class Entry:
    """One element of an input or output layout, ready for the templates."""

    index: int
    name: str
    macro: str
    unit: str
    positive: bool
    default: str  # C literal ("" if none)
    description: str
    nonzero: bool = False

    @property
    def positive_flag(self) -> str:
        """``1u`` if init requires the entry > 0, ``2u`` if != 0, else ``0u``."""
        return "1u" if self.positive else "2u" if self.nonzero else "0u"


def _flag(info: SymbolInfo | None, sym: sp.Symbol) -> str:
    """A parameter's check flag: ``1u`` > 0, ``2u`` != 0 (the gear ratio), ``0u`` finite."""
    if info is None:
        return "1u" if sym.is_positive else "0u"
    return "1u" if info.positive else "2u" if info.nonzero else "0u"


def symbol_table() -> dict[sp.Symbol, SymbolInfo]:
    """Parameters, gains (every tuple of ``Gain`` in ``derive.model.symbols``), state, reference."""
    table: dict[sp.Symbol, SymbolInfo] = {}
    for p in s.PARAMS:
        table[p.symbol] = SymbolInfo(p.name, p.unit, p.positive, p.value, p.description,
                                     p.nonzero)
    # the estimators' gates are settings of the measurement registry (derive.estimation)
    for value in [*vars(s).values(), measurements.GATE_SETTINGS]:
        if isinstance(value, tuple) and value and all(isinstance(g, s.Gain) for g in value):
            for g in value:
                table.setdefault(g.symbol, SymbolInfo(g.name, g.unit, g.positive, g.default,
                                                      g.source))
    for sym, name, unit in zip(s.STATE, s.STATE_NAMES, s.STATE_UNITS, strict=True):
        table[sym] = SymbolInfo(name, unit)
    for sym, name, unit in zip(s.REF, s.REF_NAMES, s.REF_UNITS, strict=True):
        table[sym] = SymbolInfo(name, unit)
    return table


def signed_literal(value: float) -> str:
    """A C literal of any finite sign: -0.5 -> ``-SBTWR_R(0.5)``."""
    v = float(value)
    if v != v or v in (float("inf"), float("-inf")):
        raise ValueError(f"non-finite constant {value!r}")
    return "-" + c_literal(-v) if v < 0 else c_literal(v)


def macro(name: str) -> str:
    """Macro suffix of a layout entry: its name as in the JSON layouts (case kept, since
    e.g. lambda_Wp and lambda_wp are different gains)."""
    return c_identifier(name)


def entries(symbols: Sequence[sp.Symbol], table: Mapping[sp.Symbol, SymbolInfo],
             what: str, *, need_info: bool) -> tuple[Entry, ...]:
    out = []
    for i, sym in enumerate(symbols):
        info = table.get(sym)
        if info is None:
            if need_info:
                raise ValueError(f"{what}[{i}] = {sym} has no entry in derive.symbols (its "
                                 "sign constraint is unknown); pass it in symbol_info")
            info = SymbolInfo(str(sym))
        out.append(Entry(i, info.name, macro(info.name), info.unit, info.positive,
                         "" if info.default is None else signed_literal(info.default),
                         info.description, info.nonzero))
    macros = [e.macro for e in out]
    dup = sorted({m for m in macros if macros.count(m) > 1})
    if dup:
        raise ValueError(f"{what}: entries map to the same C macro name: {dup}")
    return tuple(out)


def _listed_names(doc: str, n: int, fallback: str) -> tuple[str, ...]:
    """``[a, b, c]`` in an Out's doc -> names; else ``fallback0..``."""
    m = re.search(r"\[([^\]]*)\]", doc)
    names = tuple(t.strip() for t in m.group(1).split(",")) if m else ()
    if len(names) != n or not all(names):
        names = tuple(f"{fallback}{k}" for k in range(n))
    return names


@dataclass(frozen=True)
class ControllerSpec:
    """One controller as the templates see it."""

    name: str  # Program name
    prefix: str  # sbtwr_smc
    upper: str  # SBTWR_SMC
    title: str
    source: str
    doc: str
    args: tuple[tuple[str, int], ...]  # Program args (name, length), in order
    outs: tuple[tuple[str, int], ...]  # Program outs (name, length), in order
    params: tuple[Entry, ...]
    gains: tuple[Entry, ...]
    diag: tuple[Entry, ...]
    n_theta: int
    theta0: tuple[str, ...]
    body: CBody
    magic: str
    relations: tuple[CRelation, ...] = ()
    #: The body without the diagnostics, for steps with diag_out == NULL (``CConfig``'s
    #: ``lean_max_ops``); None if there is none.
    lean: CBody | None = None
    #: The values of p and gains alone, computed by init and set_params into the state's
    #: ``pre`` (``prepare.split``); None if the step has none.
    prepare: CBody | None = None
    n_pre: int = 0

    @property
    def adaptive(self) -> bool:
        return self.n_theta > 0

    @property
    def compensated(self) -> bool:
        """theta is kept as (hi, lo) pairs (``c_lower.c_nodes``): the state has theta_lo."""
        return self.body.compensated is not None

    @property
    def symbols(self) -> tuple[str, ...]:
        """Every external symbol of the controller (the ABI guard renames them)."""
        names = ["default_gains", "init", "set_params", "gain_check", "step"]
        if self.adaptive:
            names += ["theta0", "set_theta", "theta", "copy_theta"]
        return tuple(f"{self.prefix}_{n}" for n in names)

    def state_layout(self, n_params: int) -> list[list[Any]]:
        """The state struct's fields in order: [name, C type, shape] (for FFI mirrors)."""
        out: list[list[Any]] = [["params", "sbtwr_real", [n_params]],
                                ["gains", "sbtwr_real", [len(self.gains)]]]
        if self.prepare is not None:
            out += [["pre", "sbtwr_real", [self.n_pre]], ["pre_ok", "uint32_t", []]]
        if self.adaptive:
            out.append(["theta", "sbtwr_real", [2, self.n_theta]])
            if self.compensated:
                out.append(["theta_lo", "sbtwr_real", [2, self.n_theta]])
            out += [["active", "uint32_t", []], ["seq", "uint32_t", []],
                    ["busy", "uint32_t", []]]
        out.append(["magic", "uint32_t", []])
        return out

    @property
    def truncated(self) -> bool:
        """The step skips the rules a truncation allows (``derive.codegen.c.rules``)."""
        return any(st.kind == "if" for st in self.body.statements)

    @property
    def lean_outs(self) -> tuple[tuple[str, int], ...]:
        """The outputs of the evaluation without diagnostics (``lean``)."""
        return tuple(o for o in self.outs if o[0] != "diag")

    @property
    def has_diag(self) -> bool:
        return bool(self.diag)

    @property
    def ops(self) -> int:
        return self.body.ops


def _shape_of(program: Program) -> tuple[dict[str, int], dict[str, int]]:
    args = {a.name: len(a.symbols) for a in program.args}
    outs = {o.name: o.exprs.rows * o.exprs.cols for o in program.outs}
    return args, outs


def check_controller(program: Program) -> None:
    """Raise ValueError unless ``program`` has the controller signature (module docstring)."""
    args, outs = _shape_of(program)
    bad = [n for n in args if n not in CONTROLLER_ARGS] + [
        n for n in outs if n not in CONTROLLER_OUTS]
    want = {"x": 7, "ref": 7, "p": len(s.PARAMS), "u": 2}
    problems = [f"unknown argument/output {n!r}" for n in bad]
    problems += [f"{n} must have {k} entries, has {args.get(n, outs.get(n))}"
                 for n, k in want.items() if args.get(n, outs.get(n)) != k]
    if "gains" not in args:
        problems.append("no gains argument")
    if ("theta" in args) != ("theta_next" in outs):
        problems.append("theta and theta_next go together")
    elif "theta" in args and args["theta"] != outs["theta_next"]:
        problems.append("theta_next must have as many entries as theta")
    if problems:
        raise ValueError(f"Program {program.name!r} is not a controller: " + "; ".join(problems))


def controller_spec(program: Program, config: CConfig, table: Mapping[sp.Symbol, SymbolInfo],
                    theta0: Sequence[float] | None) -> ControllerSpec:
    check_controller(program)
    args = {a.name: a for a in program.args}
    outs = {o.name: o for o in program.outs}
    prefix = config.prefix(program.name)
    n_theta = len(args["theta"].symbols) if "theta" in args else 0
    if n_theta:
        if theta0 is None or len(theta0) != n_theta:
            raise ValueError(f"{program.name}: theta0 must have {n_theta} entries, got "
                             f"{None if theta0 is None else len(theta0)}")
        th0 = tuple(signed_literal(v) for v in theta0)
    else:
        th0 = ()
    diag_names = ()
    if "diag" in outs:
        d = outs["diag"]
        diag_names = _listed_names(d.doc, d.exprs.rows * d.exprs.cols, "diag")
    positive = frozenset(sym for sym, info in table.items() if info.positive)
    program = c_rules.mark(program)
    cut = prep.split(program)
    prepared = None
    if cut is not None:
        prepared = lower(cut.prepare, {"p": "p", "gains": "gains"}, {"pre": "pre"},
                         config.printer, positive)
        program = cut.step
    body = lower(program, {a.name: a.name for a in program.args}, {n: n for n in outs},
                 config.printer, positive)
    magic = int(hashlib.sha256(prefix.encode()).hexdigest()[:8], 16) | 1
    lean = None
    if "diag" in outs and 0 < body.ops <= config.lean_max_ops:
        # cut from the straight-line body (the blocks' structure is no statement's text)
        lean = c_rules.blocks(without_output(body, "diag", [a.name for a in program.args]))
    body = c_rules.blocks(body)
    return ControllerSpec(
        name=program.name,
        prefix=prefix,
        upper=prefix.upper(),
        title=program_title(program),
        source=program_source(program),
        doc=program.doc,
        args=tuple((a.name, len(a.symbols)) for a in program.args),
        outs=tuple((o.name, o.exprs.rows * o.exprs.cols) for o in program.outs),
        params=entries(args["p"].symbols, table, f"{program.name} p", need_info=True),
        gains=entries(args["gains"].symbols, table, f"{program.name} gains", need_info=True),
        diag=tuple(Entry(i, n, macro(n), "", False, "", "") for i, n in enumerate(diag_names)),
        n_theta=n_theta,
        theta0=th0,
        body=body,
        magic=f"0x{magic:08X}u",
        lean=lean,
        prepare=prepared,
        n_pre=0 if cut is None else cut.n,
        relations=c_relations(program, args["gains"].symbols,
                              [e.name for e in entries(args["gains"].symbols, table,
                                                        "gains", need_info=True)]),
    )


@dataclass(frozen=True)
class ModelFunction:
    """One pure model function (``sbtwr_model_<name>``)."""

    name: str
    c_name: str
    doc: str
    source: str
    args: tuple[tuple[str, int, str], ...]  # (name, length, doc)
    outs: tuple[tuple[str, int, str, str], ...]  # (name, length, doc, shape)
    body: CBody
    call: FunctionCall | None = None  # another function of the unit it calls first


def model_function(program: Program, config: CConfig, unit: CUnit,
                   callee: tuple[Program, ModelFunction] | None = None) -> ModelFunction:
    """A pure function of a "functions" unit (``<unit.c_prefix><name>``); with ``callee``
    (its Program and its rendered function, ``CUnit.calls``) the outputs it shares with the
    callee are copied from one call of it (``derive.codegen.c.reuse``)."""
    args = tuple((a.name, len(a.symbols), a.doc) for a in program.args)
    outs = tuple((o.name, o.exprs.rows * o.exprs.cols, o.doc,
                  f"{o.exprs.rows}x{o.exprs.cols}") for o in program.outs)
    lowered, call = program, None
    if callee is not None:
        lowered, locals_ = reuse_outputs(program, callee[0])
        fn = callee[1]
        call = FunctionCall(fn.c_name, tuple(a[0] for a in fn.args),
                            tuple((a.name, len(a.symbols)) for a in locals_), fn.body.ops)
    body = lower(lowered, {a.name: a.name for a in lowered.args},
                 {o.name: o.name for o in program.outs}, config.printer)
    if call is not None:  # the arguments it passes on are used; its locals are no arguments
        skip = {*call.args, *(n for n, _ in call.outs)}
        body = replace(body, unused_args=tuple(n for n in body.unused_args if n not in skip),
                       ops=body.ops + call.ops)
    return ModelFunction(program.name, f"{unit.c_prefix}{program.name}", program.doc,
                         program_source(program), args, outs, body, call)


@dataclass(frozen=True)
class CheckedFunction:
    """One function of a "checked" unit: validated inputs, a status, outputs committed only
    on success (``templates/c/checked.c.j2``)."""

    name: str
    c_name: str
    doc: str
    source: str
    args: tuple[tuple[str, int, str, str, tuple[str, ...]], ...]  # (name, n, doc, error, pos)
    outs: tuple[tuple[str, int, str, str], ...]  # (name, length, doc, shape)
    body: CBody


def checked_function(program: Program, config: CConfig, unit: CUnit,
                     table: Mapping[sp.Symbol, SymbolInfo] | None = None) -> CheckedFunction:
    """A function of a "checked" unit (``<unit.c_prefix><name>``): the arguments named in
    ``unit.params`` are parameters (SBTWR_ERR_PARAM unless finite, and > 0 where the symbol
    table, or else the symbol's assumptions, say positive), the others inputs
    (SBTWR_ERR_INPUT unless finite)."""
    table = {**symbol_table(), **dict(table or {})}
    args = []
    for a in program.args:
        err = "SBTWR_ERR_PARAM" if a.name in unit.params else "SBTWR_ERR_INPUT"
        pos = tuple(_flag(table.get(sym), sym) if a.name in unit.params else "0u"
                    for sym in a.symbols)
        args.append((a.name, len(a.symbols), a.doc, err, pos))
    outs = tuple((o.name, o.exprs.rows * o.exprs.cols, o.doc,
                  f"{o.exprs.rows}x{o.exprs.cols}") for o in program.outs)
    body = lower(program, {a.name: a.name for a in program.args},
                 {o.name: o.name for o in program.outs}, config.printer)
    return CheckedFunction(program.name, f"{unit.c_prefix}{program.name}", program.doc,
                           program_source(program), tuple(args), outs, body)


def program_source(program: Program) -> str:
    """Where a Program comes from (``Program.source``), for file headers."""
    return program.source or f"the {program.name!r} Program given to derive.codegen.c_backend"


def program_title(program: Program) -> str:
    """A Program's one-line title (``Program.title``, else its doc, else its name)."""
    return program.title or program.doc or program.name


def environment(config: CConfig | None = None) -> jinja2.Environment:
    """The Jinja2 environment of the C target's templates (``CConfig.template_dir``)."""
    template_dir = (config or CConfig()).template_dir
    return jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(template_dir)),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )


def common_context(config: CConfig) -> dict[str, Any]:
    """Names shared by every template: status codes, math macros, layouts of x, ref, u, p."""
    table = symbol_table()
    return {
        "config": config,
        # The header that defines sbtwr_real, the status codes and the layouts (every unit's
        # header includes it; every .c its library part).
        "common_header": config.common_header,
        "base_header": config.common_header,
        "header_line": header_line,
        "status_codes": STATUS_CODES,
        "abi_suffix": ABI_SUFFIX,
        "math_macros": MATH_MACROS,
        "state": entries(s.STATE, table, "x", need_info=False),
        "ref": entries(s.REF, table, "ref", need_info=False),
        "params": entries(s.PARAM_SYMBOLS, table, "p", need_info=True),
        "motor": tuple(Entry(i, mp.name, macro(mp.name), mp.unit, mp.constraint == "positive",
                             "", mp.description)
                       for i, mp in enumerate(actuators.MOTOR_PARAMS)),
        "inputs": (Entry(0, "tau_r", "tau_r", "N m", False, "", "right wheel torque"),
                   Entry(1, "tau_l", "tau_l", "N m", False, "", "left wheel torque")),
    }


def render(env: jinja2.Environment, template: str, **context: Any) -> str:
    """Render ``template`` (one trailing newline)."""
    text = env.get_template(template).render(**context)
    return text.rstrip("\n") + "\n"

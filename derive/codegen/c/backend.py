"""Programs -> standalone C (issue #5): renders ``templates/c/`` into ``generated/c/``.

Generic over Programs: ``write_c`` gets every Program the derivation produced and a ``CConfig``
whose ``units`` say, as data, which Programs go into which header/source pair and of which kind
(``derive.codegen.c.config``). Per kind the backend builds the render context and renders the
kind's templates:

* ``controller``: controllers (``<prefix>_init/_step``), generic over Programs with the
  signature ``derive.codegen.c.render.check_controller`` accepts; adaptive ones (an argument
  ``theta``, an output ``theta_next``) keep theta in their state, its initial value from
  ``Program.initial`` (or the ``theta0`` argument);
* ``functions``: pure functions (``<unit.c_prefix><name>``), e.g. the plant model;
* ``estimator``: state estimators (``<prefix>_init/_step`` on a caller-owned state, each step
  Program with its ``<name>_init``; ``derive.codegen.c.estimator``).

Besides the units it writes ``sbtwr_c.json`` (the C API manifest the runtime's ctypes binding
reads), ``README.md``, ``MISRA.md`` (deviations, ``derive.codegen.c.misra``) and ``example/``.
Where a Program comes from is ``Program.source``; nothing here imports a derivation module.

Nothing here compiles or runs the C: sizes, stack and instruction counts are measurements
(``make bench``, ``bench/embedded.py``), so ``generated/`` depends on the sources alone.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from ...model import symbols as s
from ...output import Writer
from ..program import Program
from . import estimator as c_estimator
from . import misra as c_misra
from . import render as c_render
from .config import CConfig, CUnit
from .render import CheckedFunction, ControllerSpec, ModelFunction, SymbolInfo

BACKEND = "derive/codegen/c/backend.py"


def resolve_theta0(program: Program, theta0: Mapping[str, Sequence[float]] | None
                   ) -> np.ndarray | None:
    """The initial theta of an adaptive Program (None for a non-adaptive one): the ``theta0``
    mapping's entry, else ``Program.initial``; an adaptive Program with neither is an error."""
    if program.arg("theta") is None:
        return None
    if theta0 is not None and program.name in theta0:
        return np.asarray(theta0[program.name], dtype=float)
    initial = program.initial_value("theta")
    if initial is None:
        raise ValueError(f"{program.name}: adaptive, but no initial theta (Program.initial "
                         "or write_c(..., theta0={name: ...}))")
    return np.asarray(initial, dtype=float)


def controller_specs(controllers: Sequence[Program], config: CConfig,
                     theta0: Mapping[str, Sequence[float]] | None = None,
                     symbol_info: Mapping[sp.Symbol, SymbolInfo] | None = None,
                     ) -> list[ControllerSpec]:
    table = {**c_render.symbol_table(), **dict(symbol_info or {})}
    specs = [c_render.controller_spec(p, config, table, resolve_theta0(p, theta0))
             for p in controllers]
    prefixes = [c.prefix for c in specs]
    if len(set(prefixes)) != len(prefixes):
        raise ValueError(f"two controllers share a C prefix: {prefixes}")
    return specs


def _sources(items: Sequence[Any]) -> str:
    """The distinct ``source`` of the items, in order, and the backend."""
    seen = list(dict.fromkeys(i.source for i in items))
    return ", ".join(seen) + f"; rendered by {BACKEND}"


def render_controllers(specs: Sequence[ControllerSpec], config: CConfig,
                       unit: CUnit | None = None) -> dict[str, str]:
    """``<stem>.h`` and ``.c`` of a controller unit (paths relative to the C directory)."""
    unit = unit or config.unit("controller")[0]
    env = c_render.environment(config)
    ctx = {**c_render.common_context(config), "unit": unit, "controllers": specs,
           "sources": _sources(specs)}
    return {f"{unit.stem}{ext}": c_render.render(env, f"controller{ext}.j2", **ctx)
            for ext in (".h", ".c")}


def render_common(config: CConfig) -> dict[str, str]:
    """The header every unit shares (``CConfig.common_header``, ``templates/c/common.h.j2``)."""
    env = c_render.environment(config)
    ctx = {**c_render.common_context(config),
           "sources": f"derive/model/symbols.py (the layouts); rendered by {BACKEND}"}
    return {config.common_header: c_render.render(env, "common.h.j2", **ctx)}


def render_functions(functions: Sequence[ModelFunction] | Sequence[CheckedFunction],
                     config: CConfig, unit: CUnit) -> dict[str, str]:
    """``<stem>.h`` and ``.c`` of a unit of pure functions (kind "functions") or of checked
    ones (kind "checked")."""
    env = c_render.environment(config)
    ctx = {**c_render.common_context(config), "unit": unit, "functions": functions,
           "sources": _sources(functions)}
    return {f"{unit.stem}{ext}": c_render.render(env, f"{unit.kind}{ext}.j2", **ctx)
            for ext in (".h", ".c")}


@dataclass
class Rendered:
    """What the units rendered: file texts, and the specs each kind's manifest entry needs."""

    files: dict[str, str]
    controllers: list[ControllerSpec]
    functions: dict[str, list[ModelFunction]]  # unit key -> functions
    estimators: list[c_estimator.EstimatorSpec]
    checked: dict[str, list[CheckedFunction]] = field(default_factory=dict)


def _programs_of(unit: CUnit, by_name: Mapping[str, Program]) -> list[Program]:
    missing = [n for n in unit.programs if n not in by_name]
    if missing:
        raise ValueError(f"C unit {unit.stem}: no Program named {', '.join(missing)} (have "
                         f"{', '.join(by_name)})")
    return [by_name[n] for n in unit.programs]


def _functions(progs: Sequence[Program], config: CConfig, unit: CUnit
               ) -> list[ModelFunction]:
    """The functions of a "functions" unit in order; a caller of ``unit.calls`` after its
    callee (ValueError otherwise)."""
    calls, by_name = dict(unit.calls), {p.name: p for p in progs}
    done: dict[str, ModelFunction] = {}
    for p in progs:
        callee = calls.get(p.name)
        if callee is not None and callee not in done:
            raise ValueError(f"{unit.stem}: {p.name} calls {callee}, which is not before it")
        done[p.name] = c_render.model_function(
            p, config, unit, None if callee is None else (by_name[callee], done[callee]))
    return [done[p.name] for p in progs]


def _render_units(programs: Sequence[Program], config: CConfig,
                  theta0: Mapping[str, Sequence[float]] | None,
                  symbol_info: Mapping[sp.Symbol, SymbolInfo] | None) -> Rendered:
    by_name = {p.name: p for p in programs}
    out = Rendered({}, [], {}, [])
    for unit in config.units:
        progs = _programs_of(unit, by_name)
        if unit.kind == "controller":
            specs = controller_specs(progs, config, theta0, symbol_info)
            out.controllers += specs
            out.files.update(render_controllers(specs, config, unit))
        elif unit.kind == "checked":
            cfs = [c_render.checked_function(p, config, unit, symbol_info) for p in progs]
            out.checked[unit.key] = cfs
            out.files.update(render_functions(cfs, config, unit))
        elif unit.kind == "functions":
            fns = _functions(progs, config, unit)
            out.functions[unit.key] = fns
            out.files.update(render_functions(fns, config, unit))
        else:
            table = {**c_render.symbol_table(), **dict(symbol_info or {})}
            ests = [c_estimator.estimator_spec(p, by_name, config, table) for p in progs]
            out.estimators += ests
            out.files.update(c_estimator.render_estimators(ests, config, unit))
    return out


def render_docs(r: Rendered, config: CConfig) -> dict[str, str]:
    """README.md, MISRA.md bodies and the example/ files."""
    env = c_render.environment(config)
    ctx = {**c_render.common_context(config), "units": config.units,
           "controllers": r.controllers, "functions": r.functions.get("model", []),
           "estimators": r.estimators,
           "sources": f"templates/c/example; rendered by {BACKEND}",
           "deviations": c_misra.DEVIATIONS,
           "firmware_units": [u.stem for u in config.units if u.firmware],
           "sim_units": [u.stem for u in config.units if not u.firmware]}
    return {"README.md": c_render.render(env, "README.md.j2", **ctx),
            "MISRA.md": c_misra.markdown(),
            "example/main.c": c_render.render(env, "example/main.c.j2", **ctx),
            "example/sbtwr.mk": c_render.render(env, "example/sbtwr.mk.j2", **ctx),
            "example/Makefile": c_render.render(env, "example/Makefile.j2", **ctx),
            "example/CMakeLists.txt": c_render.render(env, "example/CMakeLists.txt.j2", **ctx)}


def _controller_manifest(c: ControllerSpec) -> dict[str, Any]:
    return {
        "prefix": c.prefix,
        "state_type": f"{c.prefix}_state",
        "init": f"{c.prefix}_init",
        "set_params": f"{c.prefix}_set_params",
        "set_theta": f"{c.prefix}_set_theta" if c.adaptive else None,
        "theta": f"{c.prefix}_theta" if c.adaptive else None,
        "copy_theta": f"{c.prefix}_copy_theta" if c.adaptive else None,
        "gain_check": f"{c.prefix}_gain_check",
        "step": f"{c.prefix}_step",
        "default_gains": f"{c.prefix}_default_gains",
        "theta0": f"{c.prefix}_theta0" if c.adaptive else None,
        "n_gains": len(c.gains),
        "n_diag": len(c.diag),
        "n_theta": c.n_theta,
        "gains": [e.name for e in c.gains],
        "gain_positive": [e.positive for e in c.gains],
        "diag": [e.name for e in c.diag],
        "magic": int(c.magic.rstrip("u"), 16),
        "ops": c.ops,
        "gain_rules": [r.payload() for r in c.relations],
        "compensated": c.compensated,
        # theta entries [first, last) inside [lower, upper], each bound [coefficient, gain
        # index or null for a constant]: what set_theta accepts (the update's projection box).
        "theta_bounds": [[b[0], b[1], list(b[5]), list(b[6])] for b in c.body.bounds
                         if b[2] != "free"],
        "state_layout": c.state_layout(len(s.PARAMS)),
    }


def _function_manifest(f: ModelFunction | CheckedFunction) -> dict[str, Any]:
    out = {"function": f.c_name, "args": [[a[0], a[1]] for a in f.args],
           "outs": [[n, k] for n, k, _, _ in f.outs], "ops": f.body.ops}
    if isinstance(f, CheckedFunction):
        out["returns"] = "sbtwr_status"
    return out


def api_manifest(specs: Sequence[ControllerSpec], functions: Sequence[ModelFunction],
                 config: CConfig, *, more_functions: Mapping[str, Sequence[Any]]
                 | None = None,
                 estimators: Sequence[c_estimator.EstimatorSpec] = ()) -> dict[str, Any]:
    """What the runtime binds to (``runtime/cctl.py``, ``runtime/sil.py``): the controllers,
    the model functions (``model``), every other functions unit under its key, and the
    estimators (``estimators``, if any)."""
    out: dict[str, Any] = {
        "default_real": config.default_real,
        "double_macro": config.double_macro,
        "status": {name: value for name, value, _ in c_render.STATUS_CODES},
        "status_type": "int32_t",
        "abi_suffix": dict(c_render.ABI_SUFFIX),
        "n_x": len(s.STATE), "n_ref": len(s.REF), "n_u": 2, "n_params": len(s.PARAMS),
        "controllers": {c.name: _controller_manifest(c) for c in specs},
        "model": {f.name: _function_manifest(f) for f in functions},
    }
    for key, fns in (more_functions or {}).items():
        out[key] = {f.name: _function_manifest(f) for f in fns}
    if estimators:
        out["estimators"] = {e.name: c_estimator.manifest(e) for e in estimators}
    return out


def render_all(programs: Sequence[Program], *, config: CConfig | None = None,
               theta0: Mapping[str, Sequence[float]] | None = None,
               symbol_info: Mapping[sp.Symbol, SymbolInfo] | None = None,
               ) -> tuple[dict[str, str], dict[str, Any]]:
    """Every text file of the C directory (relative path -> text) and the API manifest, for
    the units of ``config`` filled from ``programs`` (every Program the derivation made)."""
    config = config or CConfig()
    r = _render_units(programs, config, theta0, symbol_info)
    files = {**render_common(config), **r.files, **render_docs(r, config)}
    more: dict[str, Sequence[Any]] = {k: v for k, v in r.functions.items() if k != "model"}
    more.update(r.checked)
    manifest = api_manifest(r.controllers, r.functions.get("model", []), config,
                            more_functions=more, estimators=r.estimators)
    return files, manifest


def write_c(writer: Writer, programs: Sequence[Program], *,
            theta0: Mapping[str, Sequence[float]] | None = None,
            config: CConfig | None = None) -> None:
    """Render the C library of ``config.units`` into ``generated/<config.directory>/``."""
    config = config or CConfig()
    files, manifest = render_all(programs, config=config, theta0=theta0)
    base = config.directory
    for rel, text in files.items():
        if rel.endswith(".md"):
            writer.markdown(f"{base}/{rel}", text, BACKEND + " (templates/c/)")
        else:
            writer.c_source(f"{base}/{rel}", text)
    writer.json(f"{base}/sbtwr_c.json", manifest, BACKEND)

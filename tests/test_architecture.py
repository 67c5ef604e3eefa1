"""The house rules a reviewer checks, as tests: no import cycle in ``sbtwr`` or ``sbtwr.derive``
(function-level imports included, ``if TYPE_CHECKING:`` blocks not), no import of another
module's private name, imports inside functions only for a listed reason, and no module over
600 lines or function over 80 lines in ``runtime/``, ``derive/`` and ``bench/``.
"""

from __future__ import annotations

import ast
import functools
from collections import defaultdict
from pathlib import Path

import pytest

pytestmark = pytest.mark.xdist_group("architecture")  # one worker parses the sources, once

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"runtime": "sbtwr", "derive": "sbtwr.derive"}
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80

#: Modules that may import the package's own modules inside functions, and why.
LAZY_IMPORTS = {
    "sbtwr": "the public API loads each name on first use (`import sbtwr` stays cheap)",
    "sbtwr.cli": "start-up time: `sbtwr --help` and each command import only what they run",
    "sbtwr.derive.__main__": "start-up time: `python -m derive --if-stale` imports SymPy only "
                             "when it derives",
    "sbtwr.identify": "the package is callable (sbtwr.identify(...)): the fit is imported on "
                      "the first call, so importing the package's logs stays cheap",
    "sbtwr.identify.commands": "start-up time, as sbtwr.cli: each command imports only what "
                               "it runs",
    **dict.fromkeys(("sbtwr.commands.demo", "sbtwr.commands.options", "sbtwr.commands.output",
                     "sbtwr.commands.run",
                     "sbtwr.commands.studies", "sbtwr.commands.table"),
                    "start-up time, as sbtwr.cli: each command imports only what it runs"),
}


def modules() -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is a package's __init__) for sbtwr and sbtwr.derive."""
    out = {}
    for folder, package in PACKAGES.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            parts = parts[:-1] if is_pkg else parts
            out[".".join([package, *parts])] = (path, is_pkg)
    return out


def _absolute(module: str, is_pkg: bool, level: int, name: str | None) -> str:
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)] if level > 1 else base
    return ".".join(base + ([name] if name else []))


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return skip


def imports(mods: dict[str, tuple[Path, bool]]):
    """(importer, imported module, imported name or None, inside a function) for every import
    of the packages' own modules."""
    for module, (path, is_pkg) in mods.items():
        tree = ast.parse(path.read_text())
        skip = _type_checking_nodes(tree)
        inner = {id(n) for f in ast.walk(tree)
                 if isinstance(f, ast.FunctionDef | ast.AsyncFunctionDef) for n in ast.walk(f)}
        for node in ast.walk(tree):
            if id(node) in skip:
                continue
            if isinstance(node, ast.ImportFrom):
                base = (_absolute(module, is_pkg, node.level, node.module) if node.level
                        else node.module or "")
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    if sub in mods:
                        yield module, sub, None, id(node) in inner
                    elif base in mods:
                        yield module, base, alias.name, id(node) in inner
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name in mods:
                        yield module, alias.name, None, id(node) in inner


@functools.cache
def import_table() -> tuple[tuple[str, str, str | None, bool], ...]:
    """``imports`` of every module of the packages, parsed once (three tests read it)."""
    return tuple(imports(modules()))


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles():
    edges: dict[str, set[str]] = defaultdict(set)
    for importer, imported, _, _ in import_table():
        if importer != imported and not imported.startswith(importer + "."):
            edges[importer].add(imported)
    assert cycles(edges) == []


def test_the_cycle_finder_sees_a_cycle():
    edges: dict[str, set[str]] = defaultdict(set, {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}})
    assert cycles(edges) == [["a", "b", "c"]]


def test_no_private_names_of_other_modules():
    bad = [(importer, f"{imported}.{name}")
           for importer, imported, name, _ in import_table()
           if name and name.startswith("_") and not name.startswith("__")
           and imported != importer]
    assert bad == []


def test_imports_inside_functions_only_for_a_listed_reason():
    bad = sorted({(importer, imported) for importer, imported, _, inner in import_table()
                  if inner and importer not in LAZY_IMPORTS})
    assert bad == []


@functools.cache
def _sizes() -> tuple[tuple[str, str | None, int], ...]:
    """(file, function name or None for the module, lines) for every module and function."""
    return tuple(_each_size())


def _each_size():
    for folder in ("runtime", "derive", "bench"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            text = path.read_text()
            rel = str(path.relative_to(ROOT))
            yield rel, None, text.count("\n")
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    yield rel, node.name, node.end_lineno - node.lineno + 1


def test_no_module_over_600_lines():
    assert [(f, n) for f, name, n in _sizes() if name is None and n > MAX_MODULE_LINES] == []


def test_no_function_over_80_lines():
    assert [(f, name, n) for f, name, n in _sizes()
            if name is not None and n > MAX_FUNCTION_LINES] == []

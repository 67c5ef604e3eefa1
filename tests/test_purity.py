"""The two halves stay apart: derive/ (``sbtwr.derive``) never imports the runtime (``sbtwr``
outside ``sbtwr.derive``), and the runtime never imports SymPy or derive/.

By the source (every ``import``, ``from ... import`` and ``importlib.import_module("...")`` of
every module, relative imports resolved) and, for the runtime, by what importing every module
actually loads.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"derive": "sbtwr.derive", "runtime": "sbtwr"}


def module_name(path: Path) -> str:
    """``derive/codegen/c/lower.py`` -> ``sbtwr.derive.codegen.c.lower`` (the installed name)."""
    rel = path.relative_to(ROOT)
    parts = [PACKAGES[rel.parts[0]], *rel.parts[1:-1]]
    if path.stem != "__init__":
        parts.append(path.stem)
    return ".".join(parts)


def imported_names(source: str, module: str, is_package: bool) -> Iterator[tuple[int, str]]:
    """(line, absolute module name) of every import in ``source``; for ``from X import a`` both
    X and X.a (a may be a submodule)."""
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1])
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            yield node.lineno, target
            for alias in node.names:
                yield node.lineno, f"{target}.{alias.name}"
        elif (isinstance(node, ast.Call) and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                   or (isinstance(node.func, ast.Name) and node.func.id == "__import__"))):
            yield node.lineno, node.args[0].value


def _top(name: str, *tops: str) -> bool:
    return any(name == t or name.startswith(t + ".") for t in tops)


def derive_may_not(name: str) -> bool:
    """derive/ imports the standard library, its own modules (relatively) and the derivation's
    packages; not the runtime, and not the checkout's top-level folders by name."""
    return (_top(name, "sbtwr") and not _top(name, "sbtwr.derive")) or _top(
        name, "runtime", "derive", "bench", "tests")


def runtime_may_not(name: str) -> bool:
    """The runtime reads generated/ only: no SymPy, nothing of the derivation."""
    return _top(name, "sympy", "sbtwr.derive", "derive", "bench", "tests")


def violations(folder: str, forbidden: Callable[[str], bool]) -> list[str]:
    bad = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        names = imported_names(path.read_text(), module_name(path), path.stem == "__init__")
        bad += [f"{path.relative_to(ROOT)}:{line} imports {name}" for line, name in names
                if forbidden(name)]
    return bad


def test_derive_never_imports_the_runtime():
    assert not violations("derive", derive_may_not)


def test_runtime_never_imports_sympy_or_derive():
    assert not violations("runtime", runtime_may_not)


@pytest.mark.parametrize(("module", "source", "forbidden"), [
    ("sbtwr.derive.model.forms", "from ... import sim", derive_may_not),
    ("sbtwr.derive.codegen.c.lower", "from ....robot.params import table_i", derive_may_not),
    ("sbtwr.derive.model.forms", "import sbtwr.robot.params", derive_may_not),
    ("sbtwr.derive.model.forms", "from runtime import qemu", derive_may_not),
    ("sbtwr.derive.model.forms", "importlib.import_module('sbtwr.target.qemu')", derive_may_not),
    ("sbtwr.sim.loop", "from ..derive import model", runtime_may_not),
    ("sbtwr.sim.loop", "from .. import derive", runtime_may_not),
    ("sbtwr.sim.loop", "def f():\n    import sympy as sp", runtime_may_not),
])
def test_the_scan_sees_each_kind_of_import(module, source, forbidden):
    assert any(forbidden(name) for _, name in imported_names(source, module, False))


@pytest.mark.parametrize(("module", "source"), [
    ("sbtwr.derive.codegen.c.lower", "from ...codegen.program import Program"),
    ("sbtwr.derive.codegen.c.lower", "from ...model import symbols as s"),
    ("sbtwr.derive.model.forms", "import sympy as sp\nfrom . import mechanics"),
])
def test_the_scan_allows_the_derivations_own_imports(module, source):
    assert not any(derive_may_not(name) for _, name in imported_names(source, module, False))


def test_importing_every_runtime_module_loads_neither_sympy_nor_derive(tmp_path):
    modules = sorted(module_name(p) for p in (ROOT / "runtime").rglob("*.py")
                     if p.stem != "__main__")
    code = ("import importlib, sys\n"
            f"for m in {modules!r}:\n    importlib.import_module(m)\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('sympy', 'derive') "
            "or m.startswith('sbtwr.derive'))\n"
            "assert not bad, bad\n")
    # from elsewhere, so that the checkout's folders cannot be imported by their own names
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]

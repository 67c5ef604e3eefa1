"""Where ``generated/`` is, and loading its JSON layouts and CasADi functions.

Installed (``pip install``), the generated files are package data at ``sbtwr/generated/``; in a
checkout they are ``generated/`` at the top, beside ``runtime/`` (which is the ``sbtwr`` package).
``$SBTWR_GENERATED`` overrides both.
"""

from __future__ import annotations

import json
import os
from functools import cache
from pathlib import Path
from typing import Any

import casadi as ca

from .errors import GeneratedError, InputError, describe, did_you_mean

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # sbtwr/ (runtime/ in a checkout)
_CANDIDATES = (PACKAGE_DIR / "generated", PACKAGE_DIR.parent / "generated")


def generated_dir() -> Path:
    """``$SBTWR_GENERATED`` if set, else the package's ``generated/`` (installed or checkout)."""
    env = os.environ.get("SBTWR_GENERATED")
    candidates = (Path(env),) if env else _CANDIDATES
    for path in candidates:
        if (path / "MANIFEST.json").exists():
            return path
    raise GeneratedError(
        f"{candidates[0]} holds no generated code (no MANIFEST.json): run `make derive` first"
    )


@cache
def load_json(name: str) -> Any:
    """The payload of ``generated/<name>`` (without its generated-by header)."""
    return json.loads((generated_dir() / name).read_text())["data"]


def function_names() -> tuple[str, ...]:
    """The generated CasADi functions (``generated/casadi/*.casadi``)."""
    return tuple(sorted(p.stem for p in (generated_dir() / "casadi").glob("*.casadi")))


@cache
def function(name: str) -> ca.Function:
    """A generated function by name, from any directory: ``generated/casadi/<name>.casadi``
    loaded with ``casadi.Function.load`` (``dynamics``, ``smc``, ``fbfn``, ...;
    ``sbtwr.core.artifacts.function_names()`` lists them). ``InputError`` for a name that was
    not generated."""
    path = generated_dir() / "casadi" / f"{name}.casadi"
    if not path.is_file():
        have = function_names()
        raise InputError(describe(None, "function", name, f"not generated; "
                                  f"{did_you_mean(name, have)}generated: {', '.join(have)}"))
    return ca.Function.load(str(path))

"""Where ``generated/`` is, and loading its JSON layouts and CasADi functions."""

from __future__ import annotations

import json
import os
from functools import cache
from pathlib import Path
from typing import Any

import casadi as ca

ROOT = Path(__file__).resolve().parent.parent


def generated_dir() -> Path:
    """``$SBTWR_GENERATED`` if set, else ``generated/`` beside the package."""
    env = os.environ.get("SBTWR_GENERATED")
    path = Path(env) if env else ROOT / "generated"
    if not (path / "MANIFEST.json").exists():
        raise FileNotFoundError(
            f"{path} holds no generated code (no MANIFEST.json): run `make derive` first"
        )
    return path


@cache
def load_json(name: str) -> Any:
    """The payload of ``generated/<name>`` (without its generated-by header)."""
    return json.loads((generated_dir() / name).read_text())["data"]


@cache
def function(name: str) -> ca.Function:
    """``generated/casadi/<name>.casadi`` loaded with ``casadi.Function.load``."""
    path = generated_dir() / "casadi" / f"{name}.casadi"
    if not path.exists():
        raise FileNotFoundError(f"no generated CasADi function {name!r} at {path}")
    return ca.Function.load(str(path))

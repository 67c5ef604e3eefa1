"""Every default a user can change, once (``defaults.toml`` beside this module).

``get("simulation.dt")`` is the value; the dataclasses and specs that take a default read it from
here, so a default is changed in one place and documented there.
"""

from __future__ import annotations

import tomllib
from functools import cache
from pathlib import Path
from typing import Any

FILE = Path(__file__).resolve().parent / "defaults.toml"


@cache
def table() -> dict[str, Any]:
    """The whole defaults file as a nested mapping."""
    return tomllib.loads(FILE.read_text())


def get(key: str) -> Any:
    """The default at a dotted ``section.name`` (``"simulation.dt"``); KeyError if unknown."""
    node: Any = table()
    for part in key.split("."):
        node = node[part]
    return node

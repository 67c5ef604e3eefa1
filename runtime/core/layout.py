"""The layouts of the generated functions, read from ``generated/parameters.json`` and
``generated/controllers.json``.

Runtime code indexes states, inputs, parameters and reference rows by name through these and
takes their sizes from here, never from literal positions or sizes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from .artifacts import load_json


@dataclass(frozen=True)
class Names:
    """An ordered vector layout: the names of the entries and their units."""

    names: tuple[str, ...]
    units: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of ``name``; KeyError naming the known entries."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"{name!r} is not one of {', '.join(self.names)}") from None


def _names(records: list[dict[str, object]]) -> Names:
    ordered = sorted(records, key=lambda r: int(r["index"]))  # type: ignore[arg-type]
    return Names(tuple(str(r["name"]) for r in ordered),
                 tuple(str(r.get("unit", "")) for r in ordered))


@cache
def state() -> Names:
    """x of every generated function: ``parameters.json`` ``state``."""
    return _names(load_json("parameters.json")["state"])


@cache
def inputs() -> Names:
    """u (wheel torques): ``parameters.json`` ``input``."""
    return _names(load_json("parameters.json")["input"])


@cache
def parameters() -> Names:
    """p: ``parameters.json`` ``parameters``."""
    return _names(load_json("parameters.json")["parameters"])


@cache
def reference() -> Names:
    """ref rows of the controllers (the same for all of them): ``controllers.json``."""
    layouts = {_names(spec["ref"]) for spec in load_json("controllers.json").values()}
    if len(layouts) != 1:
        raise RuntimeError("generated/controllers.json: the controllers' ref layouts differ")
    return layouts.pop()

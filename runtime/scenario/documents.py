"""Scenario documents before their check: TOML read with one error wording, ``base``
inheritance (a scenario changes another) and changes (the CLI's ``--set``), each value
remembering where it came from (``origins``) so that errors name the user's file and line
(``file.toml:12``, ``sbtwr.core.toml_lines``), ``--set`` or the base."""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..core.errors import InputError, describe, did_you_mean, key
from ..core.schema import (
    path_kind,
)
from ..core.toml_lines import key_lines, located

SCENARIO_DIR = Path(__file__).resolve().parent / "bundled"


class ScenarioError(InputError):
    """A scenario is invalid; names the file, the field and the value."""


def available() -> dict[str, str]:
    """The bundled scenarios (``runtime/scenario/bundled/*.toml``): name -> one-line description.
    Any name is a valid ``load`` source."""
    out = {}
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        try:
            out[path.stem] = str(tomllib.loads(path.read_text()).get("description", ""))
        except tomllib.TOMLDecodeError:
            out[path.stem] = "(invalid TOML)"
    return out


def resolve(name_or_file: str | Path, where: str | None = None,
            field: str = "scenario") -> Path:
    """A bundled scenario by name, or a path to a TOML file; ScenarioError (naming ``where``
    and ``field``) otherwise. A directory is never a scenario: a name that is both a folder
    here and a bundled scenario (``line`` beside a folder ``./line``) is the bundled one."""
    text = str(name_or_file)
    path = Path(name_or_file)
    kind = path_kind(path)
    if kind == "file":
        return path
    bundled = SCENARIO_DIR / f"{text}.toml"
    if path.suffix != ".toml" and "/" not in text and path_kind(bundled) == "file":
        return bundled
    if kind == "dir":
        raise ScenarioError(describe(where, field, text, (
            "is a directory, not a scenario file, and no bundled scenario has that name; "
            f"{did_you_mean(text, available())}give a scenario TOML file or a bundled name")))
    names = list(available())
    if path.suffix == ".toml" or "/" in text:
        raise ScenarioError(describe(where, field, text, "no such file"))
    raise ScenarioError(describe(where, field, text, (
        f"no bundled scenario or file of that name; {did_you_mean(text, names)}"
        f"bundled: {', '.join(names)}")))


def key_paths(data: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Every dotted path in a document (tables and values)."""
    out = []
    for k, v in data.items():
        p = f"{prefix}.{key(k)}" if prefix else key(k)
        out.append(p)
        if isinstance(v, Mapping):
            out += key_paths(v, p)
    return out


#: Fields that replace each other: giving one (in a file over its base, or as a change) drops
#: the other.
ALTERNATIVES = {"initial.state": "initial.offset", "initial.offset": "initial.state"}


#: Tables replaced, not merged, when this key of theirs changes (another shape of reference
#: has other fields).
REPLACED_ON = {"reference": "shape"}


def merge(base: Mapping[str, Any], over: Mapping[str, Any], prefix: str = ""
           ) -> dict[str, Any]:
    """``over`` on top of ``base``: tables merged recursively, everything else replaced."""
    out = dict(base)
    for k, v in over.items():
        path = f"{prefix}{k}"
        other = ALTERNATIVES.get(path)
        if other and other.rsplit(".", 1)[0] == prefix.rstrip("."):
            if other.rsplit(".", 1)[1] not in over:  # both in one document: refused later
                out.pop(other.rsplit(".", 1)[1], None)
        old = out.get(k)
        tables = isinstance(v, Mapping) and isinstance(old, Mapping)
        switch = REPLACED_ON.get(path)
        if tables and switch and switch in v and v[switch] != old.get(switch):
            tables = False
        out[k] = merge(old, v, f"{path}.") if tables else v
    return out


def read_toml(path: Path) -> dict[str, Any]:
    """The TOML document of ``path`` (ScenarioError in one line if it cannot be read)."""
    return read_document(path)[0]


def read_document(path: Path) -> tuple[dict[str, Any], dict[str, int]]:
    """The TOML document of ``path`` and the line of each of its keys (``key_lines``)."""
    try:
        text = path.read_text()
        return tomllib.loads(text), key_lines(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: not valid TOML: {err}") from None
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{path}: not a text file ({err.reason})") from None
    except OSError as err:
        raise ScenarioError(f"{path}: cannot be read: {err.strerror}") from None


def with_base(data: dict[str, Any], where: str, base_dir: Path,
               seen: tuple[Path, ...], lines: Mapping[str, int] | None = None
               ) -> tuple[dict[str, Any], dict[str, str]]:
    """The document with its ``base`` merged under it, and the origin of every path:
    ``where``, or ``where:line`` given the lines of the document's keys (``read_document``)."""
    origins = located(where, key_paths(data), lines or {})
    base = data.pop("base", None)
    if base is None:
        return data, origins
    if not isinstance(base, str):
        raise ScenarioError(describe(origins["base"], "base", base,
                                     "must be a scenario name or file"))
    local = base_dir / base
    base_path = resolve(local if local.suffix == ".toml" or path_kind(local) == "file"
                        else base, origins["base"], "base")
    if base_path.resolve() in seen:
        raise ScenarioError(describe(origins["base"], "base", base, "makes a cycle"))
    base_doc, base_lines = read_document(base_path)
    inherited, inherited_origins = with_base(base_doc, str(base_path), base_path.parent,
                                              (*seen, base_path.resolve()), base_lines)
    for k in ("name", "description"):
        inherited.pop(k, None)
        inherited_origins.pop(k, None)
    return merge(inherited, data), {**inherited_origins, **origins}


def apply_changes(doc: dict[str, Any], origins: dict[str, str], changes: Mapping[str, Any],
           origin: str) -> None:
    """Set ``changes`` in ``doc``, in place: dotted keys (``"simulation.dt"``); a table value
    is merged into the table it changes, like a file over its base."""
    if not isinstance(changes, Mapping):
        raise ScenarioError(describe(origin, None, changes, "changes must be a mapping of "
                                     "field -> value"))
    for name, value in changes.items():
        parts = str(name).split(".")
        if not all(parts):
            raise ScenarioError(describe(origin, str(name), value, "not a field name "
                                         "(section.key)"))
        tab = doc
        for i, part in enumerate(parts[:-1]):
            nxt = tab.get(part)
            if nxt is None:
                nxt = tab[part] = {}
            elif not isinstance(nxt, Mapping):
                raise ScenarioError(describe(origin, str(name), value, (
                    f"{'.'.join(parts[: i + 1])} is not a table")))
            else:
                nxt = tab[part] = dict(nxt)
            tab = nxt
        old = tab.get(parts[-1])
        both_tables = isinstance(value, Mapping) and isinstance(old, Mapping)
        tab[parts[-1]] = merge(old, value, f"{name}.") if both_tables else value
        other = ALTERNATIVES.get(str(name))
        if other:
            tab.pop(other.rsplit(".", 1)[1], None)
        if not both_tables:  # replaced: the old value's fields are gone
            for p in [p for p in origins if p == name or p.startswith(f"{name}.")]:
                del origins[p]
        origins[str(name)] = origin
        if isinstance(value, Mapping):
            origins.update(dict.fromkeys(key_paths(value, str(name)), origin))

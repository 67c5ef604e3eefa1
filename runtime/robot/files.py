"""Robot files: resolving a robot's name or path, and reading its TOML, in one place.

A robot is given as a bundled name (``robots/<name>.toml``, e.g. ``hobby``) or a path to a TOML
file; both ``params.load`` and ``motors.load`` (and every command that takes ``--robot``) read it
through ``read``, so a missing file, a directory or bad TOML gives the same one-line error.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..core.errors import InputError, combined, show
from ..core.schema import path_kind
from ..core.toml_lines import key_lines, located

ROBOT_DIR = Path(__file__).resolve().parent / "robots"


def bundled() -> tuple[str, ...]:
    """The names of the bundled robots."""
    return tuple(sorted(p.stem for p in ROBOT_DIR.glob("*.toml")))


def resolve(source: str | Path) -> Path:
    """The file of a robot: a bundled name (without ``.toml`` or ``/``) or a path. A
    directory is never a robot file: a folder named like a bundled robot does not hide it."""
    path = Path(source)
    named = ROBOT_DIR / f"{source}.toml"
    if (path_kind(path) != "file" and path.suffix != ".toml" and "/" not in str(source)
            and path_kind(named) == "file"):
        return named
    return path


def read(source: str | Path, kind: type[InputError] = InputError) -> tuple[Path, dict[str, Any]]:
    """(path, document) of a robot file; ``kind`` (an InputError) for a file that does not
    exist, is a directory, cannot be read or is not valid TOML."""
    path = resolve(source)
    found = path_kind(path)
    if found != "file":
        what = "is a directory" if found == "dir" else "does not exist"
        raise kind(f"parameter file {show(str(path))} {what}: give a TOML file, 'table1' or a "
                   f"bundled robot ({', '.join(bundled())})")
    try:
        return path, _copy(_parsed(path))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise kind(f"{path}: not valid TOML: {err}") from None
    except OSError as err:
        raise kind(f"{path}: cannot be read: {err.strerror}") from None


#: Parsed robot files by their text: a study loads the same robot for every draw (twice: plant
#: and controller), and parsing its TOML was most of a scenario load. Keyed by the text read
#: (not the modification time, which can miss a rewrite within the clock's resolution).
_PARSED: dict[str, dict[str, Any]] = {}
_PARSED_MAX = 32


def _parsed(path: Path) -> dict[str, Any]:
    """The TOML of ``path``, parsed once while its text stays the same (callers get a copy)."""
    text = path.read_text()
    if text not in _PARSED:
        if len(_PARSED) >= _PARSED_MAX:
            _PARSED.clear()
        _PARSED[text] = tomllib.loads(text)
    return _PARSED[text]


def origins(path: Path) -> dict[str, str]:
    """Per dotted key path of a robot file (``motors.resistance``, ``parameters``), the place
    it is written, ``file:line`` (``core.toml_lines``); read once while the text stays the
    same."""
    text = path.read_text()
    if text not in _LINES:
        if len(_LINES) >= _PARSED_MAX:
            _LINES.clear()
        _LINES[text] = key_lines(text)
    return located(str(path), [], _LINES[text])


_LINES: dict[str, dict[str, int]] = {}


def problems(kind: type[InputError], where: str | None, found: Sequence[tuple[str, str]],
             places: Mapping[str, str] | None = None, prefix: str = "") -> InputError:
    """One error of ``kind`` for the problems ``found`` ((dotted key path, message without
    its place) each): each named by the place of its key in ``places`` (``origins``), else of
    the nearest table around it (a missing key: its table's header), else ``where``; all at
    once, one line each (``core.errors.combined``, at most ``MAX_ERRORS`` shown)."""
    places = places or {}
    errors = []
    for path, text in found:
        parts = path.split(".")
        near = next((places[q] for q in (".".join(parts[:k]) for k in range(len(parts), 0, -1))
                     if q in places), where)
        errors.append(kind(": ".join(x for x in (near, prefix + text) if x)))
    return combined(errors)


def _copy(value: Any) -> Any:
    """A copy of a parsed TOML value: its tables and arrays new, its scalars (immutable)
    shared; a fifth of ``copy.deepcopy``'s cost."""
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value

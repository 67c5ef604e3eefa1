"""Declarative checks of what users write: scenario, study and parameter documents, CLI options.

A spec (``Number``, ``Choice``, ``Text``, ``Array``, ``Map``, ``Table``, ``TableList``, ``Raw``)
checks one value at a location (``Loc``: the source it came from, a file, ``--set`` or a Python
mapping, and the dotted field) and returns it converted, with the defaults filled in. Every
failure is an ``InputError`` (of the location's kind) in one line: where, field, value, what is
allowed; an unknown key gets a "did you mean" suggestion. Adding a section to a document is
adding a ``Table`` to its spec.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from dataclasses import field as _field
from pathlib import Path
from typing import Any

from .errors import MISSING, InputError, bad, combined, did_you_mean, one_of
from .errors import key as quote

#: The default of a field that must be given.
REQUIRED: Any = MISSING


def path_kind(path: str | Path) -> str | None:
    """``"file"``, ``"dir"`` or None (nothing there, or not a usable path: too long, a NUL),
    for a path a user gave."""
    try:
        p = Path(path)
        return "file" if p.is_file() else "dir" if p.is_dir() else None
    except (OSError, ValueError):
        return None


@dataclass(frozen=True)
class Loc:
    """Where a value is: its source (a file, ``--set``, ...) and its dotted field.

    ``origins`` maps dotted fields to the source they came from when that differs from the
    document's (a scenario's ``base`` file, a ``--set`` override); children inherit their
    parent's source unless they have their own.
    """

    source: str | None
    field: str = ""
    kind: type[InputError] = InputError
    origins: Mapping[str, str] = _field(default_factory=dict)

    def child(self, key: str | int) -> Loc:
        name = (f"{self.field}[{key}]" if isinstance(key, int)
                else f"{self.field}.{quote(key)}" if self.field else quote(key))
        return Loc(self.origins.get(name, self.source), name, self.kind, self.origins)

    def error(self, value: Any, allowed: str) -> InputError:
        """The error of this location: ``<source>: <field> = <value>: <allowed>``."""
        return bad(self.source, self.field or None, value, allowed, self.kind)


class Spec:
    """A check of one value. ``default`` is used when the value is missing (``REQUIRED``: it
    must be given); ``help`` says what it is (with its unit)."""

    default: Any = REQUIRED
    help: str = ""

    def allowed(self) -> str:  # pragma: no cover - every spec overrides it
        raise NotImplementedError

    def check(self, value: Any, loc: Loc) -> Any:
        raise NotImplementedError  # pragma: no cover

    def _missing(self, loc: Loc) -> Any:
        if self.default is REQUIRED:
            raise loc.error(MISSING, f"required ({self.allowed()})")
        return self.default


def _fmt(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True)
class Number(Spec):
    """A finite real (or, ``integer``, an integer) within bounds, in ``unit``."""

    unit: str = ""
    default: Any = REQUIRED
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    integer: bool = False
    help: str = ""
    note: str = ""  # appended to what is allowed, e.g. "0.1 to 20 ms"
    nonzero: bool = False  # 0 is refused (a gear ratio)

    def allowed(self) -> str:
        what = "an integer" if self.integer else "a number"
        lo = (f"> {_fmt(self.gt)}" if self.gt is not None else
              f">= {_fmt(self.ge)}" if self.ge is not None else "")
        hi = (f"< {_fmt(self.lt)}" if self.lt is not None else
              f"<= {_fmt(self.le)}" if self.le is not None else "")
        if self.ge is not None and self.le is not None:
            rng = f"from {_fmt(self.ge)} to {_fmt(self.le)}"
        else:
            rng = " and ".join(p for p in (lo, hi, "!= 0" if self.nonzero else "") if p)
        unit = f" [{self.unit}]" if self.unit and self.unit != "1" else ""
        note = f" ({self.note})" if self.note else ""
        return f"must be {what}{' ' + rng if rng else ''}{unit}{note}"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            return self._missing(loc)
        ok_type = isinstance(value, int) if self.integer else isinstance(value, int | float)
        if isinstance(value, bool) or not ok_type:
            raise loc.error(value, self.allowed())
        try:
            f = float(value)
        except OverflowError:
            raise loc.error(value, self.allowed()) from None
        if not math.isfinite(f):
            raise loc.error(value, "not finite: " + self.allowed())
        if ((self.gt is not None and not f > self.gt) or (self.ge is not None and not f >= self.ge)
                or (self.lt is not None and not f < self.lt)
                or (self.le is not None and not f <= self.le) or (self.nonzero and f == 0.0)):
            raise loc.error(value, self.allowed())
        return int(value) if self.integer else f


def Integer(**kw: Any) -> Number:
    """``Number(integer=True, ...)``."""
    return Number(integer=True, **kw)


@dataclass(frozen=True)
class Choice(Spec):
    """One of a set of strings (``choices`` may be a callable, evaluated when checking)."""

    choices: Sequence[str] | Callable[[], Sequence[str]] = ()
    default: Any = REQUIRED
    help: str = ""

    def options(self) -> Sequence[str]:
        return self.choices() if callable(self.choices) else self.choices

    def allowed(self) -> str:
        return f"must be {one_of(self.options())}"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            return self._missing(loc)
        opts = self.options()
        if not isinstance(value, str) or value not in opts:
            hint = did_you_mean(value, opts) if isinstance(value, str) else ""
            raise loc.error(value, hint + self.allowed())
        return value


@dataclass(frozen=True)
class Boolean(Spec):
    """true or false."""

    default: Any = REQUIRED
    help: str = ""

    def allowed(self) -> str:
        return "must be true or false"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            return self._missing(loc)
        if not isinstance(value, bool):
            raise loc.error(value, self.allowed())
        return value


@dataclass(frozen=True)
class Text(Spec):
    """A string."""

    default: Any = REQUIRED
    help: str = ""
    nonempty: bool = False

    def allowed(self) -> str:
        return "must be a non-empty string" if self.nonempty else "must be a string"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            return self._missing(loc)
        if not isinstance(value, str) or (self.nonempty and not value.strip()):
            raise loc.error(value, self.allowed())
        return value


@dataclass(frozen=True)
class Array(Spec):
    """A list of items, of a given ``length`` (int or callable) or at least ``min_length``."""

    item: Spec = _field(default_factory=Number)
    length: int | Callable[[], int] | None = None
    min_length: int = 0
    default: Any = REQUIRED
    help: str = ""

    def allowed(self) -> str:
        n = self.length() if callable(self.length) else self.length
        count = f"{n} " if n is not None else ""
        least = f" (at least {self.min_length})" if self.min_length and n is None else ""
        return f"must be a list of {count}items{least}, each: {self.item.allowed()}"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            return self._missing(loc)
        n = self.length() if callable(self.length) else self.length
        if (not isinstance(value, list | tuple) or (n is not None and len(value) != n)
                or len(value) < self.min_length):
            raise loc.error(value, self.allowed())
        return [self.item.check(v, loc.child(i)) for i, v in enumerate(value)]


def _table(value: Any, loc: Loc, what: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise loc.error(value, f"must be a table ({what})")
    return value


def _unknown(loc: Loc, key: str, value: Any, known: Sequence[str], section: str) -> InputError:
    shown = ", ".join(known) if known else "none"
    return loc.child(key).error(
        value, f"unknown key; {did_you_mean(key, known)}known keys of {section}: {shown}")


@dataclass(frozen=True)
class Map(Spec):
    """A table of name -> value, every value checked by ``value``; ``keys`` (a sequence or a
    callable) restricts the names."""

    value: Spec = _field(default_factory=Number)
    keys: Sequence[str] | Callable[[], Sequence[str]] | None = None
    default: Any = _field(default_factory=dict)
    help: str = ""
    what: str = "name -> value"

    def allowed(self) -> str:
        return f"must be a table ({self.what})"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            return self._missing(loc)
        tab = _table(value, loc, self.what)
        known = self.keys() if callable(self.keys) else self.keys
        out = {}
        for k, v in tab.items():
            if known is not None and k not in known:
                raise _unknown(loc, k, v, known, f"[{loc.field}]")
            out[str(k)] = self.value.check(v, loc.child(k))
        return out


@dataclass(frozen=True)
class Table(Spec):
    """A table with known fields, each checked by its spec; unknown keys are refused (with a
    suggestion). Missing as a whole, it is the table of its fields' defaults (unless
    ``default`` is ``REQUIRED`` or ``None``)."""

    fields: Mapping[str, Spec] = _field(default_factory=dict)
    default: Any = _field(default_factory=dict)
    help: str = ""

    def allowed(self) -> str:
        return f"must be a table with keys {', '.join(self.fields)}"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            if self.default is REQUIRED or self.default is None:
                return self._missing(loc)
            value = self.default
        tab = _table(value, loc, "keys " + ", ".join(self.fields))
        section = f"[{loc.field}]" if loc.field else "the top level"
        # every error of the table at once (``combined``), not only the first
        errors = [_unknown(loc, str(k), v, list(self.fields), section) for k, v in tab.items()
                  if k not in self.fields]
        out = {}
        for k, spec in self.fields.items():
            try:
                out[k] = spec.check(tab.get(k, MISSING), loc.child(k))
            except InputError as err:
                errors.append(err)
        if errors:
            raise combined(errors)
        return out


@dataclass(frozen=True)
class TableList(Spec):
    """A list of tables (TOML ``[[name]]`` or ``[{...}, ...]``), each checked by ``item``."""

    item: Table = _field(default_factory=Table)
    default: Any = _field(default_factory=list)
    help: str = ""

    def allowed(self) -> str:
        return f"must be a list of tables with keys {', '.join(self.item.fields)}"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            return self._missing(loc)
        if not isinstance(value, list | tuple):
            raise loc.error(value, self.allowed())
        return [self.item.check(v, loc.child(i)) for i, v in enumerate(value)]


@dataclass(frozen=True)
class Anything(Spec):
    """Any value, passed on as given for its owner to check (e.g. gains, whose names and
    bounds depend on the controller)."""

    default: Any = REQUIRED
    help: str = ""

    def allowed(self) -> str:
        return "must be given"

    def check(self, value: Any, loc: Loc) -> Any:
        return self._missing(loc) if value is MISSING else value


@dataclass(frozen=True)
class Raw(Spec):
    """A table passed on unchecked to the module that owns its format (e.g. [reference])."""

    default: Any = REQUIRED
    help: str = ""
    what: str = "a table"

    def allowed(self) -> str:
        return f"must be {self.what}"

    def check(self, value: Any, loc: Loc) -> Any:
        if value is MISSING:
            return self._missing(loc)
        if not isinstance(value, Mapping):
            raise loc.error(value, self.allowed())
        return dict(value)

"""The errors sbtwr raises on purpose, under one root (``sbtwr.Error``), and the exit codes.

Every loader and validator raises ``InputError`` (or a subclass naming the kind of input) with a
one-line message: where (file, field), the value, and what is allowed. A tool a command needs and
does not find is a ``ToolMissingError``; a ``generated/`` that is missing, broken or stale for this
runtime is a ``GeneratedError``. The CLI prints each as ``sbtwr: error: <message>`` and exits
with the error's ``exit_code`` (``EXIT``); Python callers catch ``sbtwr.Error`` or a subclass.
"""

from __future__ import annotations

import contextlib
import difflib
import json
import re
import sys
import warnings
from collections.abc import Iterable, Iterator
from typing import Any

#: The exit status of every ``sbtwr`` command (the README's table).
EXIT = {
    "ok": 0,           # every run completed and met its [targets]
    "missed": 1,       # a robot fell or a target was missed
    "input": 2,        # a user error (one line on stderr)
    "internal": 3,     # a bug (the traceback is printed)
    "tool": 4,         # a tool the command needs is missing (compiler, emulator)
    "generated": 5,    # generated/ is missing, broken or stale: run `make derive`
    "interrupted": 130,  # Ctrl-C (SIGINT)
}


class Error(Exception):
    """The root of every error sbtwr raises on purpose; ``str(err)`` is one line."""

    exit_code: int = EXIT["internal"]


class InputError(Error, ValueError):
    """Invalid user input. ``str(err)`` is one line naming the place, the value and what is
    allowed."""

    exit_code = EXIT["input"]


class ToolMissingError(Error, RuntimeError):
    """A program a command needs (a C compiler, the cross compiler, QEMU) is not on PATH; the
    message names it and how to get it."""

    exit_code = EXIT["tool"]


class GeneratedError(Error, RuntimeError):
    """``generated/`` is missing, broken or does not match this runtime; the message says which
    file and that ``make derive`` rebuilds it."""

    exit_code = EXIT["generated"]


#: ``combined`` reports at most this many errors of one document.
MAX_ERRORS = 10


def combined(errors: list[InputError]) -> InputError:
    """One error for several of one document: the first's class, ``str`` still one line (the
    first message, then the others, at most ``MAX_ERRORS`` in all), the errors themselves in
    ``.errors`` (the CLI prints one line each)."""
    flat = [e for err in errors for e in getattr(err, "errors", [err])]
    if len(flat) == 1:
        return flat[0]
    rest = "; ".join(str(e) for e in flat[1:MAX_ERRORS])
    more = f"; and {len(flat) - MAX_ERRORS} more" if len(flat) > MAX_ERRORS else ""
    err = type(flat[0])(f"{flat[0]} (and {len(flat) - 1} more errors: {rest}{more})")
    err.errors = flat  # type: ignore[attr-defined]
    return err


class _Missing:
    """The value of a field that is not given."""

    def __repr__(self) -> str:
        return "<missing>"


MISSING: Any = _Missing()
#: Values are shown up to this many characters (a whole table in an error is no help).
MAX_VALUE_CHARS = 60


_BARE = re.compile(r"[A-Za-z0-9_-]+")


def key(name: Any) -> str:
    """A key as written in a dotted field: bare if it is a plain name, else quoted (as TOML
    quotes it), so a message stays on one line whatever the key holds."""
    text = str(name)
    if _BARE.fullmatch(text):  # ASCII letters, digits, _ and - (a scenario check asks often)
        return text
    return json.dumps(text)


def one_line(text: str) -> str:
    """``text`` with line breaks escaped (for messages built from others' text)."""
    return text.replace("\r", "\\r").replace("\n", "\\n")


def show(value: Any) -> str:
    """``repr(value)`` on one line, shortened to ``MAX_VALUE_CHARS``."""
    text = " ".join(repr(value).split())
    return text if len(text) <= MAX_VALUE_CHARS else text[: MAX_VALUE_CHARS - 3] + "..."


def describe(where: str | None, field: str | None, value: Any, allowed: str) -> str:
    """``"<where>: <field> = <value!r>: <allowed>"``, the parts that are given (``<field> is
    missing`` for ``MISSING``)."""
    if field is None:
        item = None
    elif value is MISSING:
        item = f"{field} is missing"
    else:
        item = f"{field} = {show(value)}"
    head = ": ".join(p for p in (where, item) if p)
    return f"{head}: {allowed}" if head else allowed


def bad(where: str | None, field: str | None, value: Any, allowed: str,
        kind: type[InputError] = InputError) -> InputError:
    """An ``InputError`` (or ``kind``) with the message of ``describe``."""
    return kind(describe(where, field, value, allowed))


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``"did you mean 'x'? "`` for the closest of ``choices`` (difflib), or ``""``."""
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f"did you mean {close[0]!r}? " if close else ""


def one_of(choices: Iterable[str]) -> str:
    """``"'a', 'b' or 'c'"``."""
    items = [repr(c) for c in choices]
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


@contextlib.contextmanager
def library_warnings(show: bool = False) -> Iterator[list[str]]:
    """Python warnings raised inside kept off stderr: matplotlib's, numpy's (its floating-point
    warnings in sbtwr's own arithmetic too), scipy's, casadi's, dask's. Each is recorded once per
    place as one line (``<category>: <message> (<file>:<line>)``) in the list yielded, and
    printed as ``sbtwr: debug: <line>`` when ``show`` (``--debug``). What a user must see is
    never a Python warning in sbtwr: it is a printed ``sbtwr: warning: ...`` line or an error.
    Worker processes forked inside inherit the filter."""
    seen: list[str] = []

    def record(message: Warning | str, category: type[Warning], filename: str, lineno: int,
               file: Any = None, line: str | None = None) -> None:
        text = f"{category.__name__}: {one_line(str(message))} ({filename}:{lineno})"
        seen.append(text)
        if show:
            print(f"sbtwr: debug: {text}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.simplefilter("default")  # once per place, whatever a library's filters say
        warnings.showwarning = record
        yield seen

"""The line of every key of a TOML document, for messages that name it (``file:line:``).

``tomllib`` gives values, not positions. ``key_lines`` scans the text once more (linear, no
second parser to keep in step: it only finds keys and skips values) and maps every dotted key
path, as ``sbtwr.core.schema.Loc`` names fields (``errors.key`` quoting, ``[i]`` for the i-th
element of an array), to the 1-based line where it is written: ``[table]`` and ``[[array]]``
headers (``faults[1]`` is the second ``[[faults]]``), dotted keys (``a.b = 1`` names ``a`` and
``a.b``), inline tables and arrays, also across lines. Text ``tomllib`` accepts is assumed; on
anything else the scan stops and returns what it found (a message then names the file
without a line), never raises.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping

from .errors import key as quote

_BARE = re.compile(r"[A-Za-z0-9_-]+")
_BASIC = re.compile(r'"(?:[^"\\\n]|\\.)*"')
_LITERAL = re.compile(r"'[^'\n]*'")
_SPACE = " \t"


class _StopError(Exception):
    """The scan met text it does not expect."""


class _Scan:
    """A cursor over the text: position, line, and the lines found."""

    def __init__(self, text: str) -> None:
        self.text, self.pos, self.line = text, 0, 1
        self.lines: dict[str, int] = {}

    def peek(self, n: int = 1) -> str:
        return self.text[self.pos:self.pos + n]

    def advance(self, n: int) -> None:
        self.line += self.text.count("\n", self.pos, self.pos + n)
        self.pos += n

    def spaces(self, newlines: bool = False) -> None:
        """Skip blanks (and, ``newlines``, line breaks and comments)."""
        while self.pos < len(self.text):
            c = self.text[self.pos]
            if c in _SPACE or (newlines and c in "\r\n"):
                self.advance(1)
            elif newlines and c == "#":
                end = self.text.find("\n", self.pos)
                self.advance((len(self.text) if end < 0 else end) - self.pos)
            else:
                return

    def note(self, path: str) -> None:
        self.lines.setdefault(path, self.line)

    def key(self) -> list[str]:
        """A dotted key's parts (bare, "basic" or 'literal')."""
        parts = []
        while True:
            self.spaces()
            m = (_BASIC.match(self.text, self.pos) or _LITERAL.match(self.text, self.pos)
                 or _BARE.match(self.text, self.pos))
            if m is None:
                raise _StopError
            raw = m.group()
            parts.append(json.loads(raw) if raw[0] == '"' else raw.strip("'"))
            self.advance(len(raw))
            self.spaces()
            if self.peek() != ".":
                return parts
            self.advance(1)

    def string(self) -> None:
        """Skip a string value (basic, literal, or either multi-line)."""
        for fence in ('"""', "'''"):
            if self.peek(3) == fence:
                end = self.pos + 3
                while True:
                    end = self.text.find(fence, end)
                    if end < 0:
                        raise _StopError
                    if fence == "'''" or self.text[end - 1] != "\\" or _escaped_quote(
                            self.text, end):
                        break
                    end += 1
                while self.text[end + 3:end + 4] == fence[0]:  # up to two quotes inside
                    end += 1
                self.advance(end + 3 - self.pos)
                return
        m = (_BASIC if self.peek() == '"' else _LITERAL).match(self.text, self.pos)
        if m is None:
            raise _StopError
        self.advance(len(m.group()))

    def value(self, path: str) -> None:
        """Skip the value at the cursor, noting the keys and elements inside it."""
        c = self.peek()
        if c in "\"'":
            self.string()
        elif c == "{":
            self.advance(1)
            self.spaces()
            while self.peek() != "}":
                self.pair(path)
                self.spaces()
                if self.peek() == ",":
                    self.advance(1)
                    self.spaces()
            self.advance(1)
        elif c == "[":
            self.advance(1)
            i = 0
            self.spaces(newlines=True)
            while self.peek() != "]":
                if not self.peek():
                    raise _StopError
                self.note(f"{path}[{i}]")
                self.value(f"{path}[{i}]")
                self.spaces(newlines=True)
                if self.peek() == ",":
                    self.advance(1)
                    i += 1
                    self.spaces(newlines=True)
            self.advance(1)
        else:  # a number, boolean or date: up to what ends a value
            m = re.compile(r"[^,\]}\n#]*").match(self.text, self.pos)
            if m is None or not m.group().strip():
                raise _StopError
            self.advance(len(m.group().rstrip()))

    def pair(self, prefix: str) -> None:
        """``key = value`` under ``prefix``."""
        path = prefix
        for part in self.key():
            path = f"{path}.{quote(part)}" if path else quote(part)
            self.note(path)
        if self.peek() != "=":
            raise _StopError
        self.advance(1)
        self.spaces()
        self.value(path)


def _escaped_quote(text: str, end: int) -> bool:
    """Whether the quote at ``end`` ends a multi-line basic string: an even number of
    backslashes before it."""
    n = 0
    while text[end - 1 - n] == "\\":
        n += 1
    return n % 2 == 0


def key_lines(text: str) -> dict[str, int]:
    """Dotted key path -> the 1-based line where it is first written (module docstring)."""
    scan = _Scan(text)
    counts: dict[str, int] = {}
    prefix = ""
    try:
        while True:
            scan.spaces(newlines=True)
            if scan.pos >= len(text):
                break
            if scan.peek() == "[":
                many = scan.peek(2) == "[["
                scan.advance(2 if many else 1)
                prefix, parts = "", scan.key()
                for j, part in enumerate(parts):  # [a.b] names a and a.b
                    prefix = f"{prefix}.{quote(part)}" if prefix else quote(part)
                    if j < len(parts) - 1 and prefix in counts:  # [a.b] after [[a]]
                        prefix = f"{prefix}[{counts[prefix]}]"
                    scan.note(prefix)
                if many:
                    i = counts[prefix] = counts.get(prefix, -1) + 1
                    prefix = f"{prefix}[{i}]"
                    scan.note(prefix)
                scan.advance(2 if many else 1)
            else:
                scan.pair(prefix)
    except (_StopError, ValueError, IndexError):
        pass
    return scan.lines


def located(where: str, paths: list[str], lines: Mapping[str, int]) -> dict[str, str]:
    """``where`` (a file) per path, ``where:line`` where the line is known; every path of
    ``lines`` (array elements too) is included."""
    out = {p: f"{where}:{lines[p]}" if p in lines else where for p in paths}
    out.update({p: f"{where}:{n}" for p, n in lines.items() if p not in out})
    return out


def file_of(where: str) -> str:
    """The file of an origin ``located`` made (``"a.toml:3"`` -> ``"a.toml"``); any other
    origin (``--set``, a file without a line) as it is."""
    head, sep, tail = where.rpartition(":")
    return head if sep and tail.isdigit() and head else where

"""The options of every command: declared once with their checks, units and defaults (``Opt``),
the parser that prints one-line errors, and the options several commands share.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

from ..core.errors import EXIT, InputError, describe
from ..core.schema import Loc, Number, Spec


@dataclass(frozen=True)
class Opt:
    """A command-line option: its flags, what it is, and (``spec``) how its value is checked
    (unit and default from the spec unless ``default`` says otherwise in words)."""

    flags: tuple[str, ...]
    help: str
    spec: Spec | None = None
    shown: str | None = None  # the default in words, where it is not a value
    kw: tuple[tuple[str, Any], ...] = ()

    @property
    def dest(self) -> str:
        return self.flags[-1].lstrip("-").replace("-", "_")

    def help_text(self) -> str:
        unit = getattr(self.spec, "unit", "")
        unit = f" [{unit}]" if unit and unit != "1" else ""
        kw = dict(self.kw)
        if self.shown is not None:
            default = self.shown
        elif kw.get("required"):
            default = "required"
        elif kw.get("default") is not None:
            default = str(kw["default"])
        elif kw.get("action") == "store_true":
            default = "off"
        elif self.spec is not None and self.spec.default is not None:
            d = self.spec.default
            default = " ".join(map(str, d)) if isinstance(d, list | tuple) else f"{d:g}" if (
                isinstance(d, float)) else str(d)
        else:
            default = "none"
        return f"{self.help}{unit} (default: {default})"


def opt(*flags: str, help: str, spec: Spec | None = None, shown: str | None = None,
        **kw: Any) -> Opt:
    """An option: argparse keywords in ``kw`` (``default`` the value), ``shown`` the default
    in words for the help."""
    return Opt(tuple(flags), help, spec, shown, tuple(kw.items()))


def checked(o: Opt, value: Any) -> Any:
    """A value given on the command line, converted (TOML) and checked by ``o.spec``."""
    from ..run import parse_value

    if o.spec is None or value is None or not isinstance(value, str):
        return value
    try:
        parsed = parse_value(value) if isinstance(o.spec, Number) else value
    except InputError:
        parsed = value
    return o.spec.check(parsed, Loc(None, o.flags[-1]))


class Parser(argparse.ArgumentParser):
    """argparse with sbtwr's one-line errors (exit status 2)."""

    def error(self, message: str) -> NoReturn:
        print(f"sbtwr: error: {message} (see `{self.prog} --help`)", file=sys.stderr)
        raise SystemExit(EXIT["input"])


def scenario_help() -> str:
    from ..scenario.scenarios import available

    return "bundled scenarios:\n" + "\n".join(f"  {k:<22} {v}" for k, v in available().items())


def set_pairs(items: Sequence[str] | None, flag: str = "--set") -> dict[str, Any]:
    """``["simulation.dt=0.002", ...]`` -> ``{"simulation.dt": 0.002}`` (TOML values)."""
    from ..run import parse_value

    out: dict[str, Any] = {}
    for item in items or ():
        key, eq, text = item.partition("=")
        if not eq or not key.strip():
            raise InputError(describe(None, flag, item, "must be section.key=value, e.g. "
                                      "simulation.dt=0.002 or controller.kind=fbfn"))
        try:
            out[key.strip()] = parse_value(text.strip())
        except InputError as err:
            raise InputError(describe(None, f"{flag} {key.strip()}", text, str(err))) from None
    return out


def common_opts() -> list[Opt]:
    return [opt("--debug", help="show the traceback of an error", action="store_true"),
            opt("--json", help="print the metrics as JSON on stdout (other output on stderr)",
                action="store_true"),
            opt("--quiet", help="no progress bars (they are drawn on stderr, and only when it "
                "is a terminal)", action="store_true")]


def figure_opts() -> list[Opt]:
    from ..core.schema import Integer

    return [opt("--figure-format", help="formats of the figures, comma-separated: png, pdf, "
                "svg (one or several)", default="png", metavar="FORMATS"),
            opt("--dpi", help="resolution of PNG figures (PDF and SVG are vector)",
                spec=Integer(default=None, ge=50, le=1200), shown="200")]


def force_opt() -> Opt:
    return opt("--force", help="replace a results folder written by `sbtwr demo`",
               action="store_true")


def set_opt(what: str) -> Opt:
    return opt("--set", help=f"change a field of {what}: section.key=value with a TOML value "
               "(simulation.dt=0.002, controller.kind=fbfn, controller.gains.k1=1.0); "
               "repeatable, checked like the file", metavar="KEY=VALUE", action="append",
               shown="no changes")

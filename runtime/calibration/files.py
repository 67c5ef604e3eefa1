"""The files of a calibration: the robot file, the scenarios and forms written as TOML text,
the robot file with its ``[odometry]`` (written to a temporary name, then renamed)."""

from __future__ import annotations

import json
import os
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..core.errors import InputError
from ..robot import files as robot_files
from ..robot import params
from ..robot.odometry import SETTINGS, Odometry


class CalibrationError(InputError):
    """A bad calibration input (names the file, the field and the value)."""


def robot(robot: str) -> tuple[Path, params.ParameterSet, dict[str, Any]]:
    """(file, its parameter set, its TOML document) of a bundled robot's name or a robot
    file (``sbtwr.robot.files``)."""
    path, doc = robot_files.read(robot, CalibrationError)
    try:
        pset = params.load(path)
    except params.ParameterError as err:
        raise CalibrationError(str(err)) from None
    return path, pset, doc


def robot_name(robot: str, path: Path) -> str:
    """How the written scenarios name the robot: a bundled name as given, a file by its
    absolute path (the scenarios are written elsewhere)."""
    return robot if path.parent == robot_files.ROBOT_DIR else str(path.resolve())


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    return "[" + ", ".join(_value(x) for x in v) + "]"


def toml_text(doc: Mapping[str, Any], header: str) -> str:
    """TOML of a document of scalars and one level of tables (a scenario, a form), after
    ``header`` (comment lines)."""
    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    tables = {k: v for k, v in doc.items() if isinstance(v, Mapping)}
    lines += [f"{k} = {_value(v)}" for k, v in doc.items() if k not in tables]
    for name, tab in tables.items():
        lines += ["", f"[{name}]", *(f"{k} = {_value(v)}" for k, v in tab.items())]
    return "\n".join(lines) + "\n"


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to a temporary name beside ``path`` and rename it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


_ODOMETRY_TABLE = re.compile(r"^\[odometry\][^\n]*\n(?:(?!\[)[^\n]*\n?)*", re.MULTILINE)


def with_odometry(robot_text: str, odo: Odometry, comment: str) -> str:
    """The robot file's text with its [odometry] table (replaced if it had one) at the end;
    everything else, comments included, as it was."""
    text = _ODOMETRY_TABLE.sub("", robot_text).rstrip("\n") + "\n\n"
    lines = [f"# {c}" for c in comment.splitlines()] + ["[odometry]"]
    lines += [f"{k} = {float(getattr(odo, k))!r}  # m" for k in SETTINGS]
    return text + "\n".join(lines) + "\n"


def read_form(path: Path) -> dict[str, Any]:
    """A filled form (TOML); CalibrationError if it cannot be read."""
    try:
        return tomllib.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError) as err:
        raise CalibrationError(f"{path}: cannot be read: {err}") from None
    except tomllib.TOMLDecodeError as err:
        raise CalibrationError(f"{path}: not valid TOML: {err}") from None

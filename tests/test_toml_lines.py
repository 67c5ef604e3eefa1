"""The line of each key of a TOML document (``sbtwr.core.toml_lines``): headers, dotted keys,
inline tables and arrays across lines, arrays of tables, strings that look like keys; every
key of every bundled file; never an exception."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from sbtwr.core.errors import key as quote
from sbtwr.core.toml_lines import file_of, key_lines, located

DOC = '''# a comment = 1
base = "circle"   # x = 2
[reference]
shape = 'circle'
radius.x = -1
"q k".y = 2
[sensors]
imu = { mount = [0.0, 0.0,
  0.10], gyro_noise = 8.7e-5, "a b" = {c = 1} }
s = """multi
line = 3 \\"""
"""
t = \'\'\'x
y\'\'\'
[[faults]]
kind = "a"
[[faults]]
kind = "b"
when = [ # comment
  {t = 1},
  {t = 2},
]
d = 1979-05-27 07:32:00
[ last . "table" ]
z = true
'''


def test_every_kind_of_key_is_found_on_its_line():
    tomllib.loads(DOC)  # valid TOML
    got = key_lines(DOC)
    assert got == {
        "base": 2, "reference": 3, "reference.shape": 4, "reference.radius": 5,
        "reference.radius.x": 5, 'reference."q k"': 6, 'reference."q k".y': 6, "sensors": 7,
        "sensors.imu": 8, "sensors.imu.mount": 8, "sensors.imu.mount[0]": 8,
        "sensors.imu.mount[1]": 8, "sensors.imu.mount[2]": 9, "sensors.imu.gyro_noise": 9,
        'sensors.imu."a b"': 9, 'sensors.imu."a b".c': 9, "sensors.s": 10, "sensors.t": 13,
        "faults": 15, "faults[0]": 15, "faults[0].kind": 16, "faults[1]": 17,
        "faults[1].kind": 18, "faults[1].when": 19, "faults[1].when[0]": 20,
        "faults[1].when[0].t": 20, "faults[1].when[1]": 21, "faults[1].when[1].t": 21,
        "faults[1].d": 23, "last": 24, "last.table": 24, "last.table.z": 25}


def _paths(data, prefix=""):
    for k, v in data.items():
        p = f"{prefix}.{quote(k)}" if prefix else quote(k)
        yield p, k
        if isinstance(v, dict):
            yield from _paths(v, p)
        elif isinstance(v, list):
            for i, item in enumerate(v):
                if isinstance(item, dict):
                    yield from _paths(item, f"{p}[{i}]")


ROOT = Path(__file__).resolve().parent.parent
BUNDLED = sorted((ROOT / "runtime").rglob("*.toml"))


@pytest.mark.parametrize("path", BUNDLED, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_key_of_every_bundled_file_is_on_a_line_that_names_it(path):
    text = path.read_text()
    lines, rows = key_lines(text), text.splitlines()
    for p, k in _paths(tomllib.loads(text)):
        assert p in lines, p
        assert k in rows[lines[p] - 1], (p, lines[p])


def test_tables_inside_an_array_of_tables():
    text = '[[a]]\nx = 1\n[a.b]\ny = 2\n[[a]]\n[[a.c]]\nz = 3\n'
    tomllib.loads(text)
    assert key_lines(text) == {"a": 1, "a[0]": 1, "a[0].x": 2, "a[0].b": 3, "a[0].b.y": 4,
                               "a[1]": 5, "a[1].c": 6, "a[1].c[0]": 6, "a[1].c[0].z": 7}


def test_located_names_the_file_and_the_line():
    assert located("a.toml", ["x", "y"], {"x": 3, "z[0]": 5}) == {
        "x": "a.toml:3", "y": "a.toml", "z[0]": "a.toml:5"}
    assert [file_of(w) for w in ("a.toml:3", "a.toml", "--set", "c:/x.toml:12", ":3")] == [
        "a.toml", "a.toml", "--set", "c:/x.toml", ":3"]


@given(st.text(max_size=200))
def test_any_text_gives_lines_never_an_exception(text):
    for line in key_lines(text).values():
        assert 1 <= line <= text.count("\n") + 1

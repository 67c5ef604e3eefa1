"""Property test of the input side: whatever a user writes, the loaders return a valid object
or raise ``InputError`` (one line), never anything else.

Hypothesis generates scenario and parameter documents, valid ones and mutated ones (keys
deleted, unknown keys added, values replaced by wrong types, NaN, infinities, huge and
negative numbers), parameter files, raw TOML text, variant labels and ``--set`` values. Loaders
only: nothing is simulated. 2,300 examples in all.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from sbtwr.control import controllers, gain_rules
from sbtwr.core import layout
from sbtwr.core.errors import InputError
from sbtwr.robot import params
from sbtwr.run import Variant, parse_value
from sbtwr.scenario import scenarios


def examples(n: int) -> settings:
    return settings(max_examples=n, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    """Where the generated files go (pytest's temporary directory, cleaned up by pytest)."""
    return tmp_path_factory.mktemp("hypothesis")


# Values a user might get wrong: wrong types, non-finite, huge, negative, empty.
WEIRD = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 10**400, -(10**400), 0, -1,
                     -0.0, 5e-324, True, False, "", "abc", "1.0", [], [1, 2], {}, {"a": 1},
                     "table1", "circle", "smc", "fbfn", "x" * 5000, "a\x00b", "/", ".",
                     [[0, 0], [1, 0]], [[0, 0], [0, 0]]]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.text(max_size=8),
)
KEYS = st.one_of(st.sampled_from(["duration", "reference", "initial", "plant", "controller",
                                  "simulation", "targets", "dt", "shape", "scale", "gains",
                                  "kind", "parameters", "events", "state", "offset", "base",
                                  "Mb", "k1", "t", "speed"]), st.text(min_size=1, max_size=6))


def _finite(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False)


# Numbers in a reference are bounded (references.MAGNITUDE), so mutated paths and turns with huge
# values (a ramp of 1.6e7 s, points at 1e162 m) are refused in one line like the rest.
PATH_SHAPES = ("waypoints", "turn")


@st.composite
def references(draw: Any) -> dict[str, Any]:
    shape = draw(st.sampled_from(["line", "circle", "figure8", *PATH_SHAPES]))
    ref: dict[str, Any] = {"shape": shape, "start": [draw(_finite(-5, 5)), draw(_finite(-5, 5))],
                           "ramp": draw(_finite(0, 5))}
    if shape == "line":
        ref.update(speed=draw(_finite(-1, 1)), heading=draw(_finite(-3, 3)))
    elif shape == "circle":
        ref.update(radius=draw(_finite(0.1, 10)), speed=draw(_finite(0, 1)),
                   direction=draw(st.sampled_from([1, -1])))
    elif shape == "waypoints":
        n = draw(st.integers(2, 5))
        xs = np.cumsum([0.0] + [draw(_finite(0.5, 3)) for _ in range(n - 1)])
        ref = {"shape": shape, "points": [[float(x), draw(_finite(-1, 1))] for x in xs],
               "speed": draw(st.sampled_from([-0.5, 0.3, 0.5])), "ramp": draw(_finite(0.5, 4))}
    elif shape == "turn":
        ref.update(angle=draw(st.sampled_from([-3.0, 1.5, 3.14])), rate=draw(_finite(0.1, 1)),
                   heading=draw(_finite(-3, 3)), ramp=draw(_finite(0.5, 4)))
    else:
        ref.update(size=draw(_finite(0.1, 5)), period=draw(_finite(5, 60)))
    return ref


@st.composite
def valid_scenarios(draw: Any) -> dict[str, Any]:
    """A document the loader must accept."""
    dt = draw(st.sampled_from([1e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2]))
    steps = draw(st.integers(min_value=1, max_value=20_000))
    kind = draw(st.sampled_from(controllers.kinds()))
    spec = {g["name"]: g for g in controllers.spec(kind)["gains"]}
    names = draw(st.lists(st.sampled_from([n for n in spec if n != controllers.PERIOD_GAIN
                                           and not spec[n].get("derived")]),
                          max_size=4, unique=True))
    gains = {n: draw(_finite(1e-3, 10)) if spec[n]["positive"] else draw(_finite(-10, 10))
             for n in names}
    # valid also means the relations between gains hold (controllers.json gain_rules)
    assume(not gain_rules.check(kind, {n: float(g["default"]) for n, g in spec.items()}
                                | gains))
    scale_keys = st.lists(st.sampled_from(["Mb", "Mw", "cz", "R", "b"]), max_size=3, unique=True)
    doc: dict[str, Any] = {
        "name": draw(st.text(max_size=10)),
        "duration": round(steps * dt, 12),
        "reference": draw(references()),
        "plant": {"scale": {k: draw(_finite(0.7, 1.3)) for k in draw(scale_keys)},
                  "friction": draw(_finite(0, 2)),
                  "events": [{"t": draw(_finite(0, 50)),
                              "scale": {k: draw(_finite(0.8, 1.2)) for k in draw(scale_keys)}}
                             for _ in range(draw(st.integers(0, 2)))]},
        "controller": {"kind": kind, "gains": gains},
        "simulation": {"dt": dt, "substeps": draw(st.integers(1, 4)),
                       "torque_limit": draw(_finite(0.1, 100)),
                       "fall_angle": draw(_finite(0.1, 1.5))},
        "targets": {"final_position_error_m": draw(_finite(0, 1))},
    }
    if draw(st.booleans()):
        doc["initial"] = {"offset": {"lateral": draw(_finite(-1, 1)),
                                     "heading": draw(_finite(-1, 1))}}
    else:
        doc["initial"] = {"state": [draw(_finite(-1, 1)) for _ in range(len(layout.state()))]}
    if draw(st.booleans()):
        doc = {"base": draw(st.sampled_from(["line", "circle", "figure8_payload"])),
               **{k: v for k, v in doc.items() if draw(st.booleans())
                  or k in ("duration", "simulation")}}
    return doc


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append((*prefix, k))
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append((*prefix, i))
            out += _paths(v, (*prefix, i))
    return out


def _container(doc: Any, path: tuple) -> Any:
    for p in path[:-1]:
        doc = doc[p]
    return doc


@st.composite
def mutated(draw: Any, base: st.SearchStrategy[dict[str, Any]]) -> dict[str, Any]:
    """A valid document with 1 to 3 mutations: a key deleted, a key added, a value replaced."""
    import copy

    doc = copy.deepcopy(draw(base))
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        op = draw(st.sampled_from(["delete", "add", "replace", "replace"]))
        if not paths:
            op = "add"
        if op == "add":
            targets = [()] + [p for p in paths if isinstance(_container(doc, (*p, 0)), dict)
                              and isinstance(_get(doc, p), dict)]
            where = draw(st.sampled_from(targets))
            _get(doc, where)[draw(KEYS)] = copy.deepcopy(draw(WEIRD))
            continue
        path = draw(st.sampled_from(paths))
        holder = _container(doc, path)
        if op == "delete":
            if isinstance(holder, dict):
                del holder[path[-1]]
            else:
                holder.pop(path[-1])
        else:
            holder[path[-1]] = copy.deepcopy(draw(WEIRD))
    return doc


def _get(doc: Any, path: tuple) -> Any:
    for p in path:
        doc = doc[p]
    return doc


def _check_scenario(sc: scenarios.Scenario) -> None:
    """What a loaded scenario guarantees."""
    assert math.isfinite(sc.duration) and sc.duration > 0
    assert 1 <= sc.steps <= scenarios.MAX_STEPS
    assert sc.steps * sc.sim.dt == pytest.approx(sc.duration, rel=1e-9)
    sc.sim.validate()
    assert sc.x0.shape == (len(layout.state()),) and np.all(np.isfinite(sc.x0))
    for p in (sc.plant, sc.controller_params):
        assert np.all(np.isfinite(p.vector()))
        params.validate(p.as_dict())
    for ev in sc.plant_events:
        assert math.isfinite(ev.t) and ev.t >= 0
    ctl = controllers.load(sc.controller_kind)
    g = ctl.gains(dict(sc.gains), dt=sc.sim.dt)
    assert np.all(np.isfinite(g))
    assert {k for k, _ in sc.targets} <= set(scenarios.metrics.target_names())


def _load(doc: Any) -> None:
    try:
        sc = scenarios.load(doc)
    except InputError as err:
        assert "\n" not in str(err) and str(err)
    else:
        _check_scenario(sc)


@examples(300)
@given(valid_scenarios())
def test_valid_scenarios_load(doc):
    _check_scenario(scenarios.load(doc))


@examples(500)
@given(mutated(valid_scenarios()))
def test_mutated_scenarios_load_or_raise_input_error(doc):
    _load(doc)


JSONISH = st.recursive(
    st.one_of(WEIRD, st.none().map(lambda _: 0)),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(KEYS, inner, max_size=4)),
    max_leaves=12,
)


@examples(200)
@given(st.dictionaries(KEYS, JSONISH, max_size=8))
def test_arbitrary_documents_load_or_raise_input_error(doc):
    _load(doc)


@st.composite
def parameter_docs(draw: Any) -> dict[str, Any]:
    base = params.table_i().as_dict()
    doc: dict[str, Any] = {k: v * draw(_finite(0.9, 1.1)) for k, v in base.items()}
    return draw(mutated(st.just(doc))) if draw(st.booleans()) else doc  # just(): copied


@examples(500)
@given(parameter_docs())
def test_parameter_documents_validate_or_raise_input_error(doc):
    try:
        p = params.load(doc)
    except InputError as err:
        assert "\n" not in str(err)
    else:
        v = p.vector()
        assert v.shape == (len(layout.parameters()),) and np.all(np.isfinite(v))
        spec = params.specs()
        assert all(p[n] > 0 for n, s in spec.items() if s.gt is not None)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f'"{k}" = {_toml_value(x)}' for k, x in v.items()) + "}"


@examples(150)
@given(parameter_docs(), st.booleans())
def test_parameter_files_through_a_scenario(work, doc, table):
    """A parameter file (TOML written from the document) named by a scenario."""
    f = work / "p.toml"
    body = "\n".join(f'"{k}" = {_toml_value(v)}' for k, v in doc.items()
                     if isinstance(k, str) and "\n" not in k)
    try:
        f.write_text(("[parameters]\n" if table else "") + body + "\n")
    except UnicodeEncodeError:
        return
    _load({"base": "line", "plant": {"parameters": str(f)}})


@examples(150)
@given(st.text(max_size=200))
def test_any_toml_text_loads_or_raises_input_error(work, text):
    f = work / "s.toml"
    try:
        f.write_text(text)
    except UnicodeEncodeError:
        return
    _load(f)
    try:
        params.load(f)
    except InputError:
        pass


@examples(150)
@given(st.one_of(st.text(max_size=30),
                 st.sampled_from(["smc", "fbfn", ":gains=paper", "fbfn:rules=9",
                                  "fbfn:nominal_weight=1,phi_s=2", "smc:model=plant",
                                  "smc:model=x", "fbfn:rules=0", "fbfn:k1=nan", "x:y",
                                  "smc:dt=0.002", "fbfn:rules=1e9", "smc:,,"])))
def test_variant_labels_parse_or_raise_input_error(text):
    try:
        v = Variant.parse(text)
    except InputError as err:
        assert "\n" not in str(err)
    else:
        assert Variant.parse(v.label) == v  # the label is the variant, both ways


@examples(100)
@given(st.text(max_size=30))
def test_set_values_parse_or_raise_input_error(text):
    try:
        parse_value(text)
    except InputError as err:
        assert "\n" not in str(err)

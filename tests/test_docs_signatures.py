"""Every signature the documentation and the generated JSON state, ``name(arg[n], ...) ->
(out[n], ...)`` for a generated function, matches the generated function: argument and output
names in order, and every size given (``[7]``, ``[7x2]``)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from sbtwr.core import artifacts

ROOT = Path(__file__).resolve().parent.parent
NAMES = artifacts.function_names()
CALL = re.compile(r"\b(?P<name>[a-z][a-z0-9_]*)\((?P<args>[^()]*)\)\s*->\s*"
                  r"(?P<outs>\([^()]*\)|[A-Za-z_]*\[[^\]]*\]|[A-Za-z_]+)")


def documents() -> dict[str, str]:
    """Where signatures are stated: READMEs, docs/, generated JSON (its string values)."""
    out = {str(p.relative_to(ROOT)): p.read_text()
           for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
                     *sorted((ROOT / "runtime").rglob("README.md")),
                     *sorted((ROOT / "derive").rglob("README.md")),
                     ROOT / "generated" / "c" / "README.md"] if p.is_file()}
    for path in sorted((ROOT / "generated").glob("*.json")):
        strings: list[str] = []

        def walk(node: object, strings: list[str] = strings) -> None:
            if isinstance(node, str):
                strings.append(node)
            elif isinstance(node, dict):
                for v in node.values():
                    walk(v)
            elif isinstance(node, list):
                for v in node:
                    walk(v)

        walk(json.loads(path.read_text()))
        out[str(path.relative_to(ROOT))] = "\n".join(strings)
    return out


def _size(text: str) -> int | None:
    """``"7"`` -> 7, ``"7x2"`` -> 14; None for a symbolic size (``E``, ``13 n``)."""
    m = re.fullmatch(r"\s*(\d+)(?:\s*x\s*(\d+))?\s*", text)
    return None if m is None else int(m.group(1)) * int(m.group(2) or 1)


def _items(text: str) -> list[tuple[str | None, int | None]]:
    """``"x[7], u, [3]"`` -> [("x", 7), ("u", None), (None, 3)] (a ``= [...]`` note dropped)."""
    out = []
    for item in re.split(r",\s*(?![^\[]*\])", text.strip().strip("()")):
        item = item.split("=")[0].strip()
        if not item:
            continue
        m = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_]*)?\s*(?:\[([^\]]*)\])?", item)
        if m is None:
            out.append((None, None))
        else:
            out.append((m.group(1), _size(m.group(2)) if m.group(2) else None))
    return out


def stated() -> list[tuple[str, str, str]]:
    """(document, function, the signature as written) for every signature of a generated
    function."""
    return [(doc, m.group("name"), m.group(0)) for doc, text in documents().items()
            for m in CALL.finditer(text) if m.group("name") in NAMES]


def mismatches(signature: str) -> list[str]:
    m = CALL.search(signature)
    f = artifacts.function(m.group("name"))
    have_in = [(f.name_in(i), f.numel_in(i)) for i in range(f.n_in())]
    have_out = [(f.name_out(i), f.numel_out(i)) for i in range(f.n_out())]
    bad = []
    for what, given, have in (("argument", _items(m.group("args")), have_in),
                              ("output", _items(m.group("outs")), have_out)):
        if len(given) != len(have):
            bad.append(f"{len(given)} {what}s, the function has {len(have)}")
            continue
        for (name, size), (real_name, real_size) in zip(given, have, strict=True):
            if name is not None and name != real_name:
                bad.append(f"{what} {name}: the function's is {real_name}")
            if size is not None and size != real_size:
                bad.append(f"{what} {name or real_name}[{size}]: the function's has {real_size}")
    return bad


def test_signatures_are_found():
    found = {name for _, name, _ in stated()}
    assert {"smc", "fbfn", "dynamics", "ekf", "sensors"} <= found


@pytest.mark.parametrize(("doc", "name", "signature"), stated())
def test_stated_signature_matches_the_generated_function(doc, name, signature):
    assert mismatches(signature) == [], f"{doc}: {signature}"


def test_the_check_sees_a_stale_size():
    assert mismatches("smc(x[7], ref[7], p[13], gains[17]) -> (u[2], diag[12])")
    assert mismatches("smc(x[7], ref[7], p[11], gains[14]) -> (u[2], diag[12])")
    assert mismatches("dynamics(x[7], u[2], p[13]) -> xdot[9]")
    assert not mismatches("smc(x[7], ref[7], p[13], gains[14]) -> (u[2], diag[12])")
    assert not mismatches("g(x, p) -> [7x2]")

"""The C backend's parts: printer, lowering (CSE, order, guards), rendering, golden files.

Golden files (``tests/golden/c/``) are the toy adaptive controller's rendered C
(``tests/c_toy.py``) and the track filter's checked unit: the test compares byte for byte;
``SBTWR_UPDATE_GOLDEN=1`` rewrites them.
The full generated/c is compared with a fresh ``make derive`` by ``test_generated.py``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import c_toy
import pytest
import sympy as sp
from sbtwr.core.artifacts import generated_dir
from sbtwr.derive.codegen.c.lower import lower
from sbtwr.derive.codegen.c.printer import SbtwrCPrinter, c_literal, is_atomic
from sbtwr.derive.codegen.c.render import check_controller
from sbtwr.derive.codegen.program import Arg, Out, Program

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = Path(__file__).resolve().parent / "golden" / "c"
a, b, c, d = sp.symbols("a b c d", real=True)
NAMES = {a: "a", b: "b", c: "c", d: "d"}


def _print(expr: sp.Expr) -> tuple[str, int]:
    return SbtwrCPrinter(NAMES).expression(expr)


@pytest.mark.parametrize(("expr", "code", "ops"), [
    (a + b * c, "a + (b * c)", 2),
    (a - 2, "a - SBTWR_R(2.0)", 1),
    (-a, "-a", 1),
    (a / b, "a / b", 1),
    (a * b / (c * d), "(a * b) / (c * d)", 3),
    (a**2, "a * a", 1),
    (a**-2, "SBTWR_R(1.0) / (a * a)", 2),
    (sp.sqrt(a), "SBTWR_SQRT(a)", 1),
    (1 / sp.sqrt(a), "SBTWR_R(1.0) / SBTWR_SQRT(a)", 2),
    (sp.atan2(a, b), "SBTWR_ATAN2(a, b)", 1),
    (sp.Rational(1, 2) * a, "SBTWR_R(0.5) * a", 1),
    (sp.exp(-a**2), "SBTWR_EXP(-(a * a))", 3),
    (sp.Min(a, sp.Max(b, c, evaluate=False), evaluate=False),
     "SBTWR_FMIN(a, SBTWR_FMAX(b, c))", 2),
    (sp.Piecewise((a, a > b), (b, True)), "(a > b) ? a : b", 0),
])
def test_printer_text_and_operation_count(expr, code, ops):
    assert _print(expr) == (code, ops)


def test_printer_parenthesises_every_mixed_operation():
    """MISRA 12.1: an operand that is itself an operation of another kind is parenthesised."""
    code, _ = _print((a + b) * (c - d) / (a * b + c) - sp.sin(a * b) * 3)
    assert code == ("(((a + b) * (c - d)) / (c + (a * b))) - "
                    "(SBTWR_R(3.0) * SBTWR_SIN(a * b))")
    # no operator of one precedence level next to an unparenthesised one of another
    flat = code
    while "(" in flat:
        flat = re.sub(r"\([^()]*\)", "_", flat)
    assert len({op for op in re.findall(r" ([-+*/]) ", flat)} & {"+", "-"}) == 0 or not (
        {op for op in re.findall(r" ([-+*/]) ", flat)} & {"*", "/"})


def test_literals_round_trip_and_carry_the_precision_macro():
    assert c_literal(0.1) == "SBTWR_R(0.1)" and c_literal(1e-6) == "SBTWR_R(1e-06)"
    assert c_literal(2.0) == "SBTWR_R(2.0)"
    assert float(c_literal(1 / 3)[8:-1]) == 1 / 3
    with pytest.raises(ValueError):
        c_literal(-1.0)
    assert is_atomic("SBTWR_SIN(a + b)") and is_atomic("x[3]") and not is_atomic("-a")


def test_printer_refuses_unknown_symbols_and_functions():
    with pytest.raises(KeyError, match="no C name"):
        _print(a + sp.Symbol("z"))
    with pytest.raises(NotImplementedError, match="besselj"):
        _print(sp.besselj(0, a))


def _toy_body():
    prog = c_toy.toy_program()
    return prog, lower(prog, {x.name: x.name for x in prog.args})


def test_lowering_defines_every_local_before_use_and_drops_dead_steps():
    _, body = _toy_body()
    defined: set[str] = set()
    for st in body.statements:
        used = set(re.findall(r"\b([A-Za-z_]\w*)\b", st.code))
        locals_used = {u for u in used if u in {s.target for s in body.locals}}
        assert locals_used <= defined, (st.target, locals_used - defined)
        if st.local:
            assert st.target not in defined
            defined.add(st.target)
    assert not any("LOG" in st.code or "unused" in st.target for st in body.statements)
    assert body.unused_args == ("ref",)


def test_lowering_guards_every_saturated_operand():
    """Each non-input operand of fmin/fmax is a named guard, folded into the NaN check."""
    _, body = _toy_body()
    guards = set(body.guards)
    assert {st.target for st in body.locals if st.guard} == guards
    for st in body.statements:
        for m in re.finditer(r"SBTWR_FM(?:IN|AX)\(([^(),]+), ([^(),]+)\)", st.code):
            for operand in m.groups():
                operand = operand.strip()
                assert (operand in guards or operand.startswith(("SBTWR_R", "-SBTWR_R"))
                        or re.fullmatch(r"(gains|p|x|ref|theta)\[\d+\]", operand)), operand


def test_lowering_counts_operations_once_per_statement():
    _, body = _toy_body()
    assert body.ops == sum(st.ops for st in body.statements) > 0
    shared = lower(Program("t", (Arg("in", (a, b)),),
                           (Out("o", sp.Matrix([sp.sin(a + b) * 2, sp.sin(a + b) * 3])),)),
                   {"in": "v"})
    assert shared.ops == 2 + 2  # a + b and sin once (CSE), then two products


def test_check_controller_rejects_unknown_signatures():
    prog = c_toy.toy_program()
    bad = Program("bad", (*prog.args[:4], Arg("weights", prog.args[4].symbols)), prog.outs,
                  prog.steps)
    with pytest.raises(ValueError, match="unknown argument/output 'weights'"):
        check_controller(bad)
    no_next = Program("bad2", prog.args, (prog.outs[0], prog.outs[2]), prog.steps)
    with pytest.raises(ValueError, match="theta and theta_next go together"):
        check_controller(no_next)


@pytest.mark.parametrize("name", ["sbtwr_common.h", "sbtwr_controller.h", "sbtwr_controller.c"])
def test_toy_adaptive_controller_matches_its_golden_file(name):
    text = c_toy.render_files()[name]
    golden = GOLDEN / name
    if os.environ.get("SBTWR_UPDATE_GOLDEN") == "1":
        golden.parent.mkdir(parents=True, exist_ok=True)
        golden.write_text(text)
    assert golden.exists(), "no golden file: run with SBTWR_UPDATE_GOLDEN=1 once"
    assert text == golden.read_text(), f"{name} differs from tests/golden/c/{name}"


@pytest.mark.parametrize("name", ["sbtwr_track.h", "sbtwr_track.c"])
def test_track_unit_matches_its_golden_file(name):
    """The checked unit of the gyro's track filter (issue #22), rendered from its Programs
    (derive/estimation/track.py) alone, byte for byte."""
    from sbtwr.derive.codegen.c import backend, config, render
    from sbtwr.derive.estimation.track import track_programs

    cfg = config.CConfig()
    (unit,) = [u for u in cfg.units if u.stem == "sbtwr_track"]
    fns = [render.checked_function(p, cfg, unit) for p in track_programs()]
    text = backend.render_functions(fns, cfg, unit)[name]
    golden = GOLDEN / name
    if os.environ.get("SBTWR_UPDATE_GOLDEN") == "1":
        golden.write_text(text)
    assert golden.exists(), "no golden file: run with SBTWR_UPDATE_GOLDEN=1 once"
    assert text == golden.read_text(), f"{name} differs from tests/golden/c/{name}"


def test_rendering_does_not_depend_on_the_hash_seed():
    code = ("import sys; sys.path.insert(0, 'tests'); import c_toy, hashlib; "
            "print(hashlib.sha256(repr(sorted(c_toy.render_files().items())).encode())"
            ".hexdigest())")
    digests = set()
    for seed in ("1", "2", "12345"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, check=True,
                             capture_output=True, text=True)
        digests.add(out.stdout.strip())
    assert len(digests) == 1


# -- the generated directory ---------------------------------------------------------------

C_FILES = ("sbtwr_controller.h", "sbtwr_controller.c", "sbtwr_model.h", "sbtwr_model.c",
           "sbtwr_sensors.h", "sbtwr_sensors.c", "sbtwr_estimator.h", "sbtwr_estimator.c")


@pytest.fixture(scope="module")
def cdir() -> Path:
    d = generated_dir() / "c"
    assert (d / "sbtwr_c.json").exists(), f"{d} has no generated C: run make derive"
    return d


@pytest.mark.parametrize("name", C_FILES)
def test_generated_c_headers_name_command_derivation_and_operation_count(cdir, name):
    head = (cdir / name).read_text()[:1500]
    assert "Generated by `make derive`" in head
    assert "derive/" in head and "Do not edit" in head
    assert re.search(r"Operations after CSE", head)
    for line in re.findall(r"^ \*   (sbtwr_\w+) (\d+)", head, re.M):
        assert int(line[1]) > 0


def test_generated_header_op_counts_match_the_manifest(cdir):
    import json

    api = json.loads((cdir / "sbtwr_c.json").read_text())["data"]
    head = (cdir / "sbtwr_controller.h").read_text()[:2000]
    for spec in api["controllers"].values():
        assert f" *   {spec['prefix']}_step {spec['ops']}\n" in head


#: Every file of the library: the units, and the header they share.
ALL_C_FILES = (*C_FILES, "sbtwr_drive.h", "sbtwr_drive.c", "sbtwr_motors.h", "sbtwr_motors.c",
               "sbtwr_track.h", "sbtwr_track.c", "sbtwr_common.h")


def test_every_unit_shares_the_common_header(cdir):
    """Each unit's header includes sbtwr_common.h (not another unit's header) and each .c
    asks for its library part (SBTWR_LIBRARY_SOURCE) before including anything, so the flag
    guard and the numeric helpers are written once, in sbtwr_common.h."""
    units = sorted(p.name for p in cdir.glob("sbtwr_*.[ch]") if p.name != "sbtwr_common.h")
    assert set(units) == set(ALL_C_FILES) - {"sbtwr_common.h"}
    common = (cdir / "sbtwr_common.h").read_text()
    for needle in ("typedef SBTWR_REAL_TYPE sbtwr_real;", "typedef int32_t sbtwr_status;",
                   "#define SBTWR_N_PARAMS", "#pragma float_control(precise, on)",
                   "static inline sbtwr_bits sbtwr_nonfinite(", "static inline _Bool sbtwr_enter("):
        assert common.count(needle) == 1, needle
    for name in units:
        text = (cdir / name).read_text()
        includes = re.findall(r'^#include "([^"]+)"', text, re.M)
        if name.endswith(".h"):
            assert includes == ["sbtwr_common.h"], (name, includes)
        else:
            assert includes == ["sbtwr_common.h", name[:-2] + ".h"], (name, includes)
            first = re.search(r"^#(?!define SBTWR_LIBRARY_SOURCE 1$).*$", text, re.M)
            assert first and first.group(0).startswith('#include "sbtwr_common.h"'), name
        for needle in ("#pragma float_control", "__FAST_MATH__", "sbtwr_bits_of(sbtwr_real v)",
                       "sbtwr_all_valid(const sbtwr_real v[]", "sbtwr_expf(float x)"):
            assert needle not in text, (name, needle)


@pytest.mark.parametrize("name", ALL_C_FILES)
def test_generated_c_uses_only_the_allowed_headers_and_no_heap(cdir, name):
    text = (cdir / name).read_text()
    includes = set(re.findall(r'^#include [<"]([^>"]+)[>"]', text, re.M))
    assert includes <= {"math.h", "stdint.h", "stddef.h", "string.h", *ALL_C_FILES}
    assert not re.search(r"\b(malloc|calloc|realloc|free|printf)\b", text)
    # static only for functions and const tables: no static mutable state
    for m in re.finditer(r"^\s*static (.*)$", text, re.M):
        decl = m.group(1)
        assert decl.startswith(("const ", "_Bool ", "void ", "inline ")), decl
    code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    doubles = [ln.strip() for ln in code.splitlines() if re.search(r"\bdouble\b", ln)]
    assert doubles in ([], ["#define SBTWR_REAL_TYPE double"])  # the type only via the macro


# -- one function calling another (derive.codegen.c.reuse) --------------------------------

def test_reuse_replaces_only_the_shared_outputs():
    from sbtwr.derive.codegen.c.reuse import reuse_outputs
    a, b = sp.symbols("a b", real=True)
    args = (Arg("v", (a, b)),)
    callee = Program("inner", args, (Out("y", sp.Matrix([sp.sin(a) * b, a + b])),))
    caller = Program("outer", args, (Out("r", sp.Matrix([a + b, sp.cos(b), sp.sin(a) * b])),))
    lowered, extra = reuse_outputs(caller, callee)
    (y,) = extra
    assert y.name == "inner_y" and len(y.symbols) == 2
    assert list(lowered.outs[0].exprs) == [y.symbols[1], sp.cos(b), y.symbols[0]]
    with pytest.raises(ValueError, match="shares no output"):
        reuse_outputs(Program("other", args, (Out("r", sp.Matrix([sp.cos(a)])),)), callee)
    with pytest.raises(ValueError, match="argument 'v'"):
        reuse_outputs(Program("other", (Arg("v", (b, a)),), caller.outs), callee)


@pytest.mark.tools("cc")
def test_readings_calls_sensors_and_gives_the_same_values():
    # the generated sbtwr_readings prints none of sbtwr_sensors' arithmetic again (issue #18:
    # the pair the duplicate finder showed) and reads, in double, what CasADi's readings does
    import ctypes

    import numpy as np
    from sbtwr.core import artifacts, cbuild

    src = (generated_dir() / "c" / "sbtwr_sensors.c").read_text()
    body = src[src.index("void sbtwr_readings("):]
    assert "sbtwr_sensors(x, xdot, p, mount, phi," in body and "SBTWR_SIN" not in body
    c = generated_dir() / "c"
    sources = {n: (c / n).read_text() for n in ("sbtwr_sensors.c", "sbtwr_sensors.h",
                                                "sbtwr_common.h")}
    lib = ctypes.CDLL(str(cbuild.build_shared(sources, "readings_check",
                                              extra_flags=("-DSBTWR_DOUBLE",))))
    fn = artifacts.function("readings")
    rng = np.random.default_rng(7)
    dp = ctypes.POINTER(ctypes.c_double)
    for _ in range(20):
        ins = [rng.uniform(-1.0, 1.0, fn.size1_in(j)) + (2.0 if j == 2 else 0.0)
               for j in range(fn.n_in())]
        out = np.zeros(fn.size1_out(0))
        lib.sbtwr_readings_f64(*(np.ascontiguousarray(v).ctypes.data_as(dp) for v in ins),
                           out.ctypes.data_as(dp))
        want = np.asarray(fn(*ins)).ravel()
        np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-12)

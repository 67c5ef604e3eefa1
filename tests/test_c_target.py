"""The generated controllers on an emulated Cortex-M4F (QEMU mps2-an386) against the host.

Golden inputs (closed-loop states of the circle scenario and random states, with perturbed
parameters, gains and theta) are compiled into ``tests/csrc/target_golden.c`` as bit patterns;
its outputs come back as bit patterns and are compared with the host build of the same
precision (``runtime.cctl``), in units in the last place (ulp) of each output's typical size.

Bound. Arithmetic (+ - * /, sqrt) is IEEE-exact on both (the M4's FPv4 for float, libgcc's
soft-float for double; ``-std=c99`` keeps GCC from fusing multiply-adds), so the two can differ
only where libm does: newlib's sinf/cosf/atan2f/expf (and the double versions) may differ from
glibc's by an ulp, and such a difference propagates through the step's arithmetic, amplified
where the law is ill-conditioned (a flat "few ulp" on the outputs does not hold: one ulp of an
atan2 becomes hundreds in phi3 at some random states). So the bound is computed: the host is
rebuilt with every libm result moved by one ulp (all up, all down, and four pseudo-random
mixes per call site), sigma_j is the largest change of output j over those builds, and the
target must satisfy |target - host| <= 2 sigma_j + 2 ulp(max(|host|, 1e-3 s_j)) (two libm
ulps per call, and the rounding of the output itself; s_j the RMS of output j). Measured, most
outputs are bit-identical.
"""

from __future__ import annotations

import re
from pathlib import Path

import c_support
import numpy as np
import pytest
import tools
from sbtwr.control import controllers
from sbtwr.host_c import controllers as cctl
from sbtwr.host_c.sil import SilLoop
from sbtwr.robot.params import table_i
from sbtwr.run import gains_for
from sbtwr.scenario import scenarios
from sbtwr.target import qemu

pytestmark = [pytest.mark.slow, pytest.mark.tools(*tools.CORTEX_M4F)]

HARNESS = Path(__file__).resolve().parent / "csrc" / "target_golden.c"
LIBM = ("SIN", "COS", "TAN", "ASIN", "ACOS", "ATAN", "ATAN2", "SINH", "COSH", "TANH", "EXP",
        "LOG", "POW")  # correctly rounded or exact, not perturbed: SQRT, FABS, FMIN, FMAX
MODES = ("up", "down", "mix1", "mix2", "mix3", "mix4")
BITS = {"float": (np.uint32, np.float32, 8), "double": (np.uint64, np.float64, 16)}


def golden_inputs(name: str, n_random: int = 10):
    """(x, ref, p, gains, theta) rows: 6 states of the circle run, n_random random ones."""
    ctl = controllers.load(name)
    sc = scenarios.load("circle")
    res = SilLoop("smc", sc.sim).run(sc.x0, sc.reference_samples(),
                                            sc.plant_schedule(), sc.controller_params.vector(),
                                            gains_for(sc))
    idx = [0, 1000, 3000, 10000, 25000, 39900]
    rng = np.random.default_rng(777)
    xr, rr, pr, gr = c_support.random_inputs(rng, n_random, table_i().vector(), ctl.gains())
    x = np.vstack([res.x[idx], xr])
    ref = np.vstack([res.ref[idx], rr])
    p = np.vstack([np.tile(table_i().vector(), (len(idx), 1)), pr])
    g = np.vstack([np.tile(ctl.gains(), (len(idx), 1)), gr])
    th = (c_support.random_theta(rng, controllers.initial_theta(ctl), len(x)) if ctl.adaptive
          else np.zeros((len(x), 0)))
    if ctl.adaptive:  # set_theta accepts only a theta inside the update's projection box
        bounds = cctl.manifest()["controllers"][name]["theta_bounds"]
        th = np.array([c_support.project_theta(th[k], g[k], bounds) for k in range(len(x))])
    return x, ref, p, g, th


def _c_array(name: str, rows: np.ndarray, real: str) -> str:
    ubits, ftype, width = BITS[real]
    bits = rows.astype(ftype).view(ubits)
    suffix = "u" if real == "float" else "ull"
    body = ",\n".join("{" + ", ".join(f"0x{int(v):0{width}x}{suffix}" for v in row) + "}"
                      for row in bits)
    dims = f"[{rows.shape[0]}][{max(rows.shape[1], 1)}]"
    return f"static const g_bits {name}{dims} = {{\n{body}\n}};\n"


def _golden_header(spec: dict, inputs, real: str) -> str:
    x, ref, p, g, th = inputs
    out = [f"#define G_STATE {spec['state_type']}", f"#define G_INIT {spec['init']}",
           f"#define G_STEP {spec['step']}", f"#define G_N_GAINS {spec['n_gains']}u",
           f"#define G_N_DIAG {spec['n_diag']}u", f"#define G_N_THETA {spec['n_theta']}u",
           "#define G_DIAG_ARG(d) , d" if spec["n_diag"] else "#define G_DIAG_ARG(d)",
           f"#define GOLDEN_N {len(x)}u",
           f"typedef {'uint32_t' if real == 'float' else 'uint64_t'} g_bits;"]
    if spec["n_theta"]:
        out.append(f"#define G_SET_THETA {spec['set_theta']}")
        out.append(f"#define G_THETA {spec['theta']}")
    out += [_c_array("golden_x", x, real), _c_array("golden_ref", ref, real),
            _c_array("golden_p", p, real), _c_array("golden_gains", g, real)]
    if spec["n_theta"]:
        out.append(_c_array("golden_theta", th, real))
    return "\n".join(out) + "\n"


def _ordered(bits: np.ndarray, real: str) -> np.ndarray:
    """Bit patterns -> integers ordered like the reals (adjacent floats differ by 1)."""
    signed = bits.view(np.int32 if real == "float" else np.int64).astype(object)
    top = -(2 ** (31 if real == "float" else 63))
    return np.array([v if v >= 0 else top - v for v in signed], dtype=object)


def _run_target(tmp_path: Path, name: str, real: str, inputs) -> tuple[np.ndarray, np.ndarray]:
    d = c_support.cdir()
    spec = cctl.manifest(d)["controllers"][name]
    (tmp_path / "golden.h").write_text(_golden_header(spec, inputs, real))
    elf = qemu.build_elf([HARNESS, d / "sbtwr_controller.c"], tmp_path / f"{name}-{real}.elf",
                         include_dirs=[d, tmp_path],
                         defines={"SBTWR_DOUBLE": None} if real == "double" else {},
                         opt="-O2")
    run = qemu.run_elf(elf, timeout=120)
    assert run.returncode == 0, run.stderr
    lines = [ln.split() for ln in run.stdout.splitlines() if re.match(r"^-?\d+ ", ln)]
    assert len(lines) == len(inputs[0])
    status = np.array([int(ln[0]) for ln in lines])
    ubits = BITS[real][0]
    values = np.array([[int(v, 16) for v in ln[1:]] for ln in lines], dtype=np.uint64)
    return status, values.astype(ubits)


def _perturbed_library(tmp_path: Path, real: str, mode: str) -> cctl.CLibrary:
    """The host library with every libm result of the chosen precision moved by one ulp."""
    d = c_support.cdir()
    out = tmp_path / f"libm-{real}-{mode}"
    out.mkdir()
    for name in ("sbtwr_controller.c", "sbtwr_controller.h", "sbtwr_c.json"):
        (out / name).write_text((d / name).read_text())
    suffix = "f" if real == "float" else ""
    if mode in ("up", "down"):
        direction = "INFINITY" if mode == "up" else "-INFINITY"
    else:
        seed = (0x9E3779B9 * int(mode[-1])) % 2**32
        direction = (f"((((((unsigned)__LINE__ + {seed}u) * 2654435761u) >> 17) & 1u) != 0u "
                     "? INFINITY : -INFINITY)")
    header = (d / "sbtwr_common.h").read_text()  # the math macros
    for fn in LIBM:
        pat = re.compile(rf"^#define SBTWR_{fn}\((a(?:, b)?)\) ({fn.lower()}{suffix})\((.*)\)$",
                         re.M)
        header = pat.sub(lambda m, fn=fn: f"#define SBTWR_{fn}({m[1]}) nextafter{suffix}("
                                         f"{m[2]}({m[3]}), {direction})", header)
    (out / "sbtwr_common.h").write_text(header)
    return cctl.CLibrary(real, out)


def _host(lib: cctl.CLibrary, name: str, real: str, inputs) -> tuple[list[int], np.ndarray]:
    c = lib.controller(name)
    ftype = BITS[real][1]
    rows, status = [], []
    for x, ref, p, g, th in zip(*inputs, strict=True):
        st, u, th_next, diag = c.evaluate(x.astype(ftype), ref.astype(ftype), p.astype(ftype),
                                          g.astype(ftype), th.astype(ftype) if th.size else None)
        status.append(st)
        rows.append(np.concatenate([u, diag, th_next]).astype(ftype))
    return status, np.array(rows)


@pytest.mark.parametrize("real", ["float", "double"])
@pytest.mark.parametrize("name", ["smc", "fbfn"])
def test_target_matches_host_within_the_libm_envelope(tmp_path, name, real):
    inputs = golden_inputs(name)
    status, target_bits = _run_target(tmp_path, name, real, inputs)
    ubits, ftype, _ = BITS[real]
    host_status, host = _host(cctl.library(real), name, real, inputs)
    np.testing.assert_array_equal(status, host_status)
    assert np.all(status == 0)
    target = target_bits.view(ftype)
    assert target.shape == host.shape
    sigma = np.zeros(host.shape)
    for mode in MODES:
        _, h = _host(_perturbed_library(tmp_path, real, mode), name, real, inputs)
        sigma = np.maximum(sigma, np.abs(h.astype(float) - host.astype(float)))
    hv, tv = host.astype(float), target.astype(float)
    scale = np.maximum(np.abs(hv), 1e-3 * np.sqrt(np.mean(hv**2, axis=0)))
    ulp = np.spacing(scale.astype(ftype)).astype(float)
    diff = np.abs(tv - hv)
    identical = float(np.mean(host.view(ubits) == target_bits))
    print(f"{name} {real}: {identical:.1%} bit-identical, max {np.max(diff / ulp):.0f} ulp, "
          f"max (|diff| - 2 sigma) / ulp = {np.max((diff - 2 * sigma) / ulp):.2f}")
    excess = diff - (2 * sigma + 2 * ulp)
    assert excess.max() <= 0, np.unravel_index(excess.argmax(), excess.shape)
    assert identical > 0.5

"""The generated C under the optimisation flags firmware builds use (issue #13, defect 1).

The matrix: gcc and clang x -O2, -Os, -O3, -O2 -funsafe-math-optimizations, -O2
-fno-honor-nans x float and double, each controller through ``tests/csrc/contract_harness.c``
(NaN, inf and finite-overflow inputs): never SBTWR_OK with a non-finite output, NaN input
always refused. The library is compiled with the flags, the harness without them. The flags
that cannot keep the contract (-ffast-math, -ffinite-math-only) must fail to compile with the
library's #error. Also here: the ABI guard (a float object does not link into a double
application), C++ linkage, and the fixed-width status type.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import c_support
import pytest
from sbtwr.estimation import estimators, measurement
from sbtwr.host_c import controllers as cctl
from sbtwr.robot import motors
from sbtwr.target import qemu

HARNESS = Path(__file__).resolve().parent / "csrc" / "contract_harness.c"
EST_HARNESS = Path(__file__).resolve().parent / "csrc" / "estimator_harness.c"
FLAGS = ("-O2", "-Os", "-O3", "-O2 -funsafe-math-optimizations", "-O2 -fno-honor-nans")
REFUSED = ("-ffast-math", "-ffinite-math-only")


def _config(spec: dict) -> str:
    lines = [f"#define C_STATE {spec['state_type']}", f"#define C_INIT {spec['init']}",
             f"#define C_STEP {spec['step']}", f"#define C_DEFAULT_GAINS {spec['default_gains']}",
             f"#define C_N_DIAG {spec['n_diag']}", f"#define C_N_THETA {spec['n_theta']}",
             f"#define C_TAU_MAX {spec['gains'].index('tau_max')}",
             "#define C_DIAG_ARG(d) , d" if spec["n_diag"] else "#define C_DIAG_ARG(d)"]
    if spec["n_theta"]:
        lines.append(f"#define C_COPY_THETA {spec['copy_theta']}")
    return "\n".join(lines) + "\n"


def _real_flag(real: str) -> list[str]:
    return ["-DSBTWR_DOUBLE"] if real == "double" else []


@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize("flags", FLAGS)
@pytest.mark.parametrize("cc", c_support.COMPILERS)
def test_no_flag_gives_ok_with_a_non_finite_output(tmp_path, cc, flags, real):
    c_support.need(cc)
    if cc == "gcc" and "-fno-honor-nans" in flags:
        pytest.skip("GCC has no -fno-honor-nans (its -ffinite-math-only is refused: below)")
    d = c_support.cdir()
    obj = tmp_path / "lib.o"
    # the library compiled once per (compiler, flags, source) and kept in the build cache
    proc = c_support.cached_object(cc, [*flags.split(), *_real_flag(real)],
                                   d / "sbtwr_controller.c", obj)
    assert proc.returncode == 0, proc.stderr
    for name, spec in cctl.manifest(d)["controllers"].items():
        work = tmp_path / name
        work.mkdir()
        (work / "contract_config.h").write_text(_config(spec))
        exe = work / "harness"
        c_support.cached_program(cc, ["-O1", *_real_flag(real)], [(HARNESS, (d, work))], exe,
                                 (obj,))
        run = subprocess.run([str(exe)], capture_output=True, text=True, check=False)
        assert run.returncode == 0, f"{name} {cc} {flags} {real}:\n{run.stdout}"
        m = re.search(r"cases=(\d+) failures=0 ok=(\d+) numeric=(\d+)", run.stdout)
        assert m and int(m.group(2)) >= 2 and int(m.group(3)) >= 1, run.stdout


def _est_config(spec: dict) -> str:
    diag = spec["covariance"]["diagonal"]
    return "\n".join([
        f"#define E_STATE {spec['state_type']}", f"#define E_INIT {spec['init']}",
        f"#define E_STEP {spec['step']}", f"#define E_ESTIMATE {spec['estimate']}",
        f"#define E_DEFAULT_CONFIG {spec['default_config']}", f"#define E_N_EST {spec['n_est']}",
        f"#define E_N_COV {len(diag)}", f"#define E_COV_DIAG {', '.join(map(str, diag))}",
        # every group's bit, the group of each entry of z (the registry's layout), a motor
        # (the bundled hobby robot's) for the groups that read V and m
        f"#define E_ALL {sum(spec['sample_bits'].values())}u",
        "#define E_Z_GROUP " + ", ".join(_z_groups(spec)),
        "#define E_MOTOR " + ", ".join(repr(float(v)) for v in
                                       motors.load("hobby").vector())]) + "\n"


def _z_groups(spec: dict) -> list[str]:
    """The bit of the group of each entry of z, in z's order."""
    est = estimators.load("ekf")
    out = []
    for e in measurement.z_entries():
        bit = spec["sample_bits"][e.group.upper()]
        out += [f"{bit}u"] * e.size
    assert len(out) == est.function.size1_in(4)
    return out


@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize("flags", FLAGS)
@pytest.mark.parametrize("cc", c_support.COMPILERS)
def test_no_flag_gives_an_estimator_ok_with_a_non_finite_output(tmp_path, cc, flags, real):
    """The estimators (issue #10) under the same matrix: NaN/inf inputs refused with the
    estimate untouched, finite extremes never SBTWR_OK (or SBTWR_REINIT) with a non-finite
    estimate or a variance not > 0 (``tests/csrc/estimator_harness.c``)."""
    c_support.need(cc)
    if cc == "gcc" and "-fno-honor-nans" in flags:
        pytest.skip("GCC has no -fno-honor-nans (its -ffinite-math-only is refused: below)")
    d = c_support.cdir()
    obj = tmp_path / "est.o"
    proc = c_support.cached_object(cc, [*flags.split(), *_real_flag(real)],
                                   d / "sbtwr_estimator.c", obj)
    assert proc.returncode == 0, proc.stderr
    ctl = tmp_path / "ctl.o"  # sbtwr_table1_params (built without the flags: not under test)
    proc = c_support.cached_object(cc, ["-O1", *_real_flag(real)], d / "sbtwr_controller.c", ctl)
    assert proc.returncode == 0, proc.stderr
    ests = cctl.manifest(d)["estimators"]
    assert ests
    for name, spec in ests.items():
        work = tmp_path / name
        work.mkdir()
        (work / "estimator_config.h").write_text(_est_config(spec))
        exe = work / "harness"
        c_support.cached_program(cc, ["-O1", *_real_flag(real)], [(EST_HARNESS, (d, work))],
                                 exe, (obj, ctl))
        run = subprocess.run([str(exe)], capture_output=True, text=True, check=False)
        assert run.returncode == 0, f"{name} {cc} {flags} {real}:\n{run.stdout}"
        m = re.search(r"cases=(\d+) failures=0 ok=(\d+) numeric=(\d+) reinit=(\d+)",
                      run.stdout)
        # an extreme that the step cannot take: an error, or (the EKF) a re-initialisation
        assert m and int(m.group(2)) >= 2, run.stdout
        assert int(m.group(3 if spec.get("reset_ops") is None else 4)) >= 1, run.stdout


@pytest.mark.parametrize("flag", REFUSED)
@pytest.mark.parametrize("cc", c_support.COMPILERS)
def test_flags_that_break_the_contract_are_refused_at_compile_time(tmp_path, cc, flag):
    d = c_support.cdir()
    for src in ("sbtwr_controller.c", "sbtwr_model.c", "sbtwr_estimator.c", "sbtwr_sensors.c",
                "sbtwr_drive.c", "sbtwr_motors.c", "sbtwr_track.c"):
        proc = subprocess.run([c_support.need(cc), "-std=c99", "-O2", flag, f"-I{d}", "-c",
                               str(d / src), "-o", str(tmp_path / "x.o")],
                              capture_output=True, text=True, check=False)
        assert proc.returncode != 0
        assert "#error" in proc.stderr or "error:" in proc.stderr
        assert f"sbtwr: {flag}" in proc.stderr, proc.stderr


CHECKED_HARNESS = Path(__file__).resolve().parent / "csrc" / "checked_harness.c"
#: The hobby robot's parameters and motor vector: a valid call of the checked functions.
P0 = (8.25e-3, 6.45e-3, 2.19e-3, 0.04, 0.0666, 4.65e-5, 2.37e-5, 0.9, 0.05, 0.1, 9.81, 3.8e-6,
      30.0)
M0 = (2.18, 0.01115, 0.01115, 0.0, 12.0, 3.0, 0.0, 0.0669, 0.05)


def _track_config() -> list[float]:
    from sbtwr.estimation import track
    return [float(v) for v in track.config()]


#: (unit, manifest group, function, a valid call's arguments in order)
CHECKED = {
    "output_stage": ("sbtwr_drive", "drive", lambda: [0.3, -0.2, 5.0, -3.0, *P0, *M0, 12.0,
                                                      1.0]),
    # the track filter (sbtwr_track.c) at b = 0.1 m, 0.01 m / 0.01 / 0.02 rad/s uncertainty,
    # over a 50 ms window of a slow turn
    "track": ("sbtwr_track", "track", lambda: [0.1, 0.0, 0.0, 1e-4, 0.0, 0.0, 1e-4, 0.0, 4e-4,
                                               0.5, 0.45, 0.01, 0.02, *P0, *_track_config()]),
    "track_init": ("sbtwr_track", "track", lambda: [0.1, 0.0, 0.0, *_track_config()]),
}


def _checked_config(name: str) -> str:
    unit, group, valid = CHECKED[name]
    spec = cctl.manifest()[group][name]
    args, outs = spec["args"], spec["outs"]
    return "\n".join([
        f'#define CHK_HEADER "{unit}.h"', f"#define CHK_N_ARGS {len(args)}",
        f"#define CHK_N_OUTS {len(outs)}",
        "#define CHK_SIZES " + ", ".join(str(n) for _, n in args),
        "#define CHK_OUT_SIZES " + ", ".join(str(n) for _, n in outs),
        "#define CHK_VALID " + ", ".join(repr(float(v)) for v in valid()),
        f"#define CHK_CALL(a, o) {spec['function']}("
        + ", ".join([*(f"a[{i}]" for i in range(len(args))),
                     *(f"o[{i}]" for i in range(len(outs)))]) + ")"]) + "\n"


@pytest.mark.parametrize("name", list(CHECKED))
@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize("flags", FLAGS)
@pytest.mark.parametrize("cc", c_support.COMPILERS)
def test_checked_functions_never_ok_with_a_non_finite_output(tmp_path, cc, flags, real, name):
    """The checked units under the same matrix (``tests/csrc/checked_harness.c``): the output
    stage (sbtwr_drive.c, issue #11) and the track filter (sbtwr_track.c, issue #22): NaN/inf
    in any argument entry refused with zero outputs, extreme finite inputs OK only when
    finite, the valid call OK."""
    c_support.need(cc)
    if cc == "gcc" and "-fno-honor-nans" in flags:
        pytest.skip("GCC has no -fno-honor-nans (its -ffinite-math-only is refused)")
    d = c_support.cdir()
    unit = CHECKED[name][0]
    obj = tmp_path / f"{unit}.o"
    proc = c_support.cached_object(cc, [*flags.split(), *_real_flag(real)], d / f"{unit}.c",
                                   obj)
    assert proc.returncode == 0, proc.stderr
    (tmp_path / "checked_config.h").write_text(_checked_config(name))
    exe = tmp_path / "checked"
    c_support.cached_program(cc, ["-O1", *_real_flag(real)],
                             [(CHECKED_HARNESS, (d, tmp_path))], exe, (obj,))
    run = subprocess.run([str(exe)], capture_output=True, text=True, check=False)
    assert run.returncode == 0, f"{cc} {flags} {real}:\n{run.stdout}"
    m = re.search(r"cases=(\d+) failures=0 ok=(\d+) numeric=(\d+)", run.stdout)
    assert m and int(m.group(1)) > 40 and int(m.group(2)) >= 2, run.stdout


def test_the_reported_defect_is_gone(tmp_path):
    """gcc -O2 -funsafe-math-optimizations, float, x[0] = 1e20: was SBTWR_OK with u = NaN
    (the (v - v) sum was reassociated away); now SBTWR_ERR_NUMERIC and zero torque."""
    d = c_support.cdir()
    main = tmp_path / "main.c"
    main.write_text("""
#include <stdio.h>
#include "sbtwr_controller.h"
int main(void) {
    sbtwr_smc_state s; sbtwr_real u[2], diag[SBTWR_SMC_N_DIAG];
    sbtwr_real x[7] = {1e20f, -0.3f, -0.2f, 0.02f, 0.1f, 0.3f, 0.05f};
    const sbtwr_real r[7] = {0.1f, 0.0f, 0.0f, 0.5f, 0.0f, 0.0f, 0.0f};
    if (sbtwr_smc_init(sbtwr_table1_params, sbtwr_smc_default_gains, &s) != SBTWR_OK) return 9;
    printf("%d %g %g\\n", (int)sbtwr_smc_step(&s, x, r, u, diag), (double)u[0], (double)u[1]);
    return 0;
}
""")
    exe = tmp_path / "main"
    lib = tmp_path / "lib.o"  # the library under the flags (cached: test_no_flag_gives_ok...)
    proc = c_support.cached_object("gcc", ["-O2", "-funsafe-math-optimizations"],
                                   d / "sbtwr_controller.c", lib)
    assert proc.returncode == 0, proc.stderr
    subprocess.run([c_support.need("gcc"), "-std=c99", "-O2", "-funsafe-math-optimizations",
                    f"-I{d}", str(main), str(lib), "-lm", "-o", str(exe)],
                   check=True, capture_output=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    status = cctl.manifest(d)["status"]
    assert out == [str(status["SBTWR_ERR_NUMERIC"]), "0", "0"]


def _app(tmp_path: Path) -> Path:
    app = tmp_path / "app.c"
    app.write_text('#include "sbtwr_controller.h"\nint main(void) {\n'
                   "    sbtwr_smc_state s;\n"
                   "    return (int)sbtwr_smc_init(sbtwr_table1_params, sbtwr_smc_default_gains, "
                   "&s);\n}\n")
    return app


@pytest.mark.parametrize("cc", c_support.COMPILERS)
def test_a_float_library_does_not_link_into_a_double_application(tmp_path, cc):
    d = c_support.cdir()
    cc = c_support.need(cc)
    lib = tmp_path / "lib.o"
    proc = c_support.cached_object(cc, ["-O2"], d / "sbtwr_controller.c", lib)
    assert proc.returncode == 0, proc.stderr
    mixed = subprocess.run([cc, "-std=c99", "-DSBTWR_DOUBLE", f"-I{d}", str(_app(tmp_path)),
                            str(lib), "-lm", "-o", str(tmp_path / "mixed")],
                           capture_output=True, text=True, check=False)
    assert mixed.returncode != 0
    assert "sbtwr_smc_init_f64" in mixed.stderr, mixed.stderr
    same = subprocess.run([cc, "-std=c99", f"-I{d}", str(_app(tmp_path)), str(lib), "-lm", "-o",
                           str(tmp_path / "same")], capture_output=True, text=True, check=False)
    assert same.returncode == 0, same.stderr
    assert subprocess.run([str(tmp_path / "same")], check=False).returncode == 0


@pytest.mark.parametrize("cxx", ("g++", "clang++"))
def test_cxx_applications_link_against_the_c_library(tmp_path, cxx):
    d = c_support.cdir()
    cxx = c_support.need(cxx)
    objs = []
    for src in ("sbtwr_controller.c", "sbtwr_model.c", "sbtwr_estimator.c", "sbtwr_sensors.c",
                "sbtwr_drive.c", "sbtwr_motors.c"):
        obj = tmp_path / f"{src}.o"
        proc = c_support.cached_object("gcc", ["-O2"], d / src, obj)
        assert proc.returncode == 0, proc.stderr
        objs.append(str(obj))
    app = tmp_path / "app.cpp"
    app.write_text('#include "sbtwr_controller.h"\n#include "sbtwr_model.h"\n'
                   '#include "sbtwr_drive.h"\n#include "sbtwr_motors.h"\n'
                   "int main() {\n    sbtwr_fbfn_state s;\n"
                   "    sbtwr_real x[7] = {0}, r[7] = {0}, u[2], d[SBTWR_FBFN_N_DIAG], "
                   "f[7];\n"
                   "    sbtwr_real th[SBTWR_FBFN_N_THETA];\n"
                   "    if (sbtwr_fbfn_init(sbtwr_table1_params, sbtwr_fbfn_default_gains, &s) "
                   "!= SBTWR_OK) return 1;\n"
                   "    if (sbtwr_fbfn_step(&s, x, r, u, d) != SBTWR_OK) return 2;\n"
                   "    if (sbtwr_fbfn_copy_theta(&s, th) != SBTWR_OK) return 3;\n"
                   "    sbtwr_model_f(x, sbtwr_table1_params, f);\n"
                   "    sbtwr_real m[9] = {2, 0.01, 0.01, 0, 12, 3, 0, 0, 0.05}, dr[2] = {12, 1};\n"
                   "    sbtwr_real V[2], du[2], ie[2], te[2], w2[2];\n"
                   "    sbtwr_motors_wheel_rates(x, sbtwr_table1_params, w2);\n"
                   "    if (sbtwr_output_stage(u, w2, sbtwr_table1_params, m, dr, V, du, ie, te) "
                   "!= SBTWR_OK) return 4;\n"
                   "    return 0;\n}\n")
    exe = tmp_path / "app"
    proc = subprocess.run([cxx, "-std=c++11", "-Wall", "-Wextra", "-Werror", f"-I{d}", str(app),
                           *objs, "-lm", "-o", str(exe)], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert subprocess.run([str(exe)], check=False).returncode == 0


def _size_check(real: str) -> str:
    return (f"{'#define SBTWR_DOUBLE' if real == 'double' else ''}\n"
            '#include "sbtwr_controller.h"\n'
            "typedef char status_is_4_bytes[(sizeof(sbtwr_status) == 4u) ? 1 : -1];\n"
            "typedef char status_is_signed[((sbtwr_status)-1 < 0) ? 1 : -1];\n"
            "status_is_4_bytes *a; status_is_signed *b;\n")


@pytest.mark.parametrize("real", c_support.REALS)
def test_the_status_type_is_32_bits_on_the_host_and_the_cortex_m4(tmp_path, real):
    d = c_support.cdir()
    src = tmp_path / "size.c"
    src.write_text(_size_check(real))
    compilers = [c_support.need("gcc")]
    if qemu.toolchain_available():
        compilers.append("arm-none-eabi-gcc")  # short enums: an enum would be 1 byte here
    for cc in compilers:
        proc = subprocess.run([cc, "-std=c99", f"-I{d}", "-c", str(src), "-o",
                               str(tmp_path / "size.o")], capture_output=True, text=True,
                              check=False)
        assert proc.returncode == 0, (cc, proc.stderr)
    assert "typedef int32_t sbtwr_status;" in (d / "sbtwr_common.h").read_text()


def test_the_harness_sees_a_broken_check(tmp_path):
    """The oracle is live: with the output checks deleted from a copy of the generated C, the
    contract harness reports OK-with-non-finite failures at the overflow cases."""
    d = c_support.cdir()
    broken = tmp_path / "broken"
    broken.mkdir()
    text, n = re.subn(r"^\s*bad \|= sbtwr_nonfinite\([^;]*\);\n", "",
                      (d / "sbtwr_controller.c").read_text(), flags=re.M)
    assert n > 10
    (broken / "sbtwr_controller.c").write_text(text)
    for name in ("sbtwr_controller.h", "sbtwr_common.h"):
        (broken / name).write_text((d / name).read_text())
    spec = cctl.manifest(d)["controllers"]["smc"]
    (tmp_path / "contract_config.h").write_text(_config(spec))
    exe = tmp_path / "harness"
    subprocess.run([c_support.need("gcc"), "-std=c99", "-O2", f"-I{broken}", f"-I{tmp_path}",
                    str(HARNESS), str(broken / "sbtwr_controller.c"), "-lm", "-o", str(exe)],
                   check=True, capture_output=True)
    run = subprocess.run([str(exe)], capture_output=True, text=True, check=False)
    assert run.returncode == 1 and "FAIL finite extreme" in run.stdout, run.stdout

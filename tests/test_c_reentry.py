"""The re-entry guard of every step that changes its state (the adaptive controllers, the
estimators): a step called from an interrupt while a step on the same state runs returns
SBTWR_ERR_BUSY and changes nothing (``tests/csrc/reentry.c``). The SMC step has no guard: its
state is const, so a nested SMC step computes from the same state and mixes nothing."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import c_support
import pytest
from sbtwr.host_c import controllers as cctl

HARNESS = Path(__file__).resolve().parent / "csrc" / "reentry.c"
#: The "interrupt" fires where the library orders its accesses.
HOOK = ("-include", "reentry_hook.h", "-DSBTWR_FENCE()=r_isr()", "-DSBTWR_BARRIER()=r_isr()")
X = "{0.1, -0.02, 0.05, 0.03, 0.1, 0.4, 0.05}"
REF = "{0.2, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0}"


def _controller(spec: dict) -> str:
    diag = f", diag[{spec['n_diag']}]" if spec["n_diag"] else ""
    return "\n".join([
        f"#define R_STATE {spec['state_type']}",
        f"static const sbtwr_real r_x[7] = {X}, r_ref[7] = {REF};",
        f"static sbtwr_real r_u[2]{diag};",
        f"#define R_INIT(s) {spec['init']}(sbtwr_table1_params, {spec['default_gains']}, (s))",
        f"#define R_STEP(s) {spec['step']}((s), r_x, r_ref, r_u{', diag' if diag else ''})",
        f"#define R_VALUE(s) {spec['theta']}(s)", f"#define R_N_VALUE {spec['n_theta']}u"])


def _estimator(spec: dict) -> str:
    x0 = "{0.0, 0.0, 0.0, 0.02, 0.0, 0.3, 0.0}"
    return "\n".join([
        f"#define R_STATE {spec['state_type']}",
        f"static const sbtwr_real r_x0[7] = {x0}, r_u[2] = {{0.5, -0.3}};",
        # z by the registry's layout (SBTWR_Z_*): gyro, accel, dphi
        "static const sbtwr_real r_z[SBTWR_N_Z] = {0.01, 0.2, 0.05, 0.3, 0.0, 9.8, 0.003, "
        "0.002};",
        "static sbtwr_real r_xhat[7];",
        f"#define R_INIT(s) {spec['init']}(sbtwr_table1_params, {spec['default_config']}, "
        "r_x0, (s))",
        f"#define R_STEP(s) {spec['step']}((s), r_u, NULL, NULL, r_z, "
        "SBTWR_SAMPLE_IMU | SBTWR_SAMPLE_ENCODERS, r_xhat)",
        f"#define R_VALUE(s) {spec['estimate']}(s)", f"#define R_N_VALUE {spec['n_est']}u"])


def _library(work: Path, lib: Path, real: str) -> list[str]:
    """The controller and estimator units compiled with the "interrupt" hooked in."""
    (work / "reentry_hook.h").write_text("void r_isr(void);\n")
    objs = []
    flags = [f for f in _flags(lib, work, real) if not f.startswith("-I") and f != "-std=c99"]
    for src in ("sbtwr_controller.c", "sbtwr_estimator.c"):
        obj = work / f"{src}.o"  # from the build cache after the first make test
        proc = c_support.cached_object("gcc", [*flags, *HOOK], lib / src, obj, include=(work,))
        assert proc.returncode == 0, proc.stderr
        objs.append(str(obj))
    return objs


def _flags(lib: Path, work: Path, real: str) -> list[str]:
    return ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
            *(["-DSBTWR_DOUBLE"] if real == "double" else []), f"-I{lib}", f"-I{work}"]


def _run(work: Path, lib: Path, objs: list[str], config: str, real: str, name: str
         ) -> subprocess.CompletedProcess:
    (work / "reentry_config.h").write_text(config + "\n")
    exe = work / f"reentry-{name}"
    subprocess.run([c_support.need("gcc"), *_flags(lib, work, real), str(HARNESS), *objs,
                    "-lm", "-o", str(exe)], check=True, capture_output=True, text=True)
    return subprocess.run([str(exe)], capture_output=True, text=True, check=False, timeout=60)


def _configs(d: Path) -> dict[str, str]:
    api = cctl.manifest(d)
    out = {n: _controller(s) for n, s in api["controllers"].items() if s["n_theta"]}
    out.update({n: _estimator(s) for n, s in api["estimators"].items()})
    return out


@pytest.mark.parametrize("real", c_support.REALS)
def test_a_nested_step_is_refused_busy_and_changes_nothing(tmp_path, real):
    d = c_support.cdir()
    configs = _configs(d)
    assert set(configs) >= {"fbfn", "ekf", "cf"}
    objs = _library(tmp_path, d, real)
    for name, config in configs.items():
        run = _run(tmp_path, d, objs, config, real, name)
        print(name, real, run.stdout.strip())
        assert run.returncode == 0, f"{name}: {run.stdout}"
        m = re.search(r"steps=50 nested=(\d+) busy=(\d+) ok=0 same=1", run.stdout)
        assert m and int(m.group(1)) == int(m.group(2)) >= 50, run.stdout


def test_the_harness_sees_a_missing_guard(tmp_path):
    """The oracle is live: with the FBFN step's guard removed from a copy of the library, the
    nested step inside the publication gets through and the state is no longer that of the
    successful steps in sequence."""
    d = c_support.cdir()
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("sbtwr_common.h", "sbtwr_controller.h", "sbtwr_estimator.h",
                 "sbtwr_estimator.c"):
        (broken / name).write_text((d / name).read_text())
    text, n = re.subn(r"!sbtwr_enter\(&state->busy\)", "(1 == 0)",
                      (d / "sbtwr_controller.c").read_text())
    assert n >= 1
    (broken / "sbtwr_controller.c").write_text(text)
    objs = _library(tmp_path, broken, "float")
    run = _run(tmp_path, broken, objs, _configs(d)["fbfn"], "float", "fbfn")
    assert run.returncode == 1, run.stdout
    assert re.search(r"ok=[1-9]\d* same=0", run.stdout), run.stdout


def test_the_smc_step_keeps_a_const_state():
    """No guard where nothing can be mixed: the SMC step takes its state const (and so stays
    within its instruction budget)."""
    head = (c_support.cdir() / "sbtwr_controller.h").read_text()
    assert re.search(r"sbtwr_status sbtwr_smc_step\(const sbtwr_smc_state \*state", head)
    assert re.search(r"sbtwr_status sbtwr_fbfn_step\(sbtwr_fbfn_state \*state", head)


def test_an_unknown_barrier_is_an_error_where_it_is_needed(tmp_path):
    """A compiler that is not GCC-compatible (here clang with its GNU macros undefined): the
    units that order their state against other contexts stop with an #error until
    SBTWR_BARRIER() is defined; the others build without it."""
    d = c_support.cdir()
    cc = c_support.need("clang")
    foreign = ["-std=c99", "-U__GNUC__", "-U__clang__", f"-I{d}", "-fsyntax-only"]
    for src in ("sbtwr_controller.c", "sbtwr_estimator.c"):
        proc = subprocess.run([cc, *foreign, str(d / src)], capture_output=True, text=True,
                              check=False)
        assert proc.returncode != 0 and "sbtwr: this file needs SBTWR_BARRIER()" in proc.stderr
        given = subprocess.run([cc, *foreign, "-DSBTWR_BARRIER()=__sync_synchronize()",
                                str(d / src)], capture_output=True, text=True, check=False)
        assert given.returncode == 0, given.stderr
    for src in ("sbtwr_model.c", "sbtwr_sensors.c", "sbtwr_drive.c", "sbtwr_motors.c"):
        proc = subprocess.run([cc, *foreign, str(d / src)], capture_output=True, text=True,
                              check=False)
        assert proc.returncode == 0, (src, proc.stderr)

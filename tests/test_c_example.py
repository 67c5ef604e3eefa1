"""generated/c/example: the 1 kHz loop builds with the Makefile fragment and with CMake (strict
warnings, every controller, float and double), runs, and runs on the Cortex-M4F too."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import c_support
import pytest
import tools
from sbtwr.target import qemu

TICKS = 2000
#: What a firmware links (the make fragment's SBTWR_OBJS, the CMake target).
FIRMWARE_UNITS = ("sbtwr_controller", "sbtwr_estimator", "sbtwr_drive", "sbtwr_motors",
                  "sbtwr_track")


def _controllers(d: Path) -> list[str]:
    return [c["prefix"] for c in json.loads((d / "sbtwr_c.json").read_text())["data"][
        "controllers"].values()]


# A firmware Makefile that includes the fragment before its own first target.
FIRMWARE_MK = """\
SBTWR_DIR := {d}
include $(SBTWR_DIR)/example/sbtwr.mk
firmware: main.o $(SBTWR_OBJS) $(SBTWR_SIM_OBJS)
\t$(CC) $^ -o $@ $(SBTWR_LDLIBS)
main.o: $(SBTWR_DIR)/example/main.c
\t$(CC) $(SBTWR_CFLAGS) $(CFLAGS) -c $< -o $@
"""


def _settled(out: str, prefix: str, ticks: int) -> None:
    """No failed period; at the end the robot balances on the line with small torques and
    duties inside the bridges' range (the start-up transient of the estimate may saturate the
    torque for a few periods: the range is reported, not bounded)."""
    m = re.match(rf"{prefix}: {ticks} steps, 0 failed, torques in \[\S+, \S+\] N m, "
                 r"last u = \[(\S+), (\S+)\] N m, duty = \[(\S+), (\S+)\]", out)
    assert m, out
    u = [float(m.group(k)) for k in (1, 2)]
    duty = [float(m.group(k)) for k in (3, 4)]
    assert max(map(abs, u)) < 5.0 and 0.0 < min(duty) <= max(duty) < 1.0, out


@pytest.mark.parametrize("real", c_support.REALS)
@pytest.mark.parametrize("cc", c_support.COMPILERS)
def test_make_c_example_builds_and_runs_every_controller(tmp_path, cc, real):
    """`make -C generated/c/example`: builds into BUILD, runs a bounded number of steps from
    an unsaturated state and prints a one-line summary; strict warnings."""
    d = c_support.cdir()
    c_support.need(cc)
    c_support.need("make")
    flags = " ".join(c_support.STRICT[1:])
    for k, prefix in enumerate(_controllers(d)):
        run = subprocess.run(["make", "-s", "-C", str(d / "example"), f"BUILD={tmp_path}",
                              f"CC={cc}", f"CFLAGS={flags}", f"SBTWR_PRECISION={real}",
                              f"CONTROLLER={k}"], capture_output=True, text=True, check=False)
        assert run.returncode == 0, run.stdout + run.stderr
        _settled(run.stdout.strip().splitlines()[-1], prefix, TICKS)
        assert (tmp_path / real / "sbtwr_controller.o").exists()
    assert not list((d / "example").glob("*.o")) and not (d / "example" / "build").exists()


@pytest.mark.tools("cc", "make")  # the firmware Makefile builds with $(CC)
def test_the_fragment_defines_no_default_goal_and_separates_precisions(tmp_path):
    """Included at the top of a firmware Makefile, sbtwr.mk leaves `make` building the
    firmware's first target; float and double objects go to different build directories and
    nothing is written next to the generated sources."""
    d = c_support.cdir()
    (tmp_path / "Makefile").write_text(FIRMWARE_MK.format(d=d))
    for real in c_support.REALS:
        subprocess.run(["make", "-s", "-C", str(tmp_path), f"SBTWR_PRECISION={real}", "-B"],
                       check=True, capture_output=True, text=True)  # the default goal
        assert (tmp_path / "firmware").exists()
        assert (tmp_path / "sbtwr-build" / real / "sbtwr_controller.o").exists()
        run = subprocess.run([str(tmp_path / "firmware")], capture_output=True, text=True,
                             check=False)
        assert run.returncode == 0 and "2000 steps, 0 failed" in run.stdout, run.stdout
    assert not list(d.rglob("*.o"))
    bad = subprocess.run(["make", "-C", str(tmp_path), "SBTWR_PRECISION=half"],
                         capture_output=True, text=True, check=False)
    assert bad.returncode != 0 and "use float or double" in bad.stderr


def test_example_builds_with_cmake(tmp_path):
    d = c_support.cdir()
    c_support.need("cmake")
    build = tmp_path / "build"
    for real in c_support.REALS:
        subprocess.run(["cmake", "-S", str(d / "example"), "-B", str(build / real),
                        f"-DSBTWR_DOUBLE={'ON' if real == 'double' else 'OFF'}",
                        f"-DCMAKE_C_FLAGS=-DSBTWR_EXAMPLE_TICKS={TICKS}u -Wall -Werror"],
                       check=True, capture_output=True, text=True)
        subprocess.run(["cmake", "--build", str(build / real)], check=True,
                       capture_output=True, text=True)
        run = subprocess.run([str(build / real / "sbtwr_example")], capture_output=True,
                             text=True, check=False)
        assert run.returncode == 0 and f"{TICKS} steps, 0 failed" in run.stdout, run.stdout
        assert (build / real / "libsbtwr_controller.a").exists()
        assert f"{TICKS} steps" in run.stdout


@pytest.mark.slow
@pytest.mark.tools(*tools.CORTEX_M4F)
def test_example_runs_on_the_cortex_m4f(tmp_path):
    d = c_support.cdir()
    for k, prefix in enumerate(_controllers(d)):
        elf = qemu.build_elf([d / "example" / "main.c",
                              *[d / f"{u}.c" for u in (*FIRMWARE_UNITS, "sbtwr_sensors")]],
                             tmp_path / f"example-{k}.elf", include_dirs=[d],
                             defines={"SBTWR_EXAMPLE_TICKS": "20u",
                                      "SBTWR_EXAMPLE_CONTROLLER": str(k)},
                             extra_cflags=c_support.STRICT[1:])
        run = qemu.run_elf(elf, timeout=120)
        assert run.returncode == 0, run.stdout + run.stderr
        assert run.stdout.startswith(f"{prefix}: 20 steps, 0 failed"), run.stdout


def test_readme_says_how_to_drop_the_files_in():
    text = (c_support.cdir() / "README.md").read_text()
    assert "Generated by `make derive`" in text
    for needle in ("sbtwr_controller.h", "sbtwr_controller.c", "-DSBTWR_DOUBLE", "sbtwr.mk",
                   "add_subdirectory", "SBTWR_ERR_NUMERIC", "sbtwr_estimator.h",
                   "sbtwr_ekf_step", "sbtwr_drive.c", "sbtwr_motors.c", "sbtwr_output_stage",
                   "SBTWR_N_PARAMS", "tau_expected", "SBTWR_ERR_BUSY", "sbtwr_common.h"):
        assert needle in text


# An application on the Cortex-M4F: estimator, controller and output stage, no printf (so no
# system calls to provide), built with its own C standard and strict warnings.
APP_C = """\
#include "sbtwr_controller.h"
#include "sbtwr_drive.h"
#include "sbtwr_estimator.h"
#include "sbtwr_motors.h"
static sbtwr_smc_state ctl;
static sbtwr_ekf_state est;
volatile float duty_sink;
int main(void)
{
    static const sbtwr_real m[SBTWR_N_MOTOR] = {0.3f, 0.15f, 0.15f, 0.0f, 48.0f, 20.0f, 0.0f,
                                                0.5f, 0.05f};
    static const sbtwr_real drive[2] = {48.0f, 1.0f}, ref[SBTWR_N_REF] = {0.0f};
    sbtwr_real z[SBTWR_N_Z] = {0.0f};
    sbtwr_real x[SBTWR_N_X] = {0.0f}, u[SBTWR_N_U], w[2], V[2], duty[2], i[2], tau[2] = {0.0f};
    sbtwr_status st = sbtwr_smc_init(sbtwr_table1_params, sbtwr_smc_default_gains, &ctl);
    st |= sbtwr_ekf_init(sbtwr_table1_params, sbtwr_ekf_default_config, x, &est);
    z[SBTWR_Z_ACCEL + 2u] = 9.81f;
    st |= sbtwr_ekf_step(&est, tau, V, m, z, SBTWR_SAMPLE_IMU | SBTWR_SAMPLE_ENCODERS, x);
    st |= sbtwr_smc_step(&ctl, x, ref, u, (sbtwr_real *)0);
    sbtwr_motors_wheel_rates(x, sbtwr_table1_params, w);
    st |= sbtwr_output_stage(u, w, sbtwr_table1_params, m, drive, V, duty, i, tau);
    duty_sink = (float)duty[0];
    return (int)st;
}
"""
CROSS = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16")

# A firmware Makefile: its own file in gnu11 with its own flags, the library through the
# fragment (whose -std=c99 must reach the library's objects only).
CROSS_MK = """\
SBTWR_DIR := {d}
include $(SBTWR_DIR)/example/sbtwr.mk
CC := {cc}
CFLAGS := {cflags}
firmware.elf: app.o $(SBTWR_OBJS)
\t$(CC) $(CFLAGS) {ldflags} $^ -o $@ $(SBTWR_LDLIBS)
app.o: app.c
\t$(CC) -std=gnu11 $(SBTWR_CFLAGS) $(CFLAGS) -c $< -o $@
"""


def _cross_or_host(target: str) -> tuple[str, str, str]:
    """(compiler, CFLAGS, link flags) of a host or a Cortex-M4F firmware build."""
    strict = "-O2 -Wall -Wextra -Werror"
    if target == "host":
        return c_support.need("gcc"), strict, ""
    return tools.need("arm-none-eabi-gcc"), f"{strict} {' '.join(CROSS)}", "--specs=nosys.specs"


@pytest.mark.parametrize("target", ["host", "m4f"])
def test_a_firmware_links_the_output_stage_through_the_fragment(tmp_path, target):
    """The fragment's objects hold the estimator, the controller, the output stage and the
    motor functions; its -std=c99 is on the library's command lines only."""
    d = c_support.cdir()
    c_support.need("make")
    cc, cflags, ldflags = _cross_or_host(target)
    (tmp_path / "app.c").write_text(APP_C)
    (tmp_path / "Makefile").write_text(CROSS_MK.format(d=d, cc=cc, cflags=cflags,
                                                       ldflags=ldflags))
    run = subprocess.run(["make", "-C", str(tmp_path)], capture_output=True, text=True,
                         check=False)
    assert run.returncode == 0, run.stdout + run.stderr
    assert (tmp_path / "firmware.elf").exists()
    lines = [ln for ln in run.stdout.splitlines() if " -c " in ln]
    lib = [ln for ln in lines if "/sbtwr_" in ln.split(" -c ")[1]]
    assert len(lib) == len(FIRMWARE_UNITS) and all("-std=c99" in ln for ln in lib), lines
    app = [ln for ln in lines if "app.c" in ln]
    assert app and "-std=c99" not in app[0], app


CMAKE_PARENT = """\
cmake_minimum_required(VERSION 3.13)
project(firmware C)
add_subdirectory({d}/example sbtwr)
add_executable(firmware app.c)
set_target_properties(firmware PROPERTIES C_STANDARD 11)
target_compile_options(firmware PRIVATE -Wall -Wextra -Werror)
target_link_libraries(firmware PRIVATE sbtwr_controller)
"""

TOOLCHAIN = """\
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
set(CMAKE_C_COMPILER {cc})
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
set(CMAKE_C_FLAGS_INIT "{flags}")
set(CMAKE_EXE_LINKER_FLAGS_INIT "--specs=nosys.specs")
"""


@pytest.mark.parametrize("target", ["host", "m4f"])
def test_add_subdirectory_from_a_parent_project_builds_no_example(tmp_path, target):
    """CMake as a user does: the library target from a parent project (host, and a cross build
    with arm-none-eabi-gcc), the application calling the output stage links, and the example
    (which needs a host to run) is not built."""
    d = c_support.cdir()
    c_support.need("cmake")
    cc, cflags, _ = _cross_or_host(target)
    (tmp_path / "app.c").write_text(APP_C)
    (tmp_path / "CMakeLists.txt").write_text(CMAKE_PARENT.format(d=d))
    args = ["cmake", "-S", str(tmp_path), "-B", str(tmp_path / "build"),
            f"-DCMAKE_C_FLAGS={cflags}"]
    if target == "m4f":
        (tmp_path / "arm.cmake").write_text(TOOLCHAIN.format(cc=cc, flags=" ".join(CROSS)))
        args.append(f"-DCMAKE_TOOLCHAIN_FILE={tmp_path / 'arm.cmake'}")
    else:
        args.append(f"-DCMAKE_C_COMPILER={cc}")
    conf = subprocess.run(args, capture_output=True, text=True, check=False)
    assert conf.returncode == 0, conf.stdout + conf.stderr
    build = subprocess.run(["cmake", "--build", str(tmp_path / "build")], capture_output=True,
                           text=True, check=False)
    assert build.returncode == 0, build.stdout + build.stderr
    assert (tmp_path / "build" / "firmware").exists()
    assert not list((tmp_path / "build").rglob("sbtwr_example*"))

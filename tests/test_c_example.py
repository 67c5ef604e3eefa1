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


def _summary(out: str, prefix: str, ticks: int) -> tuple[float, float]:
    m = re.match(rf"{prefix}: {ticks} steps, 0 failed, torques in \[(\S+), (\S+)\] N m", out)
    assert m, out
    return float(m.group(1)), float(m.group(2))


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
        lo, hi = _summary(run.stdout.strip().splitlines()[-1], prefix, TICKS)
        assert -50.0 < lo <= hi < 50.0  # well inside tau_max: not saturated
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


@pytest.mark.slow
@pytest.mark.tools(*tools.CORTEX_M4F)
def test_example_runs_on_the_cortex_m4f(tmp_path):
    d = c_support.cdir()
    for k, prefix in enumerate(_controllers(d)):
        elf = qemu.build_elf([d / "example" / "main.c", d / "sbtwr_controller.c",
                              d / "sbtwr_estimator.c", d / "sbtwr_model.c",
                              d / "sbtwr_sensors.c"],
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
                   "sbtwr_ekf_step"):
        assert needle in text

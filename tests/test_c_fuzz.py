"""libFuzzer + AddressSanitizer + UndefinedBehaviorSanitizer on the generated controllers.

``tests/csrc/fuzz_controller.c`` feeds arbitrary bytes as parameters, gains, theta, state and
reference through init, set_theta, set_params and several steps, and aborts if a step returns
SBTWR_OK with a non-finite or unsaturated torque (or non-finite diag / theta), or an error
without zero torque and an untouched state. Every controller is fuzzed in float and in double,
two at a time (one per core), sharing ``$SBTWR_FUZZ_SECONDS`` (default 10; CI 300) of wall time.
"""

from __future__ import annotations

import os
import re
import struct
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import c_support
import numpy as np
import pytest
import tools
from sbtwr.core.cache import cache_dir, new_tmp_dir, publish, sha256
from sbtwr.host_c import controllers as cctl
from sbtwr.robot.params import table_i

HARNESS = Path(__file__).resolve().parent / "csrc" / "fuzz_controller.c"
SANITIZE = ("-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all")
#: Total fuzzing wall time, shared by the controllers and precisions; `make test` keeps it short,
#: CI (.ci/run) fuzzes longer.
FUZZ_SECONDS = int(os.environ.get("SBTWR_FUZZ_SECONDS", "10"))

pytestmark = [pytest.mark.slow, pytest.mark.tools("clang")]


def _need_libfuzzer(tmp: Path) -> None:
    """Skip (tools.unavailable) unless clang can build a libFuzzer binary."""
    src = tmp / "probe.c"
    src.write_text("#include <stdint.h>\n#include <stddef.h>\n"
                   "int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n)"
                   "{(void)d; (void)n; return 0;}\n")
    proc = subprocess.run(["clang", *SANITIZE, str(src), "-o", str(tmp / "probe")],
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tools.unavailable("libFuzzer", detail=f"clang's runtime, libclang-rt-*-dev: "
                          f"{proc.stderr.strip().splitlines()[-1] if proc.stderr else ''}")


def _config(spec: dict) -> str:
    tau = spec["gains"].index("tau_max") if "tau_max" in spec["gains"] else -1
    lines = [f"#define F_STATE {spec['state_type']}", f"#define F_INIT {spec['init']}",
             f"#define F_SET_PARAMS {spec['set_params']}", f"#define F_STEP {spec['step']}",
             f"#define F_DEFAULT_GAINS {spec['default_gains']}",
             f"#define F_N_GAINS {spec['n_gains']}", f"#define F_N_DIAG {spec['n_diag']}",
             f"#define F_N_THETA {spec['n_theta']}", f"#define F_TAU_MAX {tau}",
             "#define F_DIAG_ARG(d) , d" if spec["n_diag"] else "#define F_DIAG_ARG(d)"]
    if spec["n_theta"]:
        lines.append(f"#define F_SET_THETA {spec['set_theta']}")
        lines.append(f"#define F_THETA {spec['theta']}")
        lines.append(f"#define F_COMPENSATED {int(bool(spec['compensated']))}")
        lines.append(f"#define F_COPY_THETA {spec['copy_theta']}")
    return "\n".join(lines) + "\n"


def _seeds(directory: Path, real: str, name: str) -> None:
    """Valid inputs to start from: realistic states (int16/256), and raw Table I + defaults."""
    directory.mkdir()
    x = [0.0, -0.3, -0.2, 0.02, 0.1, 0.3, 0.05]
    ref = [0.1, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
    small = bytes([4 | (3 << 4)]) + b"".join(struct.pack("<h", int(v * 256)) for v in x + ref)
    (directory / "small").write_bytes(small)
    fmt = "<f" if real == "float" else "<d"
    gains = cctl.library(real).controller(name).default_gains
    raw = bytes([3]) + b"".join(struct.pack(fmt, v) for v in
                                [*table_i().vector(), *gains, *x, *ref])
    (directory / "raw").write_bytes(raw)


def _library_object(real: str) -> Path:
    """sbtwr_controller.c instrumented, once per precision (shared by its controllers) and
    cached by content hash (clang's version, the flags, the sources) in the build cache."""
    d = c_support.cdir()
    flags = ["-gline-tables-only", "-O1", "-std=c99", *SANITIZE,
             *(["-DSBTWR_DOUBLE"] if real == "double" else [])]
    version = subprocess.run(["clang", "--version"], capture_output=True, text=True,
                             check=True).stdout
    key = sha256("fuzz-object-v1", version, "\0".join(flags),
                 *[(d / f).read_text() for f in ("sbtwr_controller.c", "sbtwr_controller.h",
                                                   "sbtwr_common.h")])
    entry = cache_dir() / "fuzz" / key[:16]
    if (entry / "sbtwr_controller.o").is_file():
        return entry / "sbtwr_controller.o"
    tmp = new_tmp_dir()
    proc = subprocess.run(["clang", *flags, f"-I{d}", "-c", str(d / "sbtwr_controller.c"),
                           "-o", str(tmp / "sbtwr_controller.o")],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    return publish(tmp, entry) / "sbtwr_controller.o"


def _build(tmp: Path, name: str, spec: dict, real: str, obj: Path) -> Path:
    d = c_support.cdir()
    work = tmp / f"{name}-{real}"
    work.mkdir()
    (work / "fuzz_config.h").write_text(_config(spec))
    exe = work / "fuzz"
    real_flag = ["-DSBTWR_DOUBLE"] if real == "double" else []
    c_support.cached_program("clang", ["-g", "-O1", *SANITIZE, *real_flag],
                             [(HARNESS, (d, work))], exe, (obj,))
    _seeds(work / "seeds", real, name)
    (work / "corpus").mkdir()
    return exe


def _fuzz(exe: Path, seconds: int) -> dict[str, object]:
    work = exe.parent
    proc = subprocess.run(
        [str(exe), f"-max_total_time={seconds}", "-print_final_stats=1", "-timeout=10",
         "-rss_limit_mb=2048", f"-artifact_prefix={work}/", str(work / "corpus"),
         str(work / "seeds")],
        capture_output=True, text=True, check=False, timeout=seconds + 120)
    stats = dict(re.findall(r"^stat::(\w+):\s+(\d+)", proc.stderr, re.M))
    return {"rc": proc.returncode, "tail": proc.stderr[-3000:],
            "runs": int(stats.get("number_of_executed_units", 0)),
            "per_s": int(stats.get("average_exec_per_sec", 0)),
            "artifacts": sorted(p.name for p in work.glob("crash-*"))
            + sorted(p.name for p in work.glob("leak-*"))}


def test_fuzz_every_controller_in_float_and_double(tmp_path):
    _need_libfuzzer(tmp_path)
    api = cctl.manifest(c_support.cdir())
    targets = [(name, spec, real) for name, spec in api["controllers"].items()
               for real in c_support.REALS]
    workers = max(1, min(2, os.cpu_count() or 1))
    seconds = max(5, FUZZ_SECONDS * workers // len(targets))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        objs = dict(zip(c_support.REALS, pool.map(_library_object, c_support.REALS),
                        strict=True))
        exes = list(pool.map(lambda t: _build(tmp_path, *t, objs[t[2]]), targets))
        results = list(pool.map(lambda e: _fuzz(e, seconds), exes))
    for (name, _, real), res in zip(targets, results, strict=True):
        print(f"fuzz {name} {real}: {res['runs']} runs in {seconds} s "
              f"({res['per_s']}/s), artifacts {res['artifacts']}")
        assert res["rc"] == 0 and not res["artifacts"], res["tail"]
        assert res["runs"] > 100 * seconds  # it really ran


def test_fuzz_harness_catches_a_broken_contract(tmp_path):
    """The oracle is live: a copy of the generated C whose step ignores the finiteness check
    returns SBTWR_OK with an overflowed diag at an overflowing state, and the harness aborts."""
    _need_libfuzzer(tmp_path)
    d = c_support.cdir()
    broken = tmp_path / "broken"
    broken.mkdir()
    text = (d / "sbtwr_controller.c").read_text()
    text, n = re.subn(r"(ok = sbtwr_smc_eval\([^;]*\));", r"\1 || (0 == 0);", text)
    assert n == 1
    (broken / "sbtwr_controller.c").write_text(text)
    for name in ("sbtwr_controller.h", "sbtwr_common.h"):
        (broken / name).write_text((d / name).read_text())
    spec = cctl.manifest(d)["controllers"]["smc"]
    (tmp_path / "fuzz_config.h").write_text(_config(spec))
    exe = tmp_path / "fuzz"
    c_support.cached_program("clang", ["-O0", *SANITIZE], [(broken / "sbtwr_controller.c", ()),
                                                         (HARNESS, (broken, tmp_path))], exe)
    x = np.array([0, 0, 0, 0, 0, 3e38, 3e38], dtype=np.float32)  # v * omega overflows
    crash = tmp_path / "input"
    crash.write_bytes(bytes([0]) + x.tobytes() + np.zeros(7, np.float32).tobytes())
    proc = subprocess.run([str(exe), str(crash)], capture_output=True, text=True, check=False)
    assert proc.returncode != 0 and "deadly signal" in proc.stderr

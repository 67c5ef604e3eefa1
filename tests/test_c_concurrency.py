"""The documented concurrency contract (issue #13, defect 6): while one thread runs steps of
the adaptive controller, another copies theta with <prefix>_copy_theta; every copy is a theta
that init or some step produced (never a mix of two), checked by hash
(``tests/csrc/concurrency.c``). On two cores, so the reader really overlaps the steps.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import c_support
import pytest
from sbtwr.host_c import controllers as cctl

HARNESS = Path(__file__).resolve().parent / "csrc" / "concurrency.c"


def _config(spec: dict) -> str:
    return "\n".join([
        f"#define K_STATE {spec['state_type']}", f"#define K_INIT {spec['init']}",
        f"#define K_STEP {spec['step']}", f"#define K_COPY_THETA {spec['copy_theta']}",
        f"#define K_THETA {spec['theta']}", f"#define K_DEFAULT_GAINS {spec['default_gains']}",
        f"#define K_N_THETA {spec['n_theta']}", f"#define K_N_DIAG {spec['n_diag']}",
        "#define K_DIAG_ARG(d) , d" if spec["n_diag"] else "#define K_DIAG_ARG(d)"]) + "\n"


@pytest.mark.parametrize("real", c_support.REALS)
def test_copy_theta_gives_a_consistent_snapshot_while_steps_run(tmp_path, real):
    d = c_support.cdir()
    adaptive = {n: s for n, s in cctl.manifest(d)["controllers"].items() if s["n_theta"]}
    assert adaptive
    for name, spec in adaptive.items():
        (tmp_path / "conc_config.h").write_text(_config(spec))
        exe = tmp_path / f"conc-{name}"
        flags = ["-O2", "-pthread", *(["-DSBTWR_DOUBLE"] if real == "double" else [])]
        c_support.cached_program("gcc", flags, [(HARNESS, (d, tmp_path)),
                                                (d / "sbtwr_controller.c", ())], exe)
        run = subprocess.run([str(exe)], capture_output=True, text=True, check=False,
                             timeout=300)
        print(name, real, run.stdout.strip())
        assert run.returncode == 0, run.stdout
        m = re.search(r"snapshots=(\d+) distinct=(\d+) overlapping=(\d+) busy=(\d+) torn=0",
                      run.stdout)
        assert m, run.stdout
        # the reader ran while the steps did: snapshots between many different steps (on a
        # loaded machine the two threads may share a core: then every switch counts once)
        assert int(m.group(1)) > 1000 and int(m.group(3)) > 100, run.stdout


def test_the_contract_is_documented_in_the_header():
    head = (c_support.cdir() / "sbtwr_controller.h").read_text()
    for needle in ("Concurrency (ISR / RTOS)", "_copy_theta", "must not run concurrently",
                   "SBTWR_ERR_BUSY", "the step after next overwrites"):
        assert needle in head, needle

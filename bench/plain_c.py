"""The limit for this algorithm on this machine: the same closed loop as a plain C program.

The generated C model (RK4, double), sensor models and estimator (measured loop) and the
generated C controller (double) in ``sbtwr/host_c/csrc/sil_loop.c``'s loop (the one SIL loop,
its stages chosen by the ``sil_config.h`` that ``sbtwr.host_c.sil.sources`` writes), called
from a C ``main`` that times each run with ``clock_gettime`` (no Python in the timed region).
Compiled with the compiler and flags of the simulator's own library (``sbtwr.core.cbuild``:
-O2 -std=c99).
"""

from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from sbtwr.core import cbuild, layout
from sbtwr.host_c import sil

from .timing import Paired, interleave, timed

MAIN = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "sbtwr_controller.h" /* SBTWR_N_X, SBTWR_N_REF, SBTWR_N_PARAMS */
#include "sil_config.h"       /* SIL_N_LOG, SIL_N_SLOW, SIL_N_SENS, SIL_MEASURED */

int sil_run(const double *x0, const double *xhat0, const double *theta0, const double *ref,
            const double *pp, int pp_stride, const double *pc, int pc_stride,
            const double *gains, const double *drive, const double *sens, const double *consts,
            int n, int slow_every, double dt, int substeps, int delay_steps,
            double torque_limit, double fall_angle, double friction, double *LOG, double *SLOW);

/* argv: input file (x0[N_X], p[N_PARAMS], gains[G], consts[C], ref[n*N_REF], measured:
 * sens[n*SIL_N_SENS]), n, G, C, delay_steps, repeats; prints the seconds of each run (wall
 * clock, then the process's CPU time), then the final state. Each run writes its log into
 * fresh memory, as a simulator returning new arrays does (the time includes allocating and
 * first touching it). */
int main(int argc, char **argv)
{
    int n = atoi(argv[2]), G = atoi(argv[3]), C = atoi(argv[4]), delay = atoi(argv[5]);
    int reps = atoi(argv[6]);
    const size_t ns = SIL_MEASURED ? (size_t)SIL_N_SENS * (size_t)n : 0u;
    double x0[SBTWR_N_X], p[SBTWR_N_PARAMS];
    double *g = malloc(sizeof(double) * (size_t)G), *c = malloc(sizeof(double) * (C + 1u));
    double *ref = malloc(sizeof(double) * SBTWR_N_REF * (size_t)n);
    double *sens = malloc(sizeof(double) * (ns + 1u));
    double *LOG = NULL, *SLOW = NULL;
    FILE *f = fopen(argv[1], "rb");
    int ok = f && fread(x0, sizeof(double), SBTWR_N_X, f) == SBTWR_N_X
             && fread(p, sizeof(double), SBTWR_N_PARAMS, f) == SBTWR_N_PARAMS
             && fread(g, sizeof(double), (size_t)G, f) == (size_t)G
             && fread(c, sizeof(double), (size_t)C, f) == (size_t)C
             && fread(ref, sizeof(double), SBTWR_N_REF * (size_t)n, f) == SBTWR_N_REF * (size_t)n
             && fread(sens, sizeof(double), ns, f) == ns;
    if (argc < 7) return 2;
    if (f) fclose(f);
    if (!ok || !g || !c || !ref || !sens) return 2;
    for (int r = 0; r <= reps; r++) {  /* run 0 is the warm-up */
        struct timespec t0, t1, c0, c1;
        free(LOG);
        free(SLOW);
        clock_gettime(CLOCK_MONOTONIC, &t0);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
        LOG = malloc(sizeof(double) * SIL_N_LOG * (size_t)n);
        SLOW = malloc(sizeof(double) * (SIL_N_SLOW > 0 ? SIL_N_SLOW : 1) * (size_t)n);
        if (!LOG || !SLOW) return 2;
        int done = sil_run(x0, x0, NULL, ref, p, 0, p, 0, g, NULL, sens, c, n, 10, 1e-3, 1,
                           delay, 50.0, 1.0, 0.0, LOG, SLOW);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        if (done != n) return 3;
        double sec = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
        double cpu = (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec);
        if (r > 0) printf("%.9f %.9f\n", sec, cpu);
    }
    for (int i = 0; i < SBTWR_N_X; i++) printf("%.17g ", LOG[(size_t)SIL_N_LOG * (n - 1) + i]);
    printf("\n");
    return 0;
}
"""


@contextmanager
def _program(srcs: dict[str, str], inputs: list[np.ndarray], n: int, n_gains: int,
             n_consts: int, delay: int) -> Iterator[tuple[str, Callable[[int], Any]]]:
    """The SIL sources compiled with ``MAIN`` in a temporary folder, its input written:
    (compile command, ``run(repeats)`` -> ((wall, CPU) seconds of each run, final state))."""
    cc = cbuild.host_compiler()
    c_files = ["main.c", *sorted(f for f in srcs if f.endswith(".c"))]
    with tempfile.TemporaryDirectory() as td:
        d = Path(td)
        for name, text in srcs.items():
            (d / name).write_text(text)
        (d / "main.c").write_text(MAIN)
        exe = d / "plain"
        subprocess.run([cc, "-O2", "-std=c99", "-DSBTWR_DOUBLE", "-I", str(d),
                        *(str(d / f) for f in c_files), "-o", str(exe), "-lm"], check=True,
                       capture_output=True)
        inp = d / "in.bin"
        inp.write_bytes(np.concatenate([np.ravel(a) for a in inputs]).astype("<f8").tobytes())

        def run(repeats: int) -> tuple[list[tuple[float, float]], np.ndarray]:
            out = subprocess.run([str(exe), str(inp), str(n), str(n_gains), str(n_consts),
                                  str(delay), str(repeats)], check=True, capture_output=True,
                                 text=True)
            lines = out.stdout.split("\n")
            times = [tuple(float(v) for v in t.split()) for t in lines[:repeats]]
            return [(w, c) for w, c in times], np.array(
                [float(v) for v in lines[repeats].split()])

        yield f"{cc} -O2 -std=c99 -DSBTWR_DOUBLE {' '.join(c_files)}", run


def _plain(srcs: dict[str, str], inputs: list[np.ndarray], n: int, n_gains: int,
           n_consts: int, delay: int, repeats: int) -> tuple[str, list[float], np.ndarray]:
    """Compile the SIL sources with ``MAIN`` and run it: (compile command, run times [s, wall],
    final state)."""
    with _program(srcs, inputs, n, n_gains, n_consts, delay) as (command, run):
        clocks, x_final = run(repeats)
    return command, [w for w, _ in clocks], x_final


def interleaved(ours: Callable[[], object], x0: np.ndarray, p: np.ndarray, gains: np.ndarray,
                ref: np.ndarray, alternations: int = 21) -> tuple[Paired, Paired]:
    """``ours`` (a callable running the same loop) and the plain C loop of ``run`` timed
    alternately (``timing.interleave``): a = ours, b = plain C, each pair one right after the
    other; (wall clock, CPU time). The plain C program times its loop inside (its start and
    its input's reading are outside)."""
    n = ref.shape[0] - 1
    with _program(sil.sources("smc"), [x0, p, gains, ref[:n]], n, gains.size, 0, 0) as (_, run):
        wall, cpu = interleave(timed(ours), lambda: run(1)[0][0], alternations)
    return wall, cpu


def run(x0: np.ndarray, p: np.ndarray, gains: np.ndarray, ref: np.ndarray,
        repeats: int = 9) -> dict[str, Any]:
    """Median wall time of the plain C loop over ``ref`` (n+1, n_ref) and its final state."""
    n = ref.shape[0] - 1
    command, times, x_final = _plain(sil.sources("smc"), [x0, p, gains, ref[:n]], n,
                                     gains.size, 0, 0, repeats)
    med = float(np.median(times))
    return {"name": "plain C loop: generated C model (RK4) + generated C controller, "
                    "timed in C",
            "command": f"{command}; clock_gettime around sil_run (bench/plain_c.py)",
            "wall_s": med, "spread": (max(times) - min(times)) / med, "sim_s": n * 1e-3,
            "x_final": x_final}


def run_measured(sc: Any, ctl: Any, gains: np.ndarray, repeats: int = 9) -> dict[str, Any]:
    """Median wall time of the measured loop as a plain C program: the generated C sensor
    models, C EKF, C controller and C plant (the SIL loop's measured stages, double), over the
    scenario's reference with its default sensors, timed in C; and its final state."""
    from sbtwr.estimation import estimators
    from sbtwr.estimation.sensors import draw_errors
    from sbtwr.sim.loop import delay_steps

    spec, est = sc.sensors, estimators.load(sc.estimator)
    ref = sc.reference_samples()
    n = ref.shape[0] - 1
    consts = np.concatenate([spec.imu.mount, [spec.encoders.counts_per_rev],
                             est.config(spec, sc.sim.dt)])
    sens = draw_errors(spec, n, sc.sim.dt).rows()
    assert sc.x0.size == len(layout.state())
    command, times, x_final = _plain(
        sil.sources(ctl.name, estimator=sc.estimator),
        [sc.x0, sc.plant.vector(), gains, consts, ref[:n], sens], n, gains.size, consts.size,
        delay_steps(spec, sc.sim), repeats)
    med = float(np.median(times))
    return {"name": "plain C measured loop: generated C sensors, EKF, controller, plant "
                    "(RK4), timed in C",
            "command": f"{command}; clock_gettime around sil_run (bench/plain_c.py)",
            "wall_s": med, "spread": (max(times) - min(times)) / med, "sim_s": n * 1e-3,
            "x_final": x_final}

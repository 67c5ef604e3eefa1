"""The limit for this algorithm on this machine: the same closed loop as a plain C program.

The generated C model (RK4, double) and the generated C controller (double) in
``runtime/host_c/csrc/sil_loop.c``'s loop, called from a C ``main`` that times each run with
``clock_gettime`` (no Python in the timed region). Compiled with the compiler and flags of the
simulator's own library (``runtime.cbuild``: -O2 -std=c99).
"""

from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from sbtwr.core import cbuild
from sbtwr.host_c import sil

from .timing import Paired, interleave, timed

MAIN = r"""
#define _POSIX_C_SOURCE 199309L
#include "sbtwr_controller.h"
#define NP ((size_t)SBTWR_N_PARAMS)
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

int sil_run(const double *x0, const double *theta0, const double *ref, const double *pp,
            int pp_stride, const double *pc, int pc_stride, const double *gains, int n,
            int theta_every, double dt, int substeps, double torque_limit, double fall_angle,
            double friction, double *X, double *LOG, double *TH);

/* argv: input file (x0[7], p[NP], gains[G], ref[n*7]), n, G, nlog, repeats; prints the
 * seconds of each run (wall clock, then the process's CPU time), then the final state. */
int main(int argc, char **argv)
{
    int n = atoi(argv[2]), G = atoi(argv[3]), nlog = atoi(argv[4]), reps = atoi(argv[5]);
    double x0[7], p[NP], *g = malloc(sizeof(double) * (size_t)G);
    double *ref = malloc(sizeof(double) * 7u * (size_t)n);
    double *X = malloc(sizeof(double) * 8u * (size_t)n);
    double *LOG = malloc(sizeof(double) * (size_t)nlog * (size_t)n);
    FILE *f = fopen(argv[1], "rb");
    int ok = f && fread(x0, sizeof(double), 7, f) == 7 && fread(p, sizeof(double), NP, f) == NP
             && fread(g, sizeof(double), (size_t)G, f) == (size_t)G
             && fread(ref, sizeof(double), 7u * (size_t)n, f) == 7u * (size_t)n;
    if (f) fclose(f);
    if (!ok || !g || !ref || !X || !LOG) return 2;
    for (int r = 0; r <= reps; r++) {  /* run 0 is the warm-up */
        struct timespec t0, t1, c0, c1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
        int done = sil_run(x0, NULL, ref, p, 0, p, 0, g, n, 1, 1e-3, 1, 50.0, 1.0, 0.0,
                           X, LOG, NULL);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        if (done != n) return 3;
        double sec = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
        double cpu = (double)(c1.tv_sec - c0.tv_sec) + 1e-9 * (double)(c1.tv_nsec - c0.tv_nsec);
        if (r > 0) printf("%.9f %.9f\n", sec, cpu);
    }
    for (int i = 0; i < 7; i++) printf("%.17g ", X[8 * (n - 1) + i]);
    printf("\n");
    return 0;
}
"""


def _build_plain(d: Path, x0: np.ndarray, p: np.ndarray, gains: np.ndarray, ref: np.ndarray
                 ) -> tuple[list[str], str]:
    """The plain C loop's program built in ``d`` and its input written: (the command without
    its repeat count, the compiler)."""
    srcs = sil.sources("smc")
    n = ref.shape[0] - 1
    cc = cbuild.host_compiler()
    for name, text in srcs.items():
        (d / name).write_text(text)
    (d / "main.c").write_text(MAIN)
    exe = d / "plain"
    c_files = [str(d / f) for f in ("main.c", "sil_loop.c", "sil_plant.c",
                                     "sbtwr_controller.c")]
    subprocess.run([cc, "-O2", "-std=c99", "-DSBTWR_DOUBLE", "-I", str(d), *c_files,
                    "-o", str(exe), "-lm"], check=True, capture_output=True)
    inp = d / "in.bin"
    inp.write_bytes(np.concatenate([x0, p, gains, ref[:n].ravel()]).astype("<f8").tobytes())
    nlog = 2 + 12 + 1
    return [str(exe), str(inp), str(n), str(gains.size), str(nlog)], cc


def _run_plain(cmd: list[str], repeats: int) -> tuple[list[tuple[float, float]], np.ndarray]:
    """(wall, CPU) seconds of each of ``repeats`` runs (after the program's warm-up run) and
    the final state."""
    out = subprocess.run([*cmd, str(repeats)], check=True, capture_output=True, text=True)
    lines = out.stdout.split("\n")
    times = [tuple(float(v) for v in t.split()) for t in lines[:repeats]]
    return ([(w, c) for w, c in times],
            np.array([float(v) for v in lines[repeats].split()]))


def run(x0: np.ndarray, p: np.ndarray, gains: np.ndarray, ref: np.ndarray,
        repeats: int = 9) -> dict[str, Any]:
    """Median wall time of the plain C loop over ``ref`` (n+1, 7) and its final state."""
    n = ref.shape[0] - 1
    with tempfile.TemporaryDirectory() as td:
        cmd, cc = _build_plain(Path(td), x0, p, gains, ref)
        clocks, x_final = _run_plain(cmd, repeats)
    times = [w for w, _ in clocks]
    med = float(np.median(times))
    return {"name": "plain C loop: generated C model (RK4) + generated C controller, "
                    "timed in C",
            "command": f"{cc} -O2 -std=c99 -DSBTWR_DOUBLE main.c sil_loop.c sil_plant.c "
                       "sbtwr_controller.c; clock_gettime around sil_run (bench/plain_c.py)",
            "wall_s": med, "spread": (max(times) - min(times)) / med, "sim_s": n * 1e-3,
            "x_final": x_final}


def interleaved(ours: Callable[[], object], x0: np.ndarray, p: np.ndarray, gains: np.ndarray,
                ref: np.ndarray, alternations: int = 21) -> tuple[Paired, Paired]:
    """``ours`` (a callable running the same loop) and the plain C loop timed alternately
    (``timing.interleave``): a = ours, b = plain C, each pair one right after the other; (wall
    clock, CPU time). The plain C program times its loop inside (its start and its input's
    reading are outside)."""
    with tempfile.TemporaryDirectory() as td:
        cmd, _ = _build_plain(Path(td), x0, p, gains, ref)
        wall, cpu = interleave(timed(ours), lambda: _run_plain(cmd, 1)[0][0], alternations)
    return wall, cpu


MAIN_MEASURED = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "sbtwr_controller.h" /* SBTWR_N_PARAMS */

int sil_run_measured(const double *x0, const double *xhat0, const double *theta0,
                     const double *ref, const double *pp, int pp_stride, const double *pc,
                     int pc_stride, const double *gains, const double *sens,
                     const double *consts, int n, int slow_every, double dt, int substeps,
                     int delay_steps, double torque_limit, double fall_angle,
                     double friction, double *LOG, double *SLOW);

/* argv: input file (x0[7], p[SBTWR_N_PARAMS], gains[G], consts[C], ref[n*7], sens[n*8]), n,
 * G, C, nlog, nslow, delay_steps, repeats; prints the seconds of each run, then the final
 * state. Each run writes its log into fresh memory, as a simulator returning new arrays
 * does (the time includes allocating and first touching it). */
int main(int argc, char **argv)
{
    int n = atoi(argv[2]), G = atoi(argv[3]), C = atoi(argv[4]), nlog = atoi(argv[5]);
    int nslow = atoi(argv[6]), delay = atoi(argv[7]), reps = atoi(argv[8]);
    double x0[7], p[SBTWR_N_PARAMS];
    double *g = malloc(sizeof(double) * (size_t)G), *c = malloc(sizeof(double) * (size_t)C);
    double *ref = malloc(sizeof(double) * 7u * (size_t)n);
    double *sens = malloc(sizeof(double) * 8u * (size_t)n);
    double *LOG = NULL, *SLOW = NULL;
    FILE *f = fopen(argv[1], "rb");
    int ok = f && fread(x0, sizeof(double), 7, f) == 7
             && fread(p, sizeof(double), SBTWR_N_PARAMS, f) == SBTWR_N_PARAMS
             && fread(g, sizeof(double), (size_t)G, f) == (size_t)G
             && fread(c, sizeof(double), (size_t)C, f) == (size_t)C
             && fread(ref, sizeof(double), 7u * (size_t)n, f) == 7u * (size_t)n
             && fread(sens, sizeof(double), 8u * (size_t)n, f) == 8u * (size_t)n;
    if (f) fclose(f);
    if (!ok || !g || !c || !ref || !sens) return 2;
    for (int r = 0; r <= reps; r++) {  /* run 0 is the warm-up */
        struct timespec t0, t1;
        free(LOG);
        free(SLOW);
        clock_gettime(CLOCK_MONOTONIC, &t0);
        LOG = malloc(sizeof(double) * (size_t)nlog * (size_t)n);
        SLOW = malloc(sizeof(double) * (size_t)(nslow > 0 ? nslow : 1) * (size_t)n);
        if (!LOG || !SLOW) return 2;
        int done = sil_run_measured(x0, x0, NULL, ref, p, 0, p, 0, g, sens, c, n, 10, 1e-3, 1,
                                    delay, 50.0, 1.0, 0.0, LOG, SLOW);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        if (done != n) return 3;
        double sec = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
        if (r > 0) printf("%.9f\n", sec);
    }
    for (int i = 0; i < 7; i++) printf("%.17g ", LOG[(size_t)nlog * (size_t)(n - 1) + i]);
    printf("\n");
    return 0;
}
"""


def run_measured(sc: Any, ctl: Any, gains: np.ndarray, repeats: int = 9) -> dict[str, Any]:
    """Median wall time of the measured loop as a plain C program: the generated C sensor
    models, C EKF, C controller and C plant (``runtime/host_c/csrc/sil_measured.c``, double),
    over the
    scenario's reference with its default sensors, timed in C; and its final state."""
    from sbtwr.estimation import estimators
    from sbtwr.estimation.sensors import draw_errors
    from sbtwr.sim.loop import Layout, delay_steps

    spec, est = sc.sensors, estimators.load(sc.estimator)
    srcs = sil.sources(ctl.name, estimator=sc.estimator)
    ref = sc.reference_samples()
    n = ref.shape[0] - 1
    p = sc.plant.vector()
    consts = np.concatenate([spec.imu.mount, [spec.encoders.counts_per_rev],
                             est.config(spec, sc.sim.dt)])
    sens = draw_errors(spec, n, sc.sim.dt).rows()
    lay = Layout(len(ctl.diag_names), ctl.n_theta, True, est.n_est)
    delay = delay_steps(spec, sc.sim)
    cc = cbuild.host_compiler()
    c_files = ("main.c", "sil_measured.c", "sil_plant.c", "sbtwr_controller.c",
               "sbtwr_estimator.c")
    with tempfile.TemporaryDirectory() as td:
        d = Path(td)
        for name, text in srcs.items():
            (d / name).write_text(text)
        (d / "main.c").write_text(MAIN_MEASURED)
        exe = d / "plain"
        subprocess.run([cc, "-O2", "-std=c99", "-DSBTWR_DOUBLE", "-I", str(d),
                        *(str(d / f) for f in c_files), "-o", str(exe), "-lm"], check=True,
                       capture_output=True)
        inp = d / "in.bin"
        inp.write_bytes(np.concatenate([sc.x0, p, gains, consts, ref[:n].ravel(),
                                        sens.ravel()]).astype("<f8").tobytes())
        out = subprocess.run([str(exe), str(inp), str(n), str(gains.size), str(consts.size),
                              str(lay.n_log), str(lay.n_slow), str(delay), str(repeats)],
                             check=True, capture_output=True, text=True)
    lines = out.stdout.split("\n")
    times = [float(t) for t in lines[:repeats]]
    med = float(np.median(times))
    return {"name": "plain C measured loop: generated C sensors, EKF, controller, plant "
                    "(RK4), timed in C",
            "command": f"{cc} -O2 -std=c99 -DSBTWR_DOUBLE main.c {' '.join(c_files[1:])}; "
                       "clock_gettime around sil_run_measured (bench/plain_c.py)",
            "wall_s": med, "spread": (max(times) - min(times)) / med, "sim_s": n * 1e-3,
            "x_final": np.array([float(v) for v in lines[repeats].split()])}

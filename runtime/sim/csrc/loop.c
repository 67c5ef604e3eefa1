/* The closed loop's driver around a CasADi-generated step `loop_step` (runtime/sim/step.py,
 * build_step): the one compiled loop, whatever stages (sensors, estimator, delay, motors) the
 * step has.
 *
 * loop_step(z[nz], ref[LOOP_N_REF], p_plant[np], p_ctrl[np], gains[ng], sens[ns], consts[nc])
 *   -> (z_next[nz], log[nlog], slow[nslow])
 * z is the loop's whole state; the last log entry is a status code (1 ok, 0 stopped, -1 fell,
 * -2 non-finite). Per step the loop writes the log to row k of LOG (C order) and, every
 * `slow_every` steps, the slow log (estimator state, adapted parameters) to a row of SLOW. It
 * stops after the first step whose code is not 1. Work arrays are allocated once per run.
 * loop_config.h (written by runtime/sim/loop.py from the generated layouts) gives the sizes;
 * a step without sensors has ns = nc = 0 and takes sens = consts = NULL. z holds the state at
 * the start and, on return, the state after the last step taken, so a long run can be driven in
 * chunks (runtime/sim/loop.py, Runner: Ctrl-C is seen between them) with the same results.
 * With a dither block (sbtwr_dither.h, the torque dither stage), the last SBTWR_N_U entries of
 * each period's sens row are that period's dither (k0 + k: the period since the run's start),
 * written into a copy of the row; the step adds them to the controller's output.
 */
#include <stdlib.h>
#include <string.h>

#define SBTWR_DOUBLE /* the dither in double, as the step */
#include "sbtwr_dither.h"
#include "loop_config.h"
#include "loop_step.h"

#define LOOP_MAX_ARG 16
#define LOOP_MAX_RES 8

/* Returns the number of steps taken (n if the run completed), or -1 if the work arrays cannot
 * be sized or allocated. *_stride: 0 for an input constant over the run, its length for one row
 * per step. SLOW receives floor(steps / slow_every) rows (after steps slow_every,
 * 2 slow_every, ...). */
int loop_run(double *z, const double *ref, const double *pp, int pp_stride,
             const double *pc, int pc_stride, const double *gains, const double *sens,
             int sens_stride, const double *consts, int n, int slow_every, double *LOG,
             double *SLOW, const sbtwr_dither *dither, int k0) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    const casadi_real *arg[LOOP_MAX_ARG];
    casadi_real *res[LOOP_MAX_RES];
    casadi_int *iw;
    casadi_real *w, *zbuf, *zcur, *znext, *tmp, *slow, *srow;
    int k, done = 0;
    const int nz = (int)loop_step_sparsity_out(0)[0];
    const int nlog = (int)loop_step_sparsity_out(1)[0];
    const int nslow = (int)loop_step_sparsity_out(2)[0];

    if (loop_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w) || sz_arg > LOOP_MAX_ARG ||
        sz_res > LOOP_MAX_RES || slow_every < 1)
        return -1;
    iw = (casadi_int *)malloc((size_t)(sz_iw > 0 ? sz_iw : 1) * sizeof(casadi_int));
    w = (casadi_real *)malloc((size_t)(sz_w > 0 ? sz_w : 1) * sizeof(casadi_real));
    zbuf = (casadi_real *)malloc((2u * (size_t)nz + (size_t)nslow + (size_t)sens_stride + 1u) *
                                 sizeof(casadi_real));
    if (!iw || !w || !zbuf) {
        free(iw);
        free(w);
        free(zbuf);
        return -1;
    }
    zcur = zbuf;
    znext = zbuf + nz;
    slow = zbuf + 2 * nz;
    srow = slow + nslow;
    memcpy(zcur, z, (size_t)nz * sizeof(double));
    for (k = 0; k < n; ++k) {
        double *log = LOG + (size_t)k * (size_t)nlog;
        arg[0] = zcur;
        arg[1] = ref + (size_t)k * (size_t)LOOP_N_REF;
        arg[2] = pp + (size_t)k * (size_t)pp_stride;
        arg[3] = pc + (size_t)k * (size_t)pc_stride;
        arg[4] = gains;
        arg[5] = sens ? sens + (size_t)k * (size_t)sens_stride : 0;
        if (dither && sens && sens_stride >= (int)SBTWR_N_U) { /* the dither stage's hook */
            memcpy(srow, arg[5], (size_t)sens_stride * sizeof(double));
            sbtwr_dither_add(dither, (uint32_t)(k0 + k), srow + sens_stride - (int)SBTWR_N_U);
            arg[5] = srow;
        }
        arg[6] = consts;
        res[0] = znext;
        res[1] = log;
        res[2] = slow;
        loop_step(arg, res, iw, w, 0);
        if (nslow > 0 && (k + 1) % slow_every == 0)
            memcpy(SLOW + (size_t)((k + 1) / slow_every - 1) * (size_t)nslow, slow,
                   (size_t)nslow * sizeof(double));
        done = k + 1;
        tmp = zcur;
        zcur = znext;
        znext = tmp;
        if (log[nlog - 1] < 0.5)
            break;
    }
    memcpy(z, zcur, (size_t)nz * sizeof(double));
    free(iw);
    free(w);
    free(zbuf);
    return done;
}

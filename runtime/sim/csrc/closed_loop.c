/* Closed-loop driver around a CasADi-generated step function `cl_step` (runtime/simulate.py).
 *
 * cl_step(z[nz], ref[CL_N_REF], p_plant[np], p_ctrl[np], gains[ng]) -> (z_next[nz],
 * log[nlog]), with z = [x(CL_N_X); alive; theta] and the last log entry a status code (1 ok,
 * 0 stopped, -1 fell, -2 non-finite); cl_config.h (written by runtime/simulate.py from the
 * generated layouts) gives the sizes. Per step the loop writes x and alive (CL_N_X + 1
 * values) to row k of X and the log to row k of LOG (C order); theta, which can be long, only
 * every `theta_every` steps to TH. It stops after the first step whose code is not 1. Work
 * arrays are allocated once per run.
 */
#include <stdlib.h>
#include <string.h>

#include "cl_config.h"
#include "cl_step.h"

#define CL_MAX_ARG 16
#define CL_MAX_RES 8

/* Returns the number of steps taken (n if the run completed), or -1 if the work arrays cannot
 * be sized or allocated. pp_stride / pc_stride: 0 for constant parameters, the number of
 * parameters for one row per step. TH receives floor(steps / theta_every) rows of
 * nz - CL_N_X - 1 values (theta after steps theta_every, 2 theta_every, ...). */
int cl_run(const double *z0, const double *ref, const double *pp, int pp_stride,
           const double *pc, int pc_stride, const double *gains, int n, int theta_every,
           double *X, double *LOG, double *TH) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    const casadi_real *arg[CL_MAX_ARG];
    casadi_real *res[CL_MAX_RES];
    casadi_int *iw;
    casadi_real *w, *zbuf, *zcur, *znext, *tmp;
    int k, done = 0;
    const int nz = (int)cl_step_sparsity_out(0)[0];
    const int nlog = (int)cl_step_sparsity_out(1)[0];
    const int nt = nz - (CL_N_X + 1);

    if (cl_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w) || sz_arg > CL_MAX_ARG ||
        sz_res > CL_MAX_RES || theta_every < 1)
        return -1;
    iw = (casadi_int *)malloc((size_t)(sz_iw > 0 ? sz_iw : 1) * sizeof(casadi_int));
    w = (casadi_real *)malloc((size_t)(sz_w > 0 ? sz_w : 1) * sizeof(casadi_real));
    zbuf = (casadi_real *)malloc(2u * (size_t)nz * sizeof(casadi_real));
    if (!iw || !w || !zbuf) {
        free(iw);
        free(w);
        free(zbuf);
        return -1;
    }
    zcur = zbuf;
    znext = zbuf + nz;
    memcpy(zcur, z0, (size_t)nz * sizeof(double));
    for (k = 0; k < n; ++k) {
        double *log = LOG + (size_t)k * (size_t)nlog;
        arg[0] = zcur;
        arg[1] = ref + (size_t)k * (size_t)CL_N_REF;
        arg[2] = pp + (size_t)k * (size_t)pp_stride;
        arg[3] = pc + (size_t)k * (size_t)pc_stride;
        arg[4] = gains;
        res[0] = znext;
        res[1] = log;
        cl_step(arg, res, iw, w, 0);
        memcpy(X + (size_t)k * (size_t)(CL_N_X + 1), znext,
               (size_t)(CL_N_X + 1) * sizeof(double));
        if (nt > 0 && (k + 1) % theta_every == 0)
            memcpy(TH + (size_t)((k + 1) / theta_every - 1) * (size_t)nt, znext + CL_N_X + 1,
                   (size_t)nt * sizeof(double));
        done = k + 1;
        tmp = zcur;
        zcur = znext;
        znext = tmp;
        if (log[nlog - 1] < 0.5)
            break;
    }
    free(iw);
    free(w);
    free(zbuf);
    return done;
}

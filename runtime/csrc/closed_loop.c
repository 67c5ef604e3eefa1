/* Closed-loop driver around a CasADi-generated step function `cl_step` (runtime/simulate.py).
 *
 * cl_step(z[nz], ref[7], p_plant[11], p_ctrl[11], gains[ng]) -> (z_next[nz], log[nlog]), with
 * z = [x(7); alive; theta] and the last log entry a status code (1 ok, 0 stopped, -1 fell,
 * -2 non-finite). The loop writes step k's outputs straight into row k of Z and LOG (C order),
 * so nothing is copied or allocated per step; it stops after the first step whose code is not 1.
 */
#include <stdlib.h>

#include "cl_step.h"

#define CL_MAX_ARG 16
#define CL_MAX_RES 8

/* Returns the number of steps written (n if the run completed), or -1 if the work arrays
 * cannot be sized or allocated. pp_stride is 0 for a constant plant, 11 for one row per step. */
int cl_run(const double *z0, const double *ref, const double *pp, int pp_stride,
           const double *pc, const double *gains, int n, double *Z, double *LOG) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    const casadi_real *arg[CL_MAX_ARG];
    casadi_real *res[CL_MAX_RES];
    casadi_int *iw;
    casadi_real *w;
    int k, done = 0;
    const int nz = (int)cl_step_sparsity_out(0)[0];
    const int nlog = (int)cl_step_sparsity_out(1)[0];

    if (cl_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w) || sz_arg > CL_MAX_ARG || sz_res > CL_MAX_RES)
        return -1;
    iw = (casadi_int *)malloc((size_t)(sz_iw > 0 ? sz_iw : 1) * sizeof(casadi_int));
    w = (casadi_real *)malloc((size_t)(sz_w > 0 ? sz_w : 1) * sizeof(casadi_real));
    if (!iw || !w) {
        free(iw);
        free(w);
        return -1;
    }
    for (k = 0; k < n; ++k) {
        arg[0] = k == 0 ? z0 : Z + (size_t)(k - 1) * (size_t)nz;
        arg[1] = ref + (size_t)k * 7u;
        arg[2] = pp + (size_t)k * (size_t)pp_stride;
        arg[3] = pc;
        arg[4] = gains;
        res[0] = Z + (size_t)k * (size_t)nz;
        res[1] = LOG + (size_t)k * (size_t)nlog;
        cl_step(arg, res, iw, w, 0);
        done = k + 1;
        if (res[1][nlog - 1] < 0.5)
            break;
    }
    free(iw);
    free(w);
    return done;
}

/* pil_plant_glue.c - plain double-pointer entry points to the CasADi-generated plant functions
 * pil_sense and pil_advance (sbtwr.target.pil_plant), so the host calls each through ctypes
 * without CasADi's per-call conversions. Work arrays are static (sized on first use and
 * checked): the host plant is not re-entrant, one run at a time per process. */
#include "pil_plant.h"

#define GLUE_W 65536
#define GLUE_IW 256

static casadi_real w[GLUE_W];
static casadi_int iw[GLUE_IW];

static int fits(int (*work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *))
{
    casadi_int na, nr, niw, nw;
    return work(&na, &nr, &niw, &nw) == 0 && na <= 8 && nr <= 8 && niw <= GLUE_IW &&
           nw <= GLUE_W;
}

/* -> 0, or -1 if the work arrays are too small. */
int pil_plant_sense(const double *zp, const double *p, const double *m, const double *err,
                    const double *consts, double *gyro, double *accel, double *counts)
{
    const casadi_real *arg[8] = {zp, p, m, err, consts};
    casadi_real *res[8] = {gyro, accel, counts};
    if (!fits(pil_sense_work))
        return -1;
    return pil_sense(arg, res, iw, w, 0);
}

int pil_plant_advance(const double *zp, const double *act, const double *p, const double *m,
                      double *zp_next, double *u_applied, double *i_end, double *tau_motor)
{
    const casadi_real *arg[8] = {zp, act, p, m};
    casadi_real *res[8] = {zp_next, u_applied, i_end, tau_motor};
    if (!fits(pil_advance_work))
        return -1;
    return pil_advance(arg, res, iw, w, 0);
}

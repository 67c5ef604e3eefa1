/* pil_plant_glue.c - plain double-pointer entry points to the CasADi-generated plant functions
 * pil_sense and pil_advance (sbtwr.target.pil_plant), so the host calls each through ctypes
 * without CasADi's per-call conversions. Work arrays are static (sized on first use and
 * checked): the host plant is not re-entrant, one run at a time per process. */
#include <math.h>
#include <stdint.h>
#include <string.h>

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
                    const double *consts, double *z, double *counts)
{
    const casadi_real *arg[8] = {zp, p, m, err, consts};
    casadi_real *res[8] = {z, counts};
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

/* The host's work of one run between the exchanges with the firmware, in C so that no
 * interpreter overhead sits in the period (sbtwr.target.pil_loop drives it; the firmware's
 * blocks are 4-byte words, sbtwr.target.pil_protocol). Every pointer is owned by the caller
 * for the whole run. */
typedef struct {
    int n, nz, nq, nu, n_err, n_sens, pp_stride, npar, nref, words, voltage, i_alpha, n_po;
    int w_flags, w_valid, w_factor, w_z, w_counts, w_ref, w_params, n_zm, n_c;
    int o_events, o_act, o_tau_e, o_u, o_xhat, n_x;
    uint32_t ev_overrun;
    double fall;
    const double *sens, *pp;
    const float *ref32, *pc32;
    const uint32_t *flags, *valid; /* per period: the block's flags, the groups delivered */
    uint32_t *samples; /* n x words: the sample blocks sent */
    double *zn_log, *po_log; /* n x nz; n x n_po = u_applied, i_end, tau_motor */
    double *zp, *zn, *act, *p, *m, *err, *consts, *z, *counts, *u_applied, *i_end, *tau_motor,
        *prev_act;
} pil_run;

static void put_floats(uint32_t *dst, const double *src, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        float f = (float)src[i];
        memcpy(dst + i, &f, sizeof f);
    }
}

/* Period k's sample block from the plant at z_k (zp): its errors, its params, the
 * measurement vector and the counters' counts (the registry's layout, pil_protocol). */
int pil_run_sample(pil_run *r, int k)
{
    uint32_t *s = r->samples + (size_t)k * (size_t)r->words;
    const float zero = 0.0f;
    int i;
    memcpy(r->err, r->sens + (size_t)k * (size_t)r->n_sens, (size_t)r->n_err * sizeof(double));
    if (r->pp_stride)
        memcpy(r->p, r->pp + (size_t)k * (size_t)r->pp_stride, (size_t)r->npar * sizeof(double));
    if (pil_plant_sense(r->zp, r->p, r->m, r->err, r->consts, r->z, r->counts))
        return -1;
    s[r->w_flags] = r->flags[k];
    s[r->w_valid] = r->valid[k];
    memcpy(s + r->w_factor, &zero, sizeof zero);
    put_floats(s + r->w_z, r->z, r->n_zm);
    for (i = 0; i < r->n_c; ++i) {
        int32_t c = (int32_t)r->counts[i];
        memcpy(s + r->w_counts + i, &c, sizeof c);
    }
    memcpy(s + r->w_ref, r->ref32 + (size_t)k * (size_t)r->nref, (size_t)r->nref * 4u);
    memcpy(s + r->w_params, r->pc32 + (size_t)k * (size_t)r->npar, (size_t)r->npar * 4u);
    return 0;
}

/* The plant over one period (zn from zp under act). */
int pil_run_advance(pil_run *r)
{
    return pil_plant_advance(r->zp, r->act, r->p, r->m, r->zn, r->u_applied, r->i_end,
                             r->tau_motor);
}

/* zp = zn (ahead: before sensing z_{k+1}, the queue's newest slot not yet written). */
void pil_run_step_state(pil_run *r)
{
    memcpy(r->zp, r->zn, (size_t)r->nz * sizeof(double));
}

static int all_finite(const double *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!(v[i] - v[i] == 0.0)) /* false for NaN and +-inf */
            return 0;
    return 1;
}

static int floats_finite(const uint32_t *v, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        float f;
        memcpy(&f, v + i, sizeof f);
        if (!(f - f == 0.0f))
            return 0;
    }
    return 1;
}

/* Period k's output block arrived: the actuation (kept from the last output that made its
 * slot when this one reports an overrun) into the plant's queue (ahead: the newest slot of
 * zn; lockstep: act, then the plant's period), period k logged, zp = zn. Returns 1 when the
 * run stops here (a non-finite state, command or estimate, or a fall), 0 to go on, -1 on a
 * work-array error. */
int pil_run_output(pil_run *r, int k, const uint32_t *out, int ahead)
{
    if (!(out[r->o_events] & r->ev_overrun)) {
        const uint32_t *a = out + (r->voltage ? r->o_tau_e : r->o_act);
        int i;
        for (i = 0; i < r->nu; ++i) {
            float f;
            memcpy(&f, a + i, sizeof f);
            r->prev_act[i] = (double)f;
        }
        for (i = r->nu; i < r->nq; ++i) { /* voltage output: [tau_expected; V] */
            float f;
            memcpy(&f, out + r->o_act + (i - r->nu), sizeof f);
            r->prev_act[i] = (double)f;
        }
    }
    if (ahead) {
        memcpy(r->zn + (r->nz - r->nq), r->prev_act, (size_t)r->nq * sizeof(double));
    } else {
        memcpy(r->act, r->prev_act, (size_t)r->nq * sizeof(double));
        if (pil_run_advance(r))
            return -1;
    }
    memcpy(r->zn_log + (size_t)k * (size_t)r->nz, r->zn, (size_t)r->nz * sizeof(double));
    {
        double *po = r->po_log + (size_t)k * (size_t)r->n_po;
        memcpy(po, r->u_applied, (size_t)r->nu * sizeof(double));
        memcpy(po + r->nu, r->i_end, 2u * sizeof(double));
        memcpy(po + r->nu + 2, r->tau_motor, 2u * sizeof(double));
    }
    if (!all_finite(r->zn, r->nz) || !floats_finite(out + r->o_u, r->nu) ||
        !floats_finite(out + r->o_xhat, r->n_x) || !(fabs(r->zn[r->i_alpha]) < r->fall))
        return 1;
    memcpy(r->zp, r->zn, (size_t)r->nz * sizeof(double));
    return 0;
}

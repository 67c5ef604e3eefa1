/* pil_app.c - the firmware application of the processor-in-the-loop run: see pil_app.h and
 * docs/firmware.md (what it does in each fault). Static storage only, no heap; every output
 * block is fully written each period. */
#include <string.h>

#include "pil_app.h"
#if PIL_VOLTAGE
#include "sbtwr_drive.h"
#include "sbtwr_motors.h"
#endif

static struct {
    pil_init_block cfg;
    SIL_STATE ctl;
    SIL_EST_STATE est;
    float params[SBTWR_N_PARAMS];
    float hist[PIL_QMAX][PIL_NQ]; /* the entries u_{k-L} .. u_{k-1} (PIL_NQ) */
    float xhat[SBTWR_N_X];
    int32_t counts_last[PIL_N_COUNTS];
    int L;
    int in_reset;
    uint32_t seq;
} app;

/* (Re)start the controller and the estimator at the estimate xhat0, with the encoders at
 * counts (a boot: power-on, or after a watchdog reset). */
static int32_t app_start(const float xhat0[SBTWR_N_X], const int32_t counts[PIL_N_COUNTS])
{
    int32_t status = (int32_t)SIL_INIT(app.params, app.cfg.gains, &app.ctl);
#if SIL_N_THETA > 0
    if (status == 0)
        status = (int32_t)SIL_SET_THETA(app.cfg.theta0, &app.ctl);
#endif
    if (status == 0)
        status = (int32_t)SIL_EST_INIT(app.params, app.cfg.est_config, xhat0, &app.est);
    memcpy(app.xhat, xhat0, sizeof app.xhat);
    memcpy(app.counts_last, counts, sizeof app.counts_last);
    memset(app.hist, 0, sizeof app.hist);
    return status;
}

int32_t pil_app_init(const pil_init_block *init)
{
    memset(&app, 0, sizeof app);
    app.cfg = *init;
    memcpy(app.params, init->params, sizeof app.params);
    app.L = (int)init->delay_d + 2;
    if (init->magic != PIL_MAGIC || app.L > PIL_QMAX || init->substeps < 1 ||
        init->delay_r < 0 || init->delay_r >= init->substeps)
        return (int32_t)SBTWR_ERR_INPUT;
    return app_start(init->xhat0, init->counts0);
}

static const int pil_counter_z[PIL_N_COUNTS] = PIL_COUNTER_Z;
static const uint32_t pil_counter_bit[PIL_N_COUNTS] = PIL_COUNTER_BIT;

/* The estimator stage: fuse the samples with the mean torque the wheels were expected to get
 * over the last period (the delay's split: r substeps of u_{k-d-2}, then u_{k-d-1}) and, with
 * voltage output, the voltages in effect just before t_k (u_{k-d-1}'s) and the controller's
 * motor model. */
static void stage_estimator(const pil_sample *in, pil_output *out)
{
    const float S = (float)app.cfg.substeps, r = (float)app.cfg.delay_r;
    float u_last[SBTWR_N_U], z[SBTWR_N_Z], xo[SBTWR_N_X];
    int i;
    for (i = 0; i < (int)SBTWR_N_U; ++i)
        u_last[i] = (r * app.hist[0][i] + (S - r) * app.hist[1][i]) / S;
    /* the block's z (the registry's layout, SBTWR_Z_*) with each counter's entry its counts'
     * increment since the counts last delivered, times one count */
    memcpy(z, in->z, sizeof z);
    for (i = 0; i < PIL_N_COUNTS; ++i)
        z[pil_counter_z[i]] = (float)(in->counts[i] - app.counts_last[i]) * app.cfg.count;
#if PIL_VOLTAGE
    out->status_est = (int32_t)SIL_EST_STEP(&app.est, u_last, app.hist[1] + SBTWR_N_U,
                                            app.cfg.motors, z, in->valid, xo);
#else /* no motors: no motor group is delivered, V and m are not read */
    out->status_est = (int32_t)SIL_EST_STEP(&app.est, u_last, NULL, NULL, z, in->valid, xo);
#endif
    /* SBTWR_REINIT is not an error: the estimator restarted itself and its outputs hold */
    if (out->status_est == (int32_t)SBTWR_OK || out->status_est == (int32_t)SBTWR_REINIT)
        memcpy(app.xhat, xo, sizeof app.xhat);
    else
        out->events |= PIL_EV_EST_ERROR;
    if (out->status_est == (int32_t)SBTWR_REINIT)
        out->events |= PIL_EV_EST_REINIT;
    for (i = 0; i < PIL_N_COUNTS; ++i) /* a delivered counter's counts become the last */
        if (in->valid & pil_counter_bit[i])
            app.counts_last[i] = in->counts[i];
}

/* The output stage: torque commands to what the actuators get (motor voltages from the
 * estimate's wheel rates, or the clipped torques), and the torque the estimator is told. */
static void stage_output(pil_output *out)
{
    int i;
#if PIL_VOLTAGE
    float w[2], i_exp[2];
    sbtwr_motors_wheel_rates(app.xhat, app.params, w);
    out->status_stage = (int32_t)sbtwr_output_stage(out->u, w, app.params, app.cfg.motors,
                                                    app.cfg.drive, out->act, out->duty, i_exp,
                                                    out->tau_expected);
#else
    const float lim = app.cfg.torque_limit;
    for (i = 0; i < (int)SBTWR_N_U; ++i) {
        out->act[i] = out->u[i] > lim ? lim : (out->u[i] < -lim ? -lim : out->u[i]);
        out->tau_expected[i] = out->act[i];
    }
#endif
    if (out->status_ctl != 0 || out->status_stage != 0) {
        out->events |= PIL_EV_SAFE; /* a refused step: the motors get nothing */
        for (i = 0; i < (int)SBTWR_N_U; ++i)
            out->act[i] = out->tau_expected[i] = out->duty[i] = 0.0f;
    }
}

/* A watchdog reset ends: the tilt from the accelerometer (at rest: accel = g [-sin, 0, cos]
 * of alpha, derive.model's sensors), every other state zero, the encoders as they read now. */
static void boot_from_samples(const pil_sample *in)
{
    float x0[SBTWR_N_X];
    memset(x0, 0, sizeof x0);
    x0[SBTWR_X_alpha] = SBTWR_ATAN2(-in->z[SBTWR_Z_ACCEL], in->z[SBTWR_Z_ACCEL + 2u]);
    (void)app_start(x0, in->counts);
}

static void write_logs(pil_output *out)
{
    const sbtwr_real *e = SIL_EST_ESTIMATE(&app.est);
    memcpy(out->xhat, app.xhat, sizeof out->xhat);
    memcpy(out->est, e, sizeof out->est);
#if SIL_N_THETA > 0
    memcpy(out->theta, SIL_THETA(&app.ctl), sizeof out->theta);
#endif
}

uint32_t pil_app_period(const pil_sample *in, pil_output *out)
{
    float *newest;
    int i;
    memset(out, 0, sizeof *out);
    out->seq = ++app.seq;
    if (in->flags & PIL_RESET) { /* held in reset: the motor drivers are off */
        app.in_reset = 1;
        out->events = PIL_EV_IN_RESET;
        return out->events;
    }
    pil_mark_begin();
    if (app.in_reset) {
        boot_from_samples(in);
        app.in_reset = 0;
        out->events |= PIL_EV_BOOTED;
    }
    if (in->flags & PIL_NEW_PARAMS) {
        memcpy(app.params, in->params, sizeof app.params);
        (void)SIL_SET_PARAMS(app.params, &app.ctl);
        (void)SIL_EST_SET_PARAMS(app.params, &app.est);
    }
    stage_estimator(in, out);
    pil_mark_est();
    out->status_ctl = (int32_t)SIL_STEP(&app.ctl, app.xhat, in->ref, out->u
                                        SIL_DIAG_ARG(out->diag));
    sbtwr_dither_add(&app.cfg.dither, app.seq - 1u, out->u); /* the dither stage: period k */
    pil_mark_ctl();
    stage_output(out);
    pil_mark_stage();
    if (in->flags & PIL_OVERRUN)
        pil_burn((uint32_t)(in->factor * (float)app.cfg.budget));
    if (pil_ticks_since_begin() > 0u) {
        /* the next tick came first: these outputs miss their slot, the actuators hold the
         * last ones, and the estimator is told so */
        out->events |= PIL_EV_OVERRUN;
    }
    for (i = 0; i + 1 < app.L; ++i)
        memcpy(app.hist[i], app.hist[i + 1], sizeof app.hist[i]);
    newest = app.hist[app.L - 1]; /* this period's entry (L >= 2: the last one before it) */
    if (out->events & PIL_EV_OVERRUN) {
        memcpy(newest, app.hist[app.L - 2], sizeof app.hist[0]);
        memcpy(out->tau_expected, newest, sizeof out->tau_expected);
    } else {
        memcpy(newest, out->tau_expected, sizeof out->tau_expected);
#if PIL_VOLTAGE
        memcpy(newest + SBTWR_N_U, out->act, SBTWR_N_V * sizeof(float));
#endif
    }
    write_logs(out);
    pil_mark_end();
    return out->events;
}

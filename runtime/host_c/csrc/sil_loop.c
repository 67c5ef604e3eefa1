/* Software-in-the-loop closed loop: the generated C controller (sbtwr_controller.c) and, as
 * the stages chosen by sil_config.h (written by runtime/host_c/sil.py) require, the generated C
 * estimator (sbtwr_estimator.c) and output stage (sbtwr_drive.c), all in sbtwr_real as firmware
 * builds them, on the generated C plant (sil_plant.c, double), with the compiled loop's
 * semantics (runtime/sim/step.py, build_step):
 *
 * - SIL_MEASURED: at t_k the sensors read the true state under the entry in effect just before
 *   t_k, the run's errors (sens row k) are added, the encoders truncate to counts; the
 *   estimator (or, SIL_EST_IDEAL, the true state) fuses the samples with the mean torque of the
 *   last period; the controller acts on its estimate; its output is applied `delay_steps` plant
 *   steps later. Without: the controller sees the true state and its output holds at once.
 * - SIL_MOTORS: the torques go through the output stage (the measured wheel rates: the
 *   plant's exact ones, or those of the estimate) to motor voltages, held over the period, on
 *   the plant with motors; drive = [m_plant; m_ctrl; supply; friction_compensation]. Without:
 *   the torques, clipped to +-torque_limit (with the viscous wheel friction), on the plant.
 * - dither (not NULL, sbtwr_dither.h): the torque dither stage adds period k's dither to the
 *   controller's output, as the compiled loop and the firmware do.
 *
 * Row k of LOG and every slow_every steps a row of SLOW are sbtwr.sim.result.Layout's (the
 * columns SIL_COL_* from it). The run stops after the first step that falls (code -1) or whose
 * state, torque, estimate or a C status is not finite / OK (code -2). Returns the steps taken,
 * or -(100 + status) if an init refused its input. */
#include <math.h>
#include <string.h>

#include "sbtwr_controller.h"
#include "sbtwr_dither.h"
#include "sil_config.h"
#if SIL_MEASURED && !SIL_EST_IDEAL
#include "sbtwr_estimator.h"
#endif
#if SIL_MOTORS
#include "sbtwr_drive.h"
#endif
#include "sil_plant.h"
#if SIL_TRACK
#include "sil_track.h" /* the gyro's track estimate feeds the estimator's odometry */
#endif

#define SIL_QMAX 64 /* queue entries kept for the delay: d + 2 <= SIL_QMAX */
#define SIL_HAS_EST (SIL_MEASURED && !SIL_EST_IDEAL)

static void to_real(sbtwr_real *dst, const double *src, unsigned n)
{
    unsigned i;
    for (i = 0; i < n; ++i)
        dst[i] = (sbtwr_real)src[i];
}

#if SIL_MEASURED
/* One encoder count [rad]: 2 pi / counts_per_rev (sbtwr.estimation.sensors.count_resolution);
 * consts = [mount, counts_per_rev, estimator config]. */
static double count_size(const double *consts)
{
    return 2.0 * 3.14159265358979323846 / consts[SIL_C_CPR];
}
#endif

/* The C side of a run: the controller's (and estimator's) state, the controller's parameters
 * in sbtwr_real, and the encoder counts last delivered. */
typedef struct {
    SIL_STATE st;
#if SIL_HAS_EST
    SIL_EST_STATE es;
#endif
    sbtwr_real pc[SBTWR_N_PARAMS];
    double counts_last[SIL_N_COUNTS > 0 ? SIL_N_COUNTS : 1];
    double m_ctrl[SIL_N_M]; /* the controller's motor model (the drive vector's second part) */
#if SIL_TRACK
    sil_track_state trk;
    sbtwr_real est_cfg[SIL_EST_N_CONFIG]; /* the estimator's settings, odometry the track's */
#endif
} sil_side;

static int setup(sil_side *c, const double *x0, const double *pc, const double *gains,
                 const double *theta0, const double *xhat0, const double *consts, double dt)
{
    sbtwr_real g[SIL_N_GAINS];
    int status, i;
    memset(c, 0, sizeof *c);
#if SIL_MEASURED
    for (i = 0; i < SIL_N_COUNTS; ++i) /* phi = 0: the counts of -alpha */
        c->counts_last[i] = floor(-x0[SBTWR_X_alpha] / count_size(consts));
#else
    (void)x0;
    (void)i;
#endif
    to_real(c->pc, pc, SBTWR_N_PARAMS);
    to_real(g, gains, SIL_N_GAINS);
    status = (int)SIL_INIT(c->pc, g, &c->st);
#if SIL_N_THETA > 0
    if (status == 0) {
        sbtwr_real th[SIL_N_THETA];
        to_real(th, theta0, SIL_N_THETA);
        status = (int)SIL_SET_THETA(th, &c->st);
    }
#else
    (void)theta0;
#endif
#if SIL_HAS_EST
    if (status == 0) {
        sbtwr_real cfg[SIL_EST_N_CONFIG], xr[SBTWR_N_X];
        to_real(cfg, consts + SIL_C_EST, SIL_EST_N_CONFIG);
        to_real(xr, xhat0, SBTWR_N_X);
        status = (int)SIL_EST_INIT(c->pc, cfg, xr, &c->es);
    }
#if SIL_TRACK
    to_real(c->est_cfg, consts + SIL_C_EST, SIL_EST_N_CONFIG);
    if (status == 0)
        status = sil_track_init(&c->trk, c->pc, c->est_cfg, consts + SIL_C_TRK,
                                xhat0[SBTWR_X_alpha], dt);
#endif
    (void)dt;
#else
    (void)dt;
    (void)xhat0;
    (void)consts;
#endif
    return status;
}

static int set_params(sil_side *c, const double *pc)
{
    int status;
    to_real(c->pc, pc, SBTWR_N_PARAMS);
    status = (int)SIL_SET_PARAMS(c->pc, &c->st);
#if SIL_HAS_EST
    if (status == 0)
        status = (int)SIL_EST_SET_PARAMS(c->pc, &c->es);
#endif
    return status;
}

#if SIL_MEASURED
/* An entry of the measurement vector z (sil_config.h's SIL_Z_TABLE, from the generated layout):
 * its first index and size in z, whether it is a counter, its first column in the run's error
 * row (-1 for a counter), its group's index, its first index among the counts. */
typedef struct {
    int first, size, counter, err, group, count;
} sil_z_entry;

static const sil_z_entry sil_z[] = SIL_Z_TABLE;
static const int sil_group_col[SIL_N_GROUPS] = SIL_GROUP_COLS; /* valid flag's error column */
static const unsigned sil_group_bit[SIL_N_GROUPS] = SIL_GROUP_BITS;
#define SIL_N_ENTRIES ((int)(sizeof sil_z / sizeof sil_z[0]))

/* The samples at t_k and the estimate, generically over z: the ideal readings (sil_sense),
 * the run's errors added to the non-counter entries, the counters truncated to counts and
 * their increments since the last delivered counts; log gets xhat and the readings (z with
 * counts for a counter's increments). Returns the estimator's status (0 for the ideal one).
 * q1: the entry in effect just before t_k, q0 the one before it (their torques' mean over the
 * last period goes to the estimator, with q1's voltages and the controller's motor model
 * drive + SIL_N_M). */
static int sample_and_estimate(sil_side *c, const double s[SIL_N_S], const double q0[SIL_NQ],
                               const double q1[SIL_NQ], int split, int substeps,
                               const double *p, const double *m, double friction,
                               const double *err, const double *consts, double xh[SBTWR_N_X],
                               double *log)
{
    const double count = count_size(consts);
    double reading[SIL_N_Z], z[SIL_N_Z], counts[SIL_N_COUNTS > 0 ? SIL_N_COUNTS : 1];
    double *logged = log + SIL_COL_READINGS;
    unsigned mask = 0u;
    int i, k, status = 0;
    sil_sense(s, q1, p, m, friction, consts + SIL_C_MOUNT, reading);
    for (k = 0; k < SIL_N_GROUPS; ++k)
        mask |= err[sil_group_col[k]] > 0.5 ? sil_group_bit[k] : 0u;
    for (k = 0; k < SIL_N_ENTRIES; ++k) {
        const sil_z_entry *e = &sil_z[k];
        for (i = 0; i < e->size; ++i) {
            const int j = e->first + i;
            if (e->counter) {
                const double cnt = floor(reading[j] / count);
                counts[e->count + i] = cnt;
                z[j] = (cnt - c->counts_last[e->count + i]) * count;
                logged[j] = cnt;
            } else {
                z[j] = logged[j] = reading[j] + err[e->err + i];
            }
        }
    }
#if SIL_HAS_EST
    {
        sbtwr_real ul[SBTWR_N_U], vr[SIL_EST_N_V], mr[SIL_EST_N_M], zr[SIL_N_Z];
        sbtwr_real xo[SBTWR_N_X];
        double u_last[SBTWR_N_U];
        for (i = 0; i < (int)SBTWR_N_U; ++i)
            u_last[i] = ((double)split * q0[i] + (double)(substeps - split) * q1[i]) /
                        (double)substeps;
        to_real(ul, u_last, SBTWR_N_U);
        to_real(zr, z, SIL_N_Z);
        memset(vr, 0, sizeof vr);
        memset(mr, 0, sizeof mr);
#if SIL_MOTORS
        to_real(vr, q1 + SBTWR_N_U, SIL_EST_N_V);
        to_real(mr, c->m_ctrl, SIL_EST_N_M);
#endif
#if SIL_TRACK /* before the estimator, on the estimate at the period's start */
        int track_status = sil_track_period(
            &c->trk, c->pc, z[SIL_Z_GYRO_Z], z + SIL_Z_DPHI, (mask & SIL_BIT_IMU) != 0u,
            (mask & SIL_BIT_ENC) != 0u, (double)SIL_EST_ESTIMATE(&c->es)[SIL_TRACK_EST_ALPHA],
            c->est_cfg);
        if (track_status == 0)
            track_status = (int)SIL_EST_SET_CONFIG(c->est_cfg, &c->es);
#endif
        status = (int)SIL_EST_STEP(&c->es, ul, vr, mr, zr, mask, xo);
        if (status == (int)SBTWR_REINIT) /* the estimator re-initialised itself: valid */
            status = 0;
#if SIL_TRACK
        status = status != 0 ? status : track_status;
#endif
        for (i = 0; i < (int)SBTWR_N_X; ++i)
            xh[i] = (double)xo[i];
    }
#else
    (void)q0;
    (void)split;
    (void)substeps;
    memcpy(xh, s, sizeof(double) * SBTWR_N_X);
#endif
    for (k = 0; k < SIL_N_ENTRIES; ++k) /* a delivered counter's counts become the last */
        if (sil_z[k].counter && (mask & sil_group_bit[sil_z[k].group]) != 0u)
            for (i = 0; i < sil_z[k].size; ++i)
                c->counts_last[sil_z[k].count + i] = counts[sil_z[k].count + i];
    memcpy(log + SIL_COL_XHAT, xh, sizeof(double) * SBTWR_N_X);
    return status;
}
#endif

/* The queue entry of this period from the controller's torque u: the torque clipped to
 * +-torque_limit, or (SIL_MOTORS) [expected torque; voltages] of the output stage (measuring
 * the wheel rates at x with parameters p) with the motor series' voltages, duties and
 * saturation flag in log. Returns the output stage's
 * status (0 without motors). */
static int output(sil_side *c, const sbtwr_real ur[SBTWR_N_U], const double u[SBTWR_N_U],
                  const double x[SBTWR_N_X], const double *p, const double *drive,
                  double torque_limit, double q[SIL_NQ], double *log)
{
    int i, status = 0;
#if SIL_MOTORS
    sbtwr_real mc[SIL_N_M], dr[SIL_N_DRIVE], wr[SIL_N_W], Vr[SIL_N_V], dutyr[SIL_N_V];
    sbtwr_real iexp[SBTWR_N_U], texp[SBTWR_N_U];
    double *mo = log + SIL_COL_MOTOR, w[SIL_N_W];
    int sat = 0;
    (void)torque_limit;
    sil_wheel_rates(x, p, w);
    to_real(mc, drive + SIL_N_M, SIL_N_M);
    to_real(dr, drive + 2 * SIL_N_M, SIL_N_DRIVE);
    to_real(wr, w, SIL_N_W);
    status = (int)sbtwr_output_stage(ur, wr, c->pc, mc, dr, Vr, dutyr, iexp, texp);
    for (i = 0; i < (int)SBTWR_N_U; ++i) {
        q[i] = (double)texp[i];
        sat = sat || fabs((double)texp[i] - u[i]) > 1e-9 * (1 + fabs(u[i])) * (
            sizeof(sbtwr_real) == 4 ? 1e3 : 1.0);
    }
    for (i = 0; i < SIL_N_V; ++i) {
        q[SBTWR_N_U + i] = mo[SIL_MOTOR_V + i] = (double)Vr[i];
        mo[SIL_MOTOR_DUTY + i] = (double)dutyr[i];
    }
    mo[SIL_MOTOR_SATURATED] = sat ? 1.0 : 0.0;
#else
    (void)c;
    (void)ur;
    (void)x;
    (void)p;
    (void)drive;
    (void)log;
    for (i = 0; i < (int)SBTWR_N_U; ++i)
        q[i] = fmin(torque_limit, fmax(-torque_limit, u[i]));
#endif
    return status;
}

#if SIL_MOTORS
/* The motor series' currents and motor torques at the period's end (s after the step). */
static void motor_end(const double s[SIL_N_S], const double q[SIL_NQ], const double *p,
                      const double *m, double *log)
{
    double *mo = log + SIL_COL_MOTOR, cur[SIL_N_I], wn[SIL_N_W];
    /* the wheel-side gear factor |N| (derive/model/actuators.py, N_e: signs at the wheel) */
    const double ratio = fabs(p[SBTWR_PARAM_gear_ratio]);
    int i;
    sil_currents(s, q + SBTWR_N_U, p, m, cur);
    sil_wheel_rates(s, p, wn);
    for (i = 0; i < SIL_N_I; ++i) {
        mo[SIL_MOTOR_I + i] = cur[i];
        mo[SIL_MOTOR_TAU + i] = ratio * m[SIL_M_KT] * cur[i] -
                                  (m[SIL_M_CV] * wn[i] + m[SIL_M_CC] * tanh(wn[i] /
                                                                           m[SIL_M_WS]));
    }
}
#endif

static void write_slow(sil_side *c, double *row)
{
    int i;
#if SIL_HAS_EST
    const sbtwr_real *e = SIL_EST_ESTIMATE(&c->es);
    for (i = 0; i < SIL_EST_N; ++i)
        row[i] = (double)e[i];
#endif
#if SIL_N_THETA > 0
    for (i = 0; i < SIL_N_THETA; ++i)
        row[SIL_EST_N + i] = (double)SIL_THETA(&c->st)[i];
#endif
#if SIL_TRACK
    sil_track_log(&c->trk, row + SIL_EST_N + SIL_N_THETA);
#endif
    (void)c;
    (void)row;
    (void)i;
}

/* The C controller at the estimate xh: ur (sbtwr_real) and u (double) its torques, its
 * diagnostics into log; returns its status. */
static int control(sil_side *c, const double xh[SBTWR_N_X], const double *ref,
                   sbtwr_real ur[SBTWR_N_U], double u[SBTWR_N_U], double *log)
{
    sbtwr_real xr[SBTWR_N_X], rr[SBTWR_N_REF], dr[SIL_N_DIAG > 0 ? SIL_N_DIAG : 1];
    int i, status;
    to_real(xr, xh, SBTWR_N_X);
    to_real(rr, ref, SBTWR_N_REF);
    for (i = 0; i < SIL_N_DIAG; ++i)
        dr[i] = (sbtwr_real)0;
    status = (int)SIL_STEP(&c->st, xr, rr, ur SIL_DIAG_ARG(dr));
    for (i = 0; i < (int)SBTWR_N_U; ++i)
        u[i] = (double)ur[i];
    for (i = 0; i < SIL_N_DIAG; ++i)
        log[SIL_COL_DIAG + i] = (double)dr[i];
    return status;
}

/* Whether the plant state after the step, the torque and (measured) the estimate are finite
 * (runtime/sim/step.py's status). */
static int all_finite(const double sn[SIL_N_S], const double u[SBTWR_N_U],
                      const double xh[SBTWR_N_X])
{
    int i, finite = 1;
    /* A NaN fails every comparison, so "|v| < 1e300" is false for NaN and for inf. */
    for (i = 0; i < (int)SIL_N_S; ++i)
        finite = finite && fabs(sn[i]) < 1e300;
    for (i = 0; i < (int)SBTWR_N_U; ++i)
        finite = finite && fabs(u[i]) < 1e300;
    for (i = 0; SIL_MEASURED && i < (int)SBTWR_N_X; ++i)
        finite = finite && fabs(xh[i]) < 1e300;
    return finite;
}

/* The torque dither stage (sbtwr_dither.h) on the controller's output: ur, and u from it. */
static void dithered(const sbtwr_dither *d, int k, sbtwr_real ur[SBTWR_N_U],
                     double u[SBTWR_N_U])
{
    int i;
    sbtwr_dither_add(d, (uint32_t)k, ur);
    for (i = 0; i < (int)SBTWR_N_U; ++i)
        u[i] = (double)ur[i];
}

int sil_run(const double *x0, const double *xhat0, const double *theta0, const double *ref,
            const double *pp, int pp_stride, const double *pc, int pc_stride,
            const double *gains, const double *drive, const double *sens, const double *consts,
            int n, int slow_every, double dt, int substeps, int delay_steps,
            double torque_limit, double fall_angle, double friction, double *LOG, double *SLOW,
            const sbtwr_dither *dither)
{
    sil_side c;
    sbtwr_real ur[SBTWR_N_U];
    double s[SIL_N_S], sn[SIL_N_S], xh[SBTWR_N_X], u[SBTWR_N_U], q[SIL_NQ];
    double queue[SIL_QMAX][SIL_NQ];
    const double *m = drive; /* the plant's motor vector heads the drive vector */
    const int d = delay_steps / substeps, L = d + 2;
    const int r = SIL_MEASURED ? delay_steps % substeps : 0;
    int k, i, status, done = 0;

    if (L > SIL_QMAX)
        return -(100 + (int)SBTWR_ERR_PARAM); /* the delay is longer than the queue */
    status = setup(&c, x0, pc, gains, theta0, xhat0, consts, dt);
    if (status != 0)
        return -(100 + status);
#if SIL_MOTORS
    memcpy(c.m_ctrl, drive + SIL_N_M, sizeof c.m_ctrl);
#endif
    memset(s, 0, sizeof s);
    memcpy(s, x0, sizeof(double) * SBTWR_N_X);
    memset(queue, 0, sizeof queue);
    for (k = 0; k < n; ++k) {
        double *log = LOG + (size_t)k * (size_t)SIL_N_LOG;
        const double *p = pp + (size_t)k * (size_t)pp_stride;
        const double *before = q, *after = q;
        int finite, ok, est_status = 0, stage;
        if (pc_stride != 0 && k > 0) {
            status = set_params(&c, pc + (size_t)k * (size_t)pc_stride);
            if (status != 0)
                return -(100 + status);
        }
#if SIL_MEASURED
        est_status = sample_and_estimate(&c, s, queue[0], queue[1], r, substeps, p, m, friction,
                                         sens + (size_t)k * (size_t)SIL_N_SENS, consts, xh,
                                         log);
        before = queue[1];
        after = L > 2 ? queue[2] : q;
#else
        (void)sens;
        memcpy(xh, s, sizeof xh);
#endif
        status = control(&c, xh, ref + (size_t)k * SBTWR_N_REF, ur, u, log);
        dithered(dither, k, ur, u); /* the dither stage's hook */
        /* the output stage measures the plant's wheel rates, or in a measured loop those of
         * the estimate with the controller's parameters */
        stage = SIL_MEASURED ? output(&c, ur, u, xh, pc + (size_t)k * (size_t)pc_stride, drive,
                                      torque_limit, q, log)
                             : output(&c, ur, u, s, p, drive, torque_limit, q, log);
        memcpy(sn, s, sizeof s);
        sil_plant_advance(sn, before, after, r, p, m, dt, substeps, friction);
        finite = all_finite(sn, u, xh) && status == 0 && est_status == 0 && stage == 0;
        ok = finite && fabs(sn[SBTWR_X_alpha]) < fall_angle;
        for (i = 0; i < (int)SBTWR_N_U; ++i) /* the command, or the torque applied */
            log[SIL_COL_U + i] = SIL_MOTORS ? u[i] : !SIL_MEASURED ? q[i] :
                ((double)r * before[i] + (double)(substeps - r) * after[i]) / (double)substeps;
#if SIL_MOTORS
        motor_end(sn, after, p, m, log);
#endif
        if (ok) {
            memcpy(s, sn, sizeof s);
            for (i = 0; SIL_MEASURED && i + 1 < L; ++i)
                memcpy(queue[i], queue[i + 1], sizeof queue[i]);
            if (SIL_MEASURED)
                memcpy(queue[L - 1], q, sizeof q);
        }
        memcpy(log, s, sizeof(double) * SBTWR_N_X);
        log[SBTWR_N_X] = ok ? 1.0 : 0.0;
        log[SIL_N_LOG - 1] = ok ? 1.0 : (finite ? -1.0 : -2.0);
        if (SIL_N_SLOW > 0 && (k + 1) % slow_every == 0)
            write_slow(&c, SLOW + (size_t)((k + 1) / slow_every - 1) * (size_t)SIL_N_SLOW);
        done = k + 1;
        if (!ok)
            break;
    }
    return done;
}

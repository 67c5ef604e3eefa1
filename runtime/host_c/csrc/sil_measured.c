/* Software-in-the-loop measured closed loop: the generated C estimator and C controller (in
 * sbtwr_real, as firmware builds them) on the generated C plant and sensor models (double,
 * sil_plant.c), with runtime/simulate.py's measured semantics (build_step): at t_k the sensors
 * read the true state under the torque in effect just before t_k, the run's errors (sens row k)
 * are added, the encoders truncate to counts; the estimator fuses the samples with the mean
 * torque of the last period; the controller acts on its estimate; its torque, clipped, is
 * applied `delay_steps` plant steps later. sil_config.h names the controller and estimator.
 *
 * Row k of LOG: [x_{k+1}, alive, u_applied, diag, xhat, gyro, accel, counts, code] (sizes
 * from sbtwr_controller.h and sil_config.h); SLOW every slow_every steps: [est, theta].
 * Returns the steps taken, or -(100 + status) if an init refused its input. */
#include <math.h>
#include <string.h>

#include "sbtwr_controller.h"
#include "sbtwr_estimator.h"
#include "sil_config.h"
#include "sil_plant.h"

#define QMAX 64 /* torques kept for the delay: d + 2 <= QMAX */

static void to_real(sbtwr_real *dst, const double *src, unsigned n)
{
    unsigned i;
    for (i = 0; i < n; ++i)
        dst[i] = (sbtwr_real)src[i];
}

int sil_run_measured(const double *x0, const double *xhat0, const double *theta0,
                     const double *ref, const double *pp, int pp_stride, const double *pc,
                     int pc_stride, const double *gains, const double *sens,
                     const double *consts, int n, int slow_every, double dt, int substeps,
                     int delay_steps, double torque_limit, double fall_angle,
                     double friction, double *LOG, double *SLOW)
{
    SIL_STATE st;
    sbtwr_real buf[SBTWR_N_PARAMS], xr[SBTWR_N_X], rr[SBTWR_N_REF], ur[SBTWR_N_U];
    sbtwr_real dr[SIL_N_DIAG > 0 ? SIL_N_DIAG : 1];
    double x[SBTWR_N_X], xn[SBTWR_N_X], phi[SIL_N_WHEEL], phin[SIL_N_WHEEL];
    double u[SBTWR_N_U], ua[SBTWR_N_U], queue[QMAX][SBTWR_N_U];
    double gyro[SIL_N_GYRO], accel[SIL_N_ACCEL], wheel[SIL_N_WHEEL];
    double counts[SIL_N_WHEEL], counts_last[SIL_N_WHEEL], xh[SBTWR_N_X];
    const double *mount = consts;
    const double count = 2.0 * 3.14159265358979323846 / consts[SIL_N_MOUNT];
    const int d = delay_steps / substeps, r = delay_steps % substeps, L = d + 2;
    /* the columns of runtime/simulate.py's Layout (measured) */
    const int c_u = (int)SBTWR_N_X + 1, c_diag = c_u + (int)SBTWR_N_U;
    const int c_xhat = c_diag + SIL_N_DIAG, c_gyro = c_xhat + (int)SBTWR_N_X;
    const int c_accel = c_gyro + SIL_N_GYRO, c_counts = c_accel + SIL_N_ACCEL;
    const int nlog = c_counts + SIL_N_WHEEL + 1;
    const int n_sens = SIL_N_GYRO + SIL_N_ACCEL + 2;
    int k, i, status, done = 0;
#if SIL_EST_IDEAL == 0
    SIL_EST_STATE es;
    sbtwr_real cfg[SIL_EST_N_CONFIG], xo[SBTWR_N_X], ul[SBTWR_N_U], gr[SIL_N_GYRO];
    sbtwr_real ar[SIL_N_ACCEL], dpr[SIL_N_WHEEL];
#else
    (void)xhat0;
#endif

    if (L > QMAX)
        return -(100 + 2);
    to_real(buf, pc, SBTWR_N_PARAMS);
    {
        sbtwr_real g[SIL_N_GAINS];
        to_real(g, gains, SIL_N_GAINS);
        status = (int)SIL_INIT(buf, g, &st);
    }
    if (status != 0)
        return -(100 + status);
#if SIL_N_THETA > 0
    {
        sbtwr_real th[SIL_N_THETA];
        to_real(th, theta0, SIL_N_THETA);
        status = (int)SIL_SET_THETA(th, &st);
        if (status != 0)
            return -(100 + status);
    }
#else
    (void)theta0;
#endif
#if SIL_EST_IDEAL == 0
    to_real(cfg, consts + SIL_N_MOUNT + 1, SIL_EST_N_CONFIG);
    to_real(xr, xhat0, SBTWR_N_X);
    status = (int)SIL_EST_INIT(buf, cfg, xr, &es);
    if (status != 0)
        return -(100 + status);
#endif
    memcpy(x, x0, sizeof x);
    for (i = 0; i < SIL_N_WHEEL; ++i) {
        phi[i] = 0.0;
        counts_last[i] = floor((phi[i] - x[SBTWR_X_alpha]) / count);
    }
    memset(queue, 0, sizeof queue);
    for (k = 0; k < n; ++k) {
        double *log = LOG + (size_t)k * (size_t)nlog;
        const double *err = sens + (size_t)k * (size_t)n_sens;
        const int imu = err[SIL_N_GYRO + SIL_N_ACCEL] > 0.5;
        const int enc = err[SIL_N_GYRO + SIL_N_ACCEL + 1] > 0.5;
        double u_last[SBTWR_N_U], u_after[SBTWR_N_U];
        int finite = 1, ok, code;
        if (pc_stride != 0 && k > 0) {
            to_real(buf, pc + (size_t)k * (size_t)pc_stride, SBTWR_N_PARAMS);
            status = (int)SIL_SET_PARAMS(buf, &st);
            if (status != 0)
                return -(100 + status);
#if SIL_EST_IDEAL == 0
            status = (int)SIL_EST_SET_PARAMS(buf, &es);
            if (status != 0)
                return -(100 + status);
#endif
        }
        /* the samples at t_k: torque in effect just before t_k is u_{k-d-1} = queue[1] */
        sil_sense(x, queue[1], pp + (size_t)k * (size_t)pp_stride, friction, mount, phi,
                  gyro, accel, wheel);
        for (i = 0; i < SIL_N_GYRO; ++i)
            gyro[i] += err[i];
        for (i = 0; i < SIL_N_ACCEL; ++i)
            accel[i] += err[SIL_N_GYRO + i];
        for (i = 0; i < SIL_N_WHEEL; ++i)
            counts[i] = floor(wheel[i] / count);
        for (i = 0; i < (int)SBTWR_N_U; ++i)
            u_last[i] = ((double)r * queue[0][i] + (double)(substeps - r) * queue[1][i]) /
                        (double)substeps;
#if SIL_EST_IDEAL == 0
        to_real(ul, u_last, SBTWR_N_U);
        to_real(gr, gyro, SIL_N_GYRO);
        to_real(ar, accel, SIL_N_ACCEL);
        {
            double dp[SIL_N_WHEEL];
            for (i = 0; i < SIL_N_WHEEL; ++i)
                dp[i] = (counts[i] - counts_last[i]) * count;
            to_real(dpr, dp, SIL_N_WHEEL);
        }
        status = (int)SIL_EST_STEP(&es, ul, gr, ar, dpr,
                                   (imu ? SBTWR_SAMPLE_IMU : 0u) |
                                       (enc ? SBTWR_SAMPLE_ENCODERS : 0u),
                                   xo);
        for (i = 0; i < (int)SBTWR_N_X; ++i)
            xh[i] = (double)xo[i];
        /* SBTWR_REINIT: the estimator re-initialised itself; its output is valid */
        finite = finite && (status == SBTWR_OK || status == SBTWR_REINIT);
#else
        (void)imu;
        memcpy(xh, x, sizeof x);
#endif
        if (enc)
            memcpy(counts_last, counts, sizeof counts);
        to_real(xr, xh, SBTWR_N_X);
        to_real(rr, ref + (size_t)k * SBTWR_N_REF, SBTWR_N_REF);
        for (i = 0; i < SIL_N_DIAG; ++i)
            dr[i] = (sbtwr_real)0;
        status = (int)SIL_STEP(&st, xr, rr, ur SIL_DIAG_ARG(dr));
        for (i = 0; i < (int)SBTWR_N_U; ++i) {
            u[i] = (double)ur[i];
            ua[i] = fmin(torque_limit, fmax(-torque_limit, u[i]));
        }
        /* ext = [queue[0..L-1], ua]: u_{k-d-1} = ext[1] before the delay, u_{k-d} = ext[2] */
        memcpy(u_after, L > 2 ? queue[2] : ua, sizeof u_after);
        memcpy(xn, x, sizeof x);
        memcpy(phin, phi, sizeof phi);
        sil_plant_advance_wheels(xn, phin, queue[1], u_after, r,
                                 pp + (size_t)k * (size_t)pp_stride, dt, substeps, friction);
        for (i = 0; i < (int)SBTWR_N_X; ++i)
            finite = finite && fabs(xn[i]) < 1e300 && fabs(xh[i]) < 1e300;
        for (i = 0; i < (int)SBTWR_N_U; ++i)
            finite = finite && fabs(u[i]) < 1e300;
        finite = finite && status == 0;
        ok = finite && fabs(xn[SBTWR_X_alpha]) < fall_angle;
        code = ok ? 1 : (finite ? -1 : -2);
        for (i = 0; i < (int)SBTWR_N_U; ++i)
            log[c_u + i] = ((double)r * queue[1][i] + (double)(substeps - r) * u_after[i]) /
                           (double)substeps;
        if (ok) {
            memcpy(x, xn, sizeof x);
            memcpy(phi, phin, sizeof phi);
            for (i = 0; i + 1 < L; ++i)
                memcpy(queue[i], queue[i + 1], sizeof queue[i]);
            memcpy(queue[L - 1], ua, sizeof ua);
        }
        memcpy(log, x, sizeof x);
        log[SBTWR_N_X] = ok ? 1.0 : 0.0;
        for (i = 0; i < SIL_N_DIAG; ++i)
            log[c_diag + i] = (double)dr[i];
        memcpy(log + c_xhat, xh, sizeof xh);
        memcpy(log + c_gyro, gyro, sizeof gyro);
        memcpy(log + c_accel, accel, sizeof accel);
        memcpy(log + c_counts, counts, sizeof counts);
        log[nlog - 1] = (double)code;
        if ((k + 1) % slow_every == 0) {
            double *row = SLOW + (size_t)((k + 1) / slow_every - 1) *
                                     (size_t)(SIL_EST_N + SIL_N_THETA);
#if SIL_EST_IDEAL == 0
            const sbtwr_real *e = SIL_EST_ESTIMATE(&es);
            for (i = 0; i < SIL_EST_N; ++i)
                row[i] = (double)e[i];
#endif
#if SIL_N_THETA > 0
            for (i = 0; i < SIL_N_THETA; ++i)
                row[SIL_EST_N + i] = (double)SIL_THETA(&st)[i];
#endif
            (void)row;
        }
        done = k + 1;
        if (!ok)
            break;
    }
    return done;
}

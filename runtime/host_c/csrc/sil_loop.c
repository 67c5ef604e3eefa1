/* Software-in-the-loop closed loop: the generated C controller (sbtwr_controller.c, in
 * sbtwr_real) on the generated C plant (sil_plant.c, double), with runtime/simulate.py's
 * semantics: the controller is sampled every dt and its torques held (ZOH), clipped to
 * +-torque_limit, the plant integrated by RK4 substeps; the run stops after the first step
 * that falls (|alpha| >= fall_angle: code -1) or whose state or torque is not finite, or whose
 * controller step fails (code -2). sil_config.h (written by runtime/sil.py) names the
 * controller's functions and sizes.
 *
 * Row k of X gets [x_{k+1}; alive] (SBTWR_N_X + 1 values), row k of LOG [u_applied(SBTWR_N_U);
 * diag; code] (sizes from the generated sbtwr_controller.h), TH the
 * controller's theta after steps theta_every, 2 theta_every, ... Returns the number of steps
 * taken, or -(100 + status) if init / set_params / set_theta refused its input. */
#include <math.h>
#include <string.h>

#include "sbtwr_controller.h"
#include "sil_config.h"
#include "sil_plant.h"

static void to_real(sbtwr_real *dst, const double *src, unsigned n)
{
    unsigned i;
    for (i = 0; i < n; ++i)
        dst[i] = (sbtwr_real)src[i];
}

int sil_run(const double *x0, const double *theta0, const double *ref, const double *pp,
            int pp_stride, const double *pc, int pc_stride, const double *gains, int n,
            int theta_every, double dt, int substeps, double torque_limit, double fall_angle,
            double friction, double *X, double *LOG, double *TH)
{
    SIL_STATE st;
    sbtwr_real buf[SBTWR_N_PARAMS];
    sbtwr_real xr[SBTWR_N_X], rr[SBTWR_N_REF], ur[SBTWR_N_U];
    sbtwr_real dr[SIL_N_DIAG > 0 ? SIL_N_DIAG : 1];
    double x[SBTWR_N_X], xn[SBTWR_N_X], u[SBTWR_N_U], ua[SBTWR_N_U];
    const size_t nx1 = (size_t)SBTWR_N_X + 1u;
    const int nlog = (int)SBTWR_N_U + SIL_N_DIAG + 1;
    int k, i, status, done = 0;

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
    memcpy(x, x0, sizeof x);
    for (k = 0; k < n; ++k) {
        double *log = LOG + (size_t)k * (size_t)nlog;
        int finite = 1, ok, code;
        if (pc_stride != 0 && k > 0) {
            to_real(buf, pc + (size_t)k * (size_t)pc_stride, SBTWR_N_PARAMS);
            status = (int)SIL_SET_PARAMS(buf, &st);
            if (status != 0)
                return -(100 + status);
        }
        to_real(xr, x, SBTWR_N_X);
        to_real(rr, ref + (size_t)k * SBTWR_N_REF, SBTWR_N_REF);
        for (i = 0; i < SIL_N_DIAG; ++i)
            dr[i] = (sbtwr_real)0;
        status = (int)SIL_STEP(&st, xr, rr, ur SIL_DIAG_ARG(dr));
        for (i = 0; i < (int)SBTWR_N_U; ++i) {
            u[i] = (double)ur[i];
            ua[i] = fmin(torque_limit, fmax(-torque_limit, u[i]));
        }
        memcpy(xn, x, sizeof x);
        sil_plant_advance(xn, ua, pp + (size_t)k * (size_t)pp_stride, dt, substeps, friction);
        /* A NaN fails every comparison, so "|v| < 1e300" is false for NaN and for inf. */
        for (i = 0; i < (int)SBTWR_N_X; ++i)
            finite = finite && fabs(xn[i]) < 1e300;
        for (i = 0; i < (int)SBTWR_N_U; ++i)
            finite = finite && fabs(u[i]) < 1e300;
        finite = finite && status == 0;
        ok = finite && fabs(xn[SBTWR_X_alpha]) < fall_angle;
        code = ok ? 1 : (finite ? -1 : -2);
        if (ok)
            memcpy(x, xn, sizeof x);
        memcpy(X + (size_t)k * nx1, x, sizeof x);
        X[(size_t)k * nx1 + SBTWR_N_X] = ok ? 1.0 : 0.0;
        for (i = 0; i < (int)SBTWR_N_U; ++i)
            log[i] = ua[i];
        for (i = 0; i < SIL_N_DIAG; ++i)
            log[(int)SBTWR_N_U + i] = (double)dr[i];
        log[nlog - 1] = (double)code;
#if SIL_N_THETA > 0
        if ((k + 1) % theta_every == 0)
            for (i = 0; i < SIL_N_THETA; ++i)
                TH[(size_t)((k + 1) / theta_every - 1) * (size_t)SIL_N_THETA + (size_t)i] =
                    (double)SIL_THETA(&st)[i];
#else
        (void)TH;
        (void)theta_every;
#endif
        done = k + 1;
        if (!ok)
            break;
    }
    return done;
}

/* Software-in-the-loop voltage loop (runtime/sil_motors.py): the generated C controller and
 * output stage (sbtwr_controller.c, sbtwr_drive.c, in sbtwr_real, as firmware builds them) on
 * the generated C plant with motors (sil_motor_plant.c, double), with runtime/simulate.py's
 * voltage-period semantics: the controller sampled every dt, its torques turned into motor
 * voltages by the output stage from the measured wheel rates (the plant's, exact), the
 * voltages held over the period, the plant integrated by RK4 substeps. The run stops after the
 * first step that falls (code -1) or whose state, torque, output-stage or controller status is
 * not finite / OK (code -2). sil_config.h and sil_motor_config.h (runtime/sil_motors.py) name
 * the controller's functions and the sizes.
 *
 * Row k of X gets [x_{k+1}; alive], row k of LOG [u (SBTWR_N_U, commanded); diag; V(2);
 * duty(2); i(2); tau_motor(2); saturated; code], TH the controller's theta every theta_every
 * steps. drive = [supply, friction_compensation]. Returns the number of steps taken, or
 * -(100 + status) if init / set_params / set_theta refused its input. */
#include <math.h>
#include <string.h>

#include "sbtwr_controller.h"
#include "sbtwr_drive.h"
#include "sil_config.h"
#include "sil_motor_plant.h"

static void to_real(sbtwr_real *dst, const double *src, unsigned n)
{
    unsigned i;
    for (i = 0; i < n; ++i)
        dst[i] = (sbtwr_real)src[i];
}

int sil_motor_run(const double *x0, const double *theta0, const double *ref, const double *pp,
                  int pp_stride, const double *pc, int pc_stride, const double *gains,
                  const double *m_plant, const double *m_ctrl, const double *drive, int n,
                  int theta_every, double dt, int substeps, int inductive, double fall_angle,
                  double *X, double *LOG, double *TH)
{
    SIL_STATE st;
    sbtwr_real buf[SBTWR_N_PARAMS], mc[SIL_N_M], dr[2];
    sbtwr_real xr[SBTWR_N_X], rr[SBTWR_N_REF], ur[SBTWR_N_U], wr[2];
    sbtwr_real Vr[2], dutyr[2], iexp[2], texp[2];
    sbtwr_real dg[SIL_N_DIAG > 0 ? SIL_N_DIAG : 1];
    double s[SBTWR_N_X + 2], sn[SBTWR_N_X + 2], u[SBTWR_N_U], V[2], w[2], wn[2], cur[2];
    const size_t nx1 = (size_t)SBTWR_N_X + 1u;
    const int nlog = (int)SBTWR_N_U + SIL_N_DIAG + 9 + 1;
    const int ns = inductive ? (int)SBTWR_N_X + 2 : (int)SBTWR_N_X;
    int k, i, status, done = 0;

    to_real(buf, pc, SBTWR_N_PARAMS);
    to_real(mc, m_ctrl, SIL_N_M);
    to_real(dr, drive, 2);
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
    memset(s, 0, sizeof s);
    memcpy(s, x0, sizeof(double) * SBTWR_N_X);
    for (k = 0; k < n; ++k) {
        double *log = LOG + (size_t)k * (size_t)nlog;
        const double *p = pp + (size_t)k * (size_t)pp_stride;
        int finite = 1, ok, code, sat = 0, stage;
        if (pc_stride != 0 && k > 0) {
            to_real(buf, pc + (size_t)k * (size_t)pc_stride, SBTWR_N_PARAMS);
            status = (int)SIL_SET_PARAMS(buf, &st);
            if (status != 0)
                return -(100 + status);
        }
        to_real(xr, s, SBTWR_N_X);
        to_real(rr, ref + (size_t)k * SBTWR_N_REF, SBTWR_N_REF);
        for (i = 0; i < SIL_N_DIAG; ++i)
            dg[i] = (sbtwr_real)0;
        status = (int)SIL_STEP(&st, xr, rr, ur SIL_DIAG_ARG(dg));
        sil_motor_wheel_rates(s, p, w);
        to_real(wr, w, 2);
        stage = (int)sbtwr_output_stage(ur, wr, buf, mc, dr, Vr, dutyr, iexp, texp);
        for (i = 0; i < 2; ++i) {
            u[i] = (double)ur[i];
            V[i] = (double)Vr[i];
            sat = sat || fabs((double)texp[i] - u[i]) > 1e-9 * (1 + fabs(u[i])) * (
                sizeof(sbtwr_real) == 4 ? 1e3 : 1.0);
        }
        memcpy(sn, s, sizeof s);
        sil_motor_advance(sn, inductive, V, p, m_plant, dt, substeps, cur);
        sil_motor_wheel_rates(sn, p, wn);
        /* A NaN fails every comparison, so "|v| < 1e300" is false for NaN and for inf. */
        for (i = 0; i < ns; ++i)
            finite = finite && fabs(sn[i]) < 1e300;
        for (i = 0; i < (int)SBTWR_N_U; ++i)
            finite = finite && fabs(u[i]) < 1e300;
        finite = finite && status == 0 && stage == 0;
        ok = finite && fabs(sn[SBTWR_X_alpha]) < fall_angle;
        code = ok ? 1 : (finite ? -1 : -2);
        if (ok)
            memcpy(s, sn, sizeof s);
        memcpy(X + (size_t)k * nx1, s, sizeof(double) * SBTWR_N_X);
        X[(size_t)k * nx1 + SBTWR_N_X] = ok ? 1.0 : 0.0;
        for (i = 0; i < (int)SBTWR_N_U; ++i)
            log[i] = u[i];
        for (i = 0; i < SIL_N_DIAG; ++i)
            log[(int)SBTWR_N_U + i] = (double)dg[i];
        {
            double *mo = log + (int)SBTWR_N_U + SIL_N_DIAG;
            const double ratio = p[SBTWR_PARAM_gear_ratio];
            for (i = 0; i < 2; ++i) {
                mo[i] = V[i];
                mo[2 + i] = (double)dutyr[i];
                mo[4 + i] = cur[i];
                mo[6 + i] = ratio * m_plant[SIL_M_KT] * cur[i] -
                            (m_plant[SIL_M_CV] * wn[i] + m_plant[SIL_M_CC] * tanh(wn[i] /
                                                                               m_plant[SIL_M_WS]));
            }
            mo[8] = sat ? 1.0 : 0.0;
        }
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

/* RK4 on the generated C plant with motors (sbtwr_motors.c, included here and compiled in
 * double). Same formulas, in the same order, as runtime/simulate.py's voltage period. */
#ifndef SBTWR_DOUBLE
#define SBTWR_DOUBLE 1
#endif
#include "sbtwr_motors.c.inc"
#include "sil_motor_plant.h"

#define SIL_NS (SBTWR_N_X + 2)

static void f(const double s[SIL_NS], int inductive, const double V[2],
              const double p[SBTWR_N_PARAMS], const double m[SIL_N_M], double out[SIL_NS])
{
    if (inductive) {
        sbtwr_motors_dynamics_motors(s, V, p, m, out);
    } else {
        double cur[2];
        sbtwr_motors_dynamics_motors_l0(s, V, p, m, out, cur);
    }
}

void sil_motor_advance(double s[SIL_NS], int inductive, const double V[2],
                       const double p[SBTWR_N_PARAMS], const double m[SIL_N_M], double dt,
                       int substeps, double cur[2])
{
    const double h = dt / (double)substeps;
    const int n = inductive ? SIL_NS : (int)SBTWR_N_X;
    double k1[SIL_NS], k2[SIL_NS], k3[SIL_NS], k4[SIL_NS], xs[SIL_NS];
    int q, i;
    for (q = 0; q < substeps; ++q) {
        f(s, inductive, V, p, m, k1);
        for (i = 0; i < n; ++i)
            xs[i] = s[i] + h / 2 * k1[i];
        f(xs, inductive, V, p, m, k2);
        for (i = 0; i < n; ++i)
            xs[i] = s[i] + h / 2 * k2[i];
        f(xs, inductive, V, p, m, k3);
        for (i = 0; i < n; ++i)
            xs[i] = s[i] + h * k3[i];
        f(xs, inductive, V, p, m, k4);
        for (i = 0; i < n; ++i)
            s[i] = s[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
    if (inductive) {
        cur[0] = s[SBTWR_N_X];
        cur[1] = s[SBTWR_N_X + 1];
    } else {
        double xd[SBTWR_N_X];
        sbtwr_motors_dynamics_motors_l0(s, V, p, m, xd, cur);
    }
}

void sil_motor_wheel_rates(const double x[SBTWR_N_X], const double p[SBTWR_N_PARAMS],
                           double w[2])
{
    sbtwr_motors_wheel_rates(x, p, w);
}

/* RK4 on the generated C model (sbtwr_model.c, included here and compiled in double).
 * Same formulas, in the same order, as runtime/simulate.py's _rk4 and _friction_torque. */
#ifndef SBTWR_DOUBLE
#define SBTWR_DOUBLE 1
#endif
#include "sbtwr_model.c.inc"
#include "sil_plant.h"

static void axpy(double out[7], const double x[7], double a, const double k[7])
{
    int i;
    for (i = 0; i < 7; ++i)
        out[i] = x[i] + a * k[i];
}

void sil_plant_advance(double x[7], const double u[2], const double p[11], double dt,
                       int substeps, double friction)
{
    const double h = dt / (double)substeps;
    double k1[7], k2[7], k3[7], k4[7], xs[7], tau[2];
    int s, i;
    for (s = 0; s < substeps; ++s) {
        if (friction != 0.0) {
            const double R = p[3], b = p[9];
            const double om_a = x[4], v = x[5], om = x[6];
            tau[0] = u[0] + -friction * ((v + b * om) / R - om_a);
            tau[1] = u[1] + -friction * ((v - b * om) / R - om_a);
        } else {
            tau[0] = u[0];
            tau[1] = u[1];
        }
        sbtwr_model_dynamics(x, tau, p, k1);
        axpy(xs, x, h / 2, k1);
        sbtwr_model_dynamics(xs, tau, p, k2);
        axpy(xs, x, h / 2, k2);
        sbtwr_model_dynamics(xs, tau, p, k3);
        axpy(xs, x, h, k3);
        sbtwr_model_dynamics(xs, tau, p, k4);
        for (i = 0; i < 7; ++i)
            x[i] = x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
}

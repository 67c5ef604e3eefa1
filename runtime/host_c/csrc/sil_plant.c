/* RK4 on the generated C model (sbtwr_model.c, included here and compiled in double).
 * Same formulas, in the same order, as runtime/simulate.py's _rk4 and _friction_torque. */
#ifndef SBTWR_DOUBLE
#define SBTWR_DOUBLE 1
#endif
#include "sbtwr_model.c.inc"
#include "sbtwr_sensors.c.inc"
#include "sil_plant.h"

#include <string.h>

static void axpy(double out[SBTWR_N_X], const double x[SBTWR_N_X], double a,
                 const double k[SBTWR_N_X])
{
    unsigned i;
    for (i = 0; i < SBTWR_N_X; ++i)
        out[i] = x[i] + a * k[i];
}

void sil_plant_advance(double x[SBTWR_N_X], const double u[SBTWR_N_U],
                       const double p[SBTWR_N_PARAMS], double dt, int substeps, double friction)
{
    const double h = dt / (double)substeps;
    double k1[SBTWR_N_X], k2[SBTWR_N_X], k3[SBTWR_N_X], k4[SBTWR_N_X], xs[SBTWR_N_X];
    double tau[SBTWR_N_U];
    int s;
    unsigned i;
    for (s = 0; s < substeps; ++s) {
        if (friction != 0.0) {
            const double R = p[SBTWR_PARAM_R], b = p[SBTWR_PARAM_b];
            const double om_a = x[SBTWR_X_omega_alpha], v = x[SBTWR_X_v];
            const double om = x[SBTWR_X_omega];
            tau[SBTWR_U_tau_r] = u[SBTWR_U_tau_r] + -friction * ((v + b * om) / R - om_a);
            tau[SBTWR_U_tau_l] = u[SBTWR_U_tau_l] + -friction * ((v - b * om) / R - om_a);
        } else {
            for (i = 0; i < SBTWR_N_U; ++i)
                tau[i] = u[i];
        }
        sbtwr_model_dynamics(x, tau, p, k1);
        axpy(xs, x, h / 2, k1);
        sbtwr_model_dynamics(xs, tau, p, k2);
        axpy(xs, x, h / 2, k2);
        sbtwr_model_dynamics(xs, tau, p, k3);
        axpy(xs, x, h, k3);
        sbtwr_model_dynamics(xs, tau, p, k4);
        for (i = 0; i < SBTWR_N_X; ++i)
            x[i] = x[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
}

/* u + the viscous wheel friction at x (runtime/simulate.py's _friction_torque). */
static void with_friction(const double x[SBTWR_N_X], const double u[SBTWR_N_U],
                          const double p[SBTWR_N_PARAMS], double friction,
                          double tau[SBTWR_N_U])
{
    unsigned i;
    if (friction != 0.0) {
        const double R = p[SBTWR_PARAM_R], b = p[SBTWR_PARAM_b];
        const double om_a = x[SBTWR_X_omega_alpha], v = x[SBTWR_X_v];
        const double om = x[SBTWR_X_omega];
        tau[SBTWR_U_tau_r] = u[SBTWR_U_tau_r] + -friction * ((v + b * om) / R - om_a);
        tau[SBTWR_U_tau_l] = u[SBTWR_U_tau_l] + -friction * ((v - b * om) / R - om_a);
    } else {
        for (i = 0; i < SBTWR_N_U; ++i)
            tau[i] = u[i];
    }
}

#define SIL_N_W SIL_N_WHEEL /* wheel angles carried beside x */
#define SIL_N_Z (SBTWR_N_X + SIL_N_W)
/* the sizes runtime/sil.py wrote are the generated functions' */
typedef char sil_sizes_match[(SIL_N_WHEEL == SBTWR_SPIN_RATES_N_PHIDOT &&
                              SIL_N_WHEEL == SBTWR_SENSORS_N_WHEEL &&
                              SIL_N_GYRO == SBTWR_SENSORS_N_GYRO &&
                              SIL_N_ACCEL == SBTWR_SENSORS_N_ACCEL &&
                              SIL_N_MOUNT == SBTWR_SENSORS_N_MOUNT) ? 1 : -1];

static void rates_z(const double z[SIL_N_Z], const double tau[SBTWR_N_U],
                    const double p[SBTWR_N_PARAMS], double k[SIL_N_Z])
{
    sbtwr_model_dynamics(z, tau, p, k);
    sbtwr_spin_rates(z, p, k + SBTWR_N_X);
}

void sil_plant_advance_wheels(double x[SBTWR_N_X], double phi[SIL_N_WHEEL],
                              const double u_before[SBTWR_N_U],
                              const double u_after[SBTWR_N_U], int split,
                              const double p[SBTWR_N_PARAMS], double dt, int substeps,
                              double friction)
{
    const double h = dt / (double)substeps;
    double z[SIL_N_Z], k1[SIL_N_Z], k2[SIL_N_Z], k3[SIL_N_Z], k4[SIL_N_Z], zs[SIL_N_Z];
    double tau[SBTWR_N_U];
    int s;
    unsigned i;
    memcpy(z, x, sizeof(double) * SBTWR_N_X);
    memcpy(z + SBTWR_N_X, phi, sizeof(double) * SIL_N_W);
    for (s = 0; s < substeps; ++s) {
        with_friction(z, s < split ? u_before : u_after, p, friction, tau);
        rates_z(z, tau, p, k1);
        for (i = 0; i < SIL_N_Z; ++i)
            zs[i] = z[i] + h / 2 * k1[i];
        rates_z(zs, tau, p, k2);
        for (i = 0; i < SIL_N_Z; ++i)
            zs[i] = z[i] + h / 2 * k2[i];
        rates_z(zs, tau, p, k3);
        for (i = 0; i < SIL_N_Z; ++i)
            zs[i] = z[i] + h * k3[i];
        rates_z(zs, tau, p, k4);
        for (i = 0; i < SIL_N_Z; ++i)
            z[i] = z[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
    memcpy(x, z, sizeof(double) * SBTWR_N_X);
    memcpy(phi, z + SBTWR_N_X, sizeof(double) * SIL_N_W);
}

void sil_sense(const double x[SBTWR_N_X], const double u[SBTWR_N_U],
               const double p[SBTWR_N_PARAMS], double friction,
               const double mount[SIL_N_MOUNT], const double phi[SIL_N_WHEEL],
               double gyro[SIL_N_GYRO], double accel[SIL_N_ACCEL], double wheel[SIL_N_WHEEL])
{
    double tau[SBTWR_N_U], xdot[SBTWR_N_X];
    with_friction(x, u, p, friction, tau);
    sbtwr_model_dynamics(x, tau, p, xdot);
    sbtwr_sensors(x, xdot, p, mount, phi, gyro, accel, wheel);
}

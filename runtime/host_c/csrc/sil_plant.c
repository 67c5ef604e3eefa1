/* RK4 on the generated C plant (sbtwr_model.c, sbtwr_sensors.c, sbtwr_motors.c, included here
 * and compiled in double). Same formulas, in the same order, as runtime/sim/step.py's rk4,
 * held_input and plant_rate. */
#ifndef SBTWR_DOUBLE
#define SBTWR_DOUBLE 1
#endif
#include "sil_config.h" /* SIL_MOTORS, before the units it selects */
#include "sbtwr_model.c.inc"
#include "sbtwr_sensors.c.inc"
#if SIL_MOTORS
#include "sbtwr_motors.c.inc"
#endif
#include "sil_plant.h"

#include <string.h>

/* the sizes sil.py wrote are the generated functions' */
typedef char sil_sizes_match[(SIL_N_WHEEL == SBTWR_SPIN_RATES_N_PHIDOT &&
                              SIL_N_WHEEL == SBTWR_SENSORS_N_WHEEL &&
                              SIL_N_GYRO == SBTWR_SENSORS_N_GYRO &&
                              SIL_N_ACCEL == SBTWR_SENSORS_N_ACCEL &&
                              SIL_N_MOUNT == SBTWR_SENSORS_N_MOUNT &&
                              SIL_N_Z == SBTWR_READINGS_N_READING) ? 1 : -1];

/* The input the plant holds over one RK4 step from s under queue entry q: the torque plus the
 * viscous wheel friction -c w at s (runtime/sim/step.py's friction_torque), or q's voltages. */
static void held_input(const double s[SIL_N_S], const double q[SIL_NQ],
                       const double p[SBTWR_N_PARAMS], double friction, double held[SIL_NQ])
{
    unsigned i;
#if SIL_MOTORS
    (void)s;
    (void)p;
    (void)friction;
    for (i = 0; i < SIL_N_V; ++i)
        held[i] = q[SBTWR_N_U + i];
#else
    if (friction != 0.0) {
        const double R = p[SBTWR_PARAM_R], b = p[SBTWR_PARAM_b];
        const double om_a = s[SBTWR_X_omega_alpha], v = s[SBTWR_X_v];
        const double om = s[SBTWR_X_omega];
        held[SBTWR_U_tau_r] = q[SBTWR_U_tau_r] + -friction * ((v + b * om) / R - om_a);
        held[SBTWR_U_tau_l] = q[SBTWR_U_tau_l] + -friction * ((v - b * om) / R - om_a);
    } else {
        for (i = 0; i < SBTWR_N_U; ++i)
            held[i] = q[i];
    }
#endif
}

/* ds/dt under the held input: dynamics (torque), dynamics_motors (inductive) or
 * dynamics_motors_l0; the wheel angles' rates from spin_rates in a measured loop. */
static void rate(const double s[SIL_N_S], const double held[SIL_NQ],
                 const double p[SBTWR_N_PARAMS], const double *m, double k[SIL_N_S])
{
#if SIL_MOTORS && SIL_INDUCTIVE
    sbtwr_motors_dynamics_motors(s, held, p, m, k);
#elif SIL_MOTORS
    double cur[SIL_N_I];
    sbtwr_motors_dynamics_motors_l0(s, held, p, m, k, cur);
#else
    (void)m;
    sbtwr_model_dynamics(s, held, p, k);
#endif
#if SIL_MEASURED
    sbtwr_spin_rates(s, p, k + SBTWR_N_X + SIL_N_CUR);
#endif
}

void sil_plant_advance(double s[SIL_N_S], const double q_before[SIL_NQ],
                       const double q_after[SIL_NQ], int split, const double p[SBTWR_N_PARAMS],
                       const double *m, double dt, int substeps, double friction)
{
    const double h = dt / (double)substeps;
    double k1[SIL_N_S], k2[SIL_N_S], k3[SIL_N_S], k4[SIL_N_S], zs[SIL_N_S], held[SIL_NQ];
    int j;
    unsigned i;
    for (j = 0; j < substeps; ++j) {
        held_input(s, j < split ? q_before : q_after, p, friction, held);
        rate(s, held, p, m, k1);
        for (i = 0; i < SIL_N_S; ++i)
            zs[i] = s[i] + h / 2 * k1[i];
        rate(zs, held, p, m, k2);
        for (i = 0; i < SIL_N_S; ++i)
            zs[i] = s[i] + h / 2 * k2[i];
        rate(zs, held, p, m, k3);
        for (i = 0; i < SIL_N_S; ++i)
            zs[i] = s[i] + h * k3[i];
        rate(zs, held, p, m, k4);
        for (i = 0; i < SIL_N_S; ++i)
            s[i] = s[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
}

#if SIL_MEASURED
void sil_sense(const double s[SIL_N_S], const double q[SIL_NQ], const double p[SBTWR_N_PARAMS],
               const double *m, double friction, const double mount[SIL_N_MOUNT],
               double reading[SIL_N_Z])
{
    double held[SIL_NQ], sdot[SIL_N_S], cur[SIL_N_I];
    held_input(s, q, p, friction, held);
    rate(s, held, p, m, sdot);
#if SIL_MOTORS
    sil_currents(s, q + SBTWR_N_U, p, m, cur);
#else
    memset(cur, 0, sizeof cur);
#endif
    sbtwr_readings(s, sdot, p, mount, s + SBTWR_N_X + SIL_N_CUR, cur, reading);
}
#endif

#if SIL_MOTORS
typedef char sil_motor_sizes_match[(SIL_N_W == SBTWR_MOTORS_WHEEL_RATES_N_W &&
                                    SIL_N_I == SBTWR_MOTORS_DYNAMICS_MOTORS_L0_N_I &&
                                    SIL_N_V == SBTWR_MOTORS_DYNAMICS_MOTORS_N_V &&
                                    SIL_N_M == SBTWR_MOTORS_DYNAMICS_MOTORS_N_M) ? 1 : -1];

void sil_wheel_rates(const double x[SBTWR_N_X], const double p[SBTWR_N_PARAMS], double w[SIL_N_W])
{
    sbtwr_motors_wheel_rates(x, p, w);
}

void sil_currents(const double s[SIL_N_S], const double V[SIL_N_V],
                  const double p[SBTWR_N_PARAMS], const double m[SIL_N_M], double cur[SIL_N_I])
{
#if SIL_INDUCTIVE
    (void)V;
    (void)p;
    (void)m;
    memcpy(cur, s + SBTWR_N_X, sizeof(double) * SIL_N_I);
#else
    double xd[SBTWR_N_X];
    sbtwr_motors_dynamics_motors_l0(s, V, p, m, xd, cur);
#endif
}
#endif

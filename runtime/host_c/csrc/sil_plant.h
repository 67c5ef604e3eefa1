/* The plant of the software-in-the-loop closed loop (runtime/sil.py): the generated C model,
 * always in double, integrated by RK4. Pure double interface, so it can be linked with a
 * controller built in float (sbtwr_real = float) in another translation unit. */
#ifndef SIL_PLANT_H
#define SIL_PLANT_H

#include "sbtwr_controller.h" /* the layouts: SBTWR_N_X, SBTWR_N_U, SBTWR_N_PARAMS, ... */
#include "sil_config.h" /* the sensor sizes SIL_N_GYRO, ... (runtime/sil.py) */

/* substeps RK4 steps of h = dt / substeps on x_dot = f(x) + g(x) (u + tau_friction(x)), with
 * u held; tau_friction = -friction * (relative spin of each wheel), evaluated once per substep
 * (runtime/simulate.py's build_step). x[SBTWR_N_X] is updated in place. */
void sil_plant_advance(double x[SBTWR_N_X], const double u[SBTWR_N_U],
                       const double p[SBTWR_N_PARAMS], double dt,
                       int substeps, double friction);

/* The measured loop's plant (sil_config.h gives the sensor sizes SIL_N_*, from the generated
 * sbtwr_c.json): x[SBTWR_N_X] and the absolute wheel angles phi[SIL_N_WHEEL] (rates from the
 * generated spin_rates), the torque u_before over the first `split` substeps and u_after over
 * the rest (the delay), friction per substep as above. Updated in place. */
void sil_plant_advance_wheels(double x[SBTWR_N_X], double phi[SIL_N_WHEEL],
                              const double u_before[SBTWR_N_U],
                              const double u_after[SBTWR_N_U], int split,
                              const double p[SBTWR_N_PARAMS], double dt, int substeps,
                              double friction);

/* The ideal sensor readings at x (the generated sbtwr_sensors, double) under the torque u
 * (plus friction) in effect: gyro, accel at the mount, the wheel angles relative to the body. */
void sil_sense(const double x[SBTWR_N_X], const double u[SBTWR_N_U],
               const double p[SBTWR_N_PARAMS], double friction,
               const double mount[SIL_N_MOUNT], const double phi[SIL_N_WHEEL],
               double gyro[SIL_N_GYRO], double accel[SIL_N_ACCEL], double wheel[SIL_N_WHEEL]);

#endif

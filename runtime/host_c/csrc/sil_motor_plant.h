/* The plant with DC motors of the software-in-the-loop voltage loop (runtime/sil_motors.py):
 * the generated C of the motors (sbtwr_motors.c), always in double, integrated by RK4. Pure
 * double interface, so it links with a controller and output stage built in float. */
#ifndef SIL_MOTOR_PLANT_H
#define SIL_MOTOR_PLANT_H

#include "sbtwr_controller.h" /* the layouts: SBTWR_N_X, SBTWR_N_PARAMS, ... */
#include "sil_motor_config.h" /* SIL_N_M and the motor vector's indices */

/* substeps RK4 steps of h = dt / substeps with the voltages V held: s = [x; i_r; i_l] on
 * dynamics_motors if inductive, else s = x on dynamics_motors_l0 (runtime/simulate.py's
 * voltage period). cur[2] gets the currents at the end (the states, or the algebraic ones). */
void sil_motor_advance(double s[SBTWR_N_X + 2], int inductive, const double V[2],
                       const double p[SBTWR_N_PARAMS], const double m[SIL_N_M], double dt,
                       int substeps, double cur[2]);

/* The wheel rates relative to the body (what the encoders measure), double. */
void sil_motor_wheel_rates(const double x[SBTWR_N_X], const double p[SBTWR_N_PARAMS],
                           double w[2]);

#endif

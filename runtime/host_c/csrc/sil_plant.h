/* The plant of the software-in-the-loop closed loop (runtime/host_c/sil.py): the generated C
 * model, sensors and motors, always in double (the plant is the world, not the firmware),
 * integrated by RK4. Pure double interface, so it links with a controller, estimator and output
 * stage built in float in other translation units. Which plant it is comes from sil_config.h
 * (written by sil.py from the generated layouts): SIL_MOTORS (the plant with DC motors, driven
 * by voltages; SIL_INDUCTIVE: the currents are states), SIL_MEASURED (the absolute wheel
 * angles phi are carried for the encoders). */
#ifndef SIL_PLANT_H
#define SIL_PLANT_H

#include "sbtwr_controller.h" /* the layouts: SBTWR_N_X, SBTWR_N_U, SBTWR_N_PARAMS, ... */
#include "sil_config.h"

/* The plant state s = [x (SBTWR_N_X); currents (SIL_N_CUR); phi (SIL_N_PHI)]. */
#define SIL_N_S (SBTWR_N_X + SIL_N_CUR + SIL_N_PHI)

/* substeps RK4 steps of h = dt / substeps (runtime/sim/step.py's rk4), holding the queue
 * entry q_before (SIL_NQ values: the torque [and the motor voltages]) over the first `split`
 * substeps and q_after over the rest (the delay). The held input is the entry's torque plus
 * the viscous wheel friction at the substep's start (torque output), or its voltages (motors).
 * m: the plant's motor vector (SIL_N_M; unused without motors). s is updated in place. */
void sil_plant_advance(double s[SIL_N_S], const double q_before[SIL_NQ],
                       const double q_after[SIL_NQ], int split, const double p[SBTWR_N_PARAMS],
                       const double *m, double dt, int substeps, double friction);

#if SIL_MEASURED
/* The ideal readings of the measurement vector z at s under queue entry q in effect (the
 * generated sbtwr_readings of the measurement registry, double, with the state derivative and
 * the motor currents under q): z's order, a counter's entry the angle it counts. */
void sil_sense(const double s[SIL_N_S], const double q[SIL_NQ], const double p[SBTWR_N_PARAMS],
               const double *m, double friction, const double mount[SIL_N_MOUNT],
               double reading[SIL_N_Z]);
#endif

#if SIL_MOTORS
/* The wheel rates relative to the body (what the output stage measures), double. */
void sil_wheel_rates(const double x[SBTWR_N_X], const double p[SBTWR_N_PARAMS], double w[SIL_N_W]);

/* The motor currents at s under the voltages V (the states, or the algebraic ones). */
void sil_currents(const double s[SIL_N_S], const double V[SIL_N_V],
                  const double p[SBTWR_N_PARAMS], const double m[SIL_N_M], double cur[SIL_N_I]);
#endif

#endif

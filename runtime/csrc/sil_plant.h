/* The plant of the software-in-the-loop closed loop (runtime/sil.py): the generated C model,
 * always in double, integrated by RK4. Pure double interface, so it can be linked with a
 * controller built in float (sbtwr_real = float) in another translation unit. */
#ifndef SIL_PLANT_H
#define SIL_PLANT_H

/* substeps RK4 steps of h = dt / substeps on x_dot = f(x) + g(x) (u + tau_friction(x)), with
 * u held; tau_friction = -friction * (relative spin of each wheel), evaluated once per substep
 * (runtime/simulate.py's build_step). x[7] is updated in place. */
void sil_plant_advance(double x[7], const double u[2], const double p[11], double dt,
                       int substeps, double friction);

#endif

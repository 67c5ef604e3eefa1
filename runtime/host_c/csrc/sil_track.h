/* The gyro's track estimate online in the SIL loop (sil_loop.c, with SIL_TRACK): the generated
 * C track filter (sbtwr_track.c) as the loop stage runtime/sim/track_stage.py is in the compiled
 * loop, between the samples and the estimator, in sbtwr_real as firmware would run it. The
 * window's sums, the update at the window's end and the estimator's odometry settings are
 * those of track_stage.py (its module docstring); the sizes and indices come from sil_config.h
 * (written by runtime/host_c/sil.py from the generated layouts). */
#ifndef SIL_TRACK_H
#define SIL_TRACK_H

#include "sbtwr_track.h"
#include "sil_config.h"

typedef struct {
    sbtwr_real est[SIL_TRACK_N_EST]; /* the filter's state: b, e, b_z, P's upper triangle */
    sbtwr_real cfg[SIL_TRACK_N_CONFIG]; /* its settings (the window in whole periods) */
    sbtwr_real dphi[2], G, alpha_sum, alpha_start; /* the window's sums [rad] */
    int periods, missed, enc_missed; /* summed so far, samples missed, last encoders missed */
    int window; /* periods per window */
    double dt; /* the control period [s] */
    sbtwr_real d_radius[2]; /* the run's odometry over p's R: its mean radius is the scale */
} sil_track_state;

/* The filter at the run's odometry (p's R and b plus the estimator's d_* settings est_cfg),
 * no bias; consts_trk = [the filter's config, periods per window] (track_stage.constants);
 * alpha0 the estimate's initial tilt [rad]. Returns sbtwr_track_init's status. */
int sil_track_init(sil_track_state *t, const sbtwr_real pc[SBTWR_N_PARAMS],
                   const sbtwr_real *est_cfg, const double *consts_trk, double alpha0,
                   double dt);

/* One period before the estimator's step: the gyro's body z rate gyro_z [rad/s] and the
 * encoders' increments dphi [rad] of the samples (valid flags imu_ok, enc_ok), alpha the
 * estimate's tilt at the period's start [rad]; at a window's end with every sample delivered
 * the filter updates. est_cfg (the estimator's settings) gets the filter's odometry
 * (d_half_track, d_radius_right, d_radius_left). Returns sbtwr_track's status (0 without an
 * update). */
int sil_track_period(sil_track_state *t, const sbtwr_real pc[SBTWR_N_PARAMS], double gyro_z,
                     const double dphi[2], int imu_ok, int enc_ok, double alpha,
                     sbtwr_real *est_cfg);

/* The stage's part of z as the compiled loop logs it (track_stage.py: est, then dphi_r,
 * dphi_l, G, alpha_sum, alpha_start, periods, missed, enc_missed). */
void sil_track_log(const sil_track_state *t, double *row);

#endif

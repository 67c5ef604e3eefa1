/* The track stage of the SIL loop: see sil_track.h. Every line mirrors runtime/sim/track_stage.py
 * (stage, initial), so the SIL and the compiled loop run the same stage on the same generated
 * filter (derive/estimation/track.py). */
#include "sil_track.h"

#include <string.h>

/* (R0, b0, e0) of the odometry p + d_*: R0 = R + (d_r + d_l) / 2, b0 = b + d_b,
 * e0 = (d_r - d_l) / (2 R0) (track_stage._odometry). */
static sbtwr_real mean_radius(const sil_track_state *t, const sbtwr_real pc[SBTWR_N_PARAMS])
{
    return pc[SBTWR_PARAM_R] + (t->d_radius[0] + t->d_radius[1]) / (sbtwr_real)2;
}

int sil_track_init(sil_track_state *t, const sbtwr_real pc[SBTWR_N_PARAMS],
                   const sbtwr_real *est_cfg, const double *consts_trk, double alpha0,
                   double dt)
{
    sbtwr_real s0[3], R0;
    int i;
    memset(t, 0, sizeof *t);
    for (i = 0; i < SIL_TRACK_N_CONFIG; ++i)
        t->cfg[i] = (sbtwr_real)consts_trk[i];
    t->window = (int)(consts_trk[SIL_TRACK_N_CONFIG] + 0.5);
    t->dt = dt;
    t->d_radius[0] = est_cfg[SIL_EST_D_RADIUS_RIGHT];
    t->d_radius[1] = est_cfg[SIL_EST_D_RADIUS_LEFT];
    R0 = mean_radius(t, pc);
    s0[SIL_TRACK_B] = pc[SBTWR_PARAM_b] + est_cfg[SIL_EST_D_HALF_TRACK];
    s0[SIL_TRACK_E] = (t->d_radius[0] - t->d_radius[1]) / ((sbtwr_real)2 * R0);
    s0[SIL_TRACK_B_Z] = (sbtwr_real)0;
    t->alpha_start = (sbtwr_real)alpha0;
    return (int)sbtwr_track_init(s0, t->cfg, t->est);
}

int sil_track_period(sil_track_state *t, const sbtwr_real pc[SBTWR_N_PARAMS], double gyro_z,
                     const double dphi[2], int imu_ok, int enc_ok, double alpha,
                     sbtwr_real *est_cfg)
{
    const sbtwr_real a = (sbtwr_real)alpha, R0 = mean_radius(t, pc);
    sbtwr_real p[SBTWR_N_PARAMS], d[2], G[1], am[1], next[SIL_TRACK_N_EST], out[3], b, e;
    int i, status = 0;
    for (i = 0; i < 2; ++i)
        t->dphi[i] += enc_ok ? (sbtwr_real)dphi[i] : (sbtwr_real)0;
    t->G += (sbtwr_real)(gyro_z * t->dt);
    t->alpha_sum += a;
    /* a window whose first encoder sample may hold the previous window's late counts is
     * missed */
    t->missed += !imu_ok + !enc_ok + (t->periods == 0 ? t->enc_missed : 0);
    t->periods += 1;
    if (t->periods >= t->window) {
        if (t->missed == 0) {
            memcpy(p, pc, sizeof p);
            p[SBTWR_PARAM_R] = R0; /* the filter's R: the odometry's mean */
            /* absolute wheel angles: the encoders read phi - alpha
             * (derive/model/sensor_models.py) */
            for (i = 0; i < 2; ++i)
                d[i] = t->dphi[i] + (a - t->alpha_start);
            G[0] = t->G;
            am[0] = t->alpha_sum / (sbtwr_real)t->periods;
            status = (int)sbtwr_track(t->est, d, G, am, p, t->cfg, next, out);
            if (status == 0)
                memcpy(t->est, next, sizeof next);
        }
        t->dphi[0] = t->dphi[1] = t->G = t->alpha_sum = (sbtwr_real)0;
        t->alpha_start = a;
        t->periods = t->missed = 0;
    }
    t->enc_missed = !enc_ok;
    b = t->est[SIL_TRACK_B];
    e = t->est[SIL_TRACK_E];
    est_cfg[SIL_EST_D_HALF_TRACK] = b - pc[SBTWR_PARAM_b];
    est_cfg[SIL_EST_D_RADIUS_RIGHT] = R0 * ((sbtwr_real)1 + e) - pc[SBTWR_PARAM_R];
    est_cfg[SIL_EST_D_RADIUS_LEFT] = R0 * ((sbtwr_real)1 - e) - pc[SBTWR_PARAM_R];
    return status;
}

void sil_track_log(const sil_track_state *t, double *row)
{
    int i;
    for (i = 0; i < SIL_TRACK_N_EST; ++i)
        row[i] = (double)t->est[i];
    row[SIL_TRACK_N_EST + 0] = (double)t->dphi[0];
    row[SIL_TRACK_N_EST + 1] = (double)t->dphi[1];
    row[SIL_TRACK_N_EST + 2] = (double)t->G;
    row[SIL_TRACK_N_EST + 3] = (double)t->alpha_sum;
    row[SIL_TRACK_N_EST + 4] = (double)t->alpha_start;
    row[SIL_TRACK_N_EST + 5] = (double)t->periods;
    row[SIL_TRACK_N_EST + 6] = (double)t->missed;
    row[SIL_TRACK_N_EST + 7] = (double)t->enc_missed;
}

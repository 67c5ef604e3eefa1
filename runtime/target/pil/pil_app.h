/* pil_app.h - the firmware application of the processor-in-the-loop run (sbtwr pil): one
 * control period = read the samples, run the estimator, the controller and the output stage,
 * write the duties (or torques). The same file is compiled for the Cortex-M4F firmware
 * (pil_main.c, under QEMU) and for the host (the "sil" backend), so the two runs execute the
 * same C on the same bytes.
 *
 * pil_config.h (written by sbtwr.target.pil_build) names the controller and estimator (the
 * SIL_* macros of sbtwr.host_c.sil) and PIL_VOLTAGE (1: the output stage turns the torques
 * into motor voltages; 0: torque output) and the counters of the measurement vector z
 * (PIL_N_COUNTS, PIL_COUNTER_Z: each count's entry of z, PIL_COUNTER_BIT: its group's
 * SBTWR_SAMPLE_* bit; from the generated layout). Every block is a struct of 4-byte fields only, so its
 * layout is the same on both targets (little-endian, no padding); the host mirrors it in
 * sbtwr.target.pil_protocol. */
#ifndef PIL_APP_H
#define PIL_APP_H

#include <stdint.h>

#include "sbtwr_controller.h"
#include "sbtwr_estimator.h"
#include "sbtwr_dither.h"
#include "pil_config.h"

#define PIL_MAGIC 0x5042544Cu /* "LTBP" */
#define PIL_N_DIAG (SIL_N_DIAG > 0 ? SIL_N_DIAG : 1)
#define PIL_N_THETA (SIL_N_THETA > 0 ? SIL_N_THETA : 1)
#define PIL_QMAX 16 /* delay history: d + 2 <= PIL_QMAX */
/* an entry of the history: the torque the wheels were expected to get, with voltage output
 * then the voltages applied (what the motor measurements' models read) */
#define PIL_NQ (SBTWR_N_U + (PIL_VOLTAGE ? SBTWR_N_V : 0u))

/* pil_sample.flags (the sample groups delivered are pil_sample.valid's SBTWR_SAMPLE_* bits) */
#define PIL_NEW_PARAMS 1u /* params changed: set_params on controller and estimator */
#define PIL_RESET 2u    /* the watchdog holds the firmware in reset this period */
#define PIL_OVERRUN 4u  /* this period's work takes `factor` times the budget */
#define PIL_STOP 8u     /* end of the run: reply with the final report */

/* pil_output.events */
#define PIL_EV_IN_RESET 1u /* held in reset: outputs zero, nothing ran */
#define PIL_EV_BOOTED 2u   /* first period after a reset: everything re-initialised from the samples */
#define PIL_EV_OVERRUN 4u  /* the tick of the next period came before the work ended: outputs late */
#define PIL_EV_EST_ERROR 8u /* the estimator returned an error: the controller ran on the last good estimate */
#define PIL_EV_SAFE 16u    /* the controller or the output stage returned an error: outputs zero */
#define PIL_EV_EST_REINIT 32u /* the estimator re-initialised itself (SBTWR_REINIT): its estimate used */

typedef struct {
    uint32_t magic;
    int32_t delay_d, delay_r, substeps; /* the sensor delay: d whole periods + r plant substeps */
    uint32_t budget;                    /* instructions of one period at the emulated clock */
    float count;                        /* encoder resolution, rad per count */
    float torque_limit;                 /* N m, torque output */
    float params[SBTWR_N_PARAMS];
    float gains[SIL_N_GAINS];
    float theta0[PIL_N_THETA];
    float est_config[SIL_EST_N_CONFIG];
    float xhat0[SBTWR_N_X];
    float motors[PIL_N_M];
    float drive[2];
    int32_t counts0[PIL_N_COUNTS]; /* the counters (encoders) at t_0 */
    sbtwr_dither dither;           /* the torque dither stage (n = 0: none) */
} pil_init_block;

typedef struct {
    uint32_t flags;
    uint32_t valid; /* the SBTWR_SAMPLE_* bits of the sample groups delivered */
    float factor; /* PIL_OVERRUN: the period's work in budgets */
    float z[SBTWR_N_Z]; /* the measurement vector (SBTWR_Z_*); a counter's entries unused */
    int32_t counts[PIL_N_COUNTS]; /* every counter's counts, in z's order */
    float ref[SBTWR_N_REF];
    float params[SBTWR_N_PARAMS];
} pil_sample;

typedef struct {
    uint32_t seq; /* periods run since boot */
    uint32_t events;
    int32_t status_est, status_ctl, status_stage;
    float u[SBTWR_N_U];   /* the controller's torque command, N m */
    float act[SBTWR_N_U]; /* written to the actuators: V (voltage) or the clipped torque */
    float duty[2];
    float tau_expected[SBTWR_N_U]; /* what the estimator is told the wheels get */
    float xhat[SBTWR_N_X];
    float diag[PIL_N_DIAG];
    float est[SIL_EST_N];
    float theta[PIL_N_THETA];
} pil_output;

/* Set up from the init block: SBTWR_OK or the first init's status. */
int32_t pil_app_init(const pil_init_block *init);
/* One control period. Returns the events (also in out->events). */
uint32_t pil_app_period(const pil_sample *in, pil_output *out);

/* Stage markers (the firmware's are empty noinline functions the instruction counter
 * watches; the host build's are empty too). Order in a period: begin, est, ctl, stage, end. */
void pil_mark_begin(void);
void pil_mark_est(void);
void pil_mark_ctl(void);
void pil_mark_stage(void);
void pil_mark_end(void);
/* The firmware's overrun detection (pil_main.c: the SysTick count since the period began;
 * the host build: the PIL_OVERRUN flag itself) and the busy work of an overrun. */
uint32_t pil_ticks_since_begin(void);
void pil_burn(uint32_t instructions);

#endif

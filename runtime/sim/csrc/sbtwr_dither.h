/* sbtwr_dither.h - the torque dither stage: a multisine added to the controller's output
 * torques each control period ([reference] dither; runtime/scenario/multisine.py defines it,
 * runtime/sim/dither.py turns it into this block). The one C source of the stage: the compiled
 * loop (runtime/sim/csrc/loop.c, double), the C SIL (runtime/host_c/csrc/sil_loop.c) and the
 * firmware (runtime/target/pil/pil_app.c, float on the Cortex-M4F and in its host build) each
 * call sbtwr_dither_add once a period.
 *
 * Period k (0 at the run's start) adds, per sine j < n, with the angle
 *   theta_j(k) = 2 pi ((k inc_j + off_j) mod 2^32) / 2^32,  read as a signed 32-bit number,
 * u[0] += e(k) c sum_j sin(theta_j(k)) (right) and u[1] += e(k) c sum_j cos(theta_j(k)) (left:
 * the right's phases plus pi/2), e the quintic smoothstep 10 s^3 - 15 s^4 + 6 s^5 with
 * s = min(1, k / ramp) (1 with ramp 0). inc_j is the sine's frequency times the period in
 * 2^-32 cycles, off_j Schroeder's phase in the same unit, so the angle is exact in integer
 * arithmetic for any run length and lies in [-pi, pi) before the sine (float keeps 1e-7 of it
 * after 60 s at 40 Hz instead of 1e-3 rad). Every field is 4 bytes: the firmware's init
 * block carries the block as it is. Needs sbtwr_common.h (sbtwr_real, SBTWR_SIN, SBTWR_COS). */
#ifndef SBTWR_DITHER_H
#define SBTWR_DITHER_H

#include <stdint.h>

#include "sbtwr_common.h"

#define SBTWR_DITHER_MAX 8 /* sines at most (runtime/scenario/multisine.py: DITHER_COMPONENTS) */

typedef struct {
    int32_t n;                       /* sines in use; 0: no dither */
    uint32_t inc[SBTWR_DITHER_MAX];  /* frequency x period, 2^-32 cycles per period */
    uint32_t off[SBTWR_DITHER_MAX];  /* phase at k = 0, 2^-32 cycles */
    float amplitude;                 /* c, each sine's amplitude [N m] */
    float ramp;                      /* the envelope's rise [periods]; 0: none */
} sbtwr_dither;

/* u[0..1] [N m] += the dither of period k; nothing with d NULL or d->n < 1. */
static inline void sbtwr_dither_add(const sbtwr_dither *d, uint32_t k, sbtwr_real u[2])
{
    /* 2 pi / 2^32: a signed 32-bit phase to radians */
    const sbtwr_real to_rad = SBTWR_R(1.4629180792671596e-09);
    sbtwr_real right = SBTWR_R(0.0), left = SBTWR_R(0.0), e = SBTWR_R(1.0), s;
    int32_t j;
    if (d == 0 || d->n < 1)
        return;
    for (j = 0; j < d->n && j < SBTWR_DITHER_MAX; ++j) {
        const uint32_t ph = k * d->inc[j] + d->off[j]; /* mod 2^32: unsigned wrap-around */
        /* the cast to int32_t wraps (two's complement: GCC and clang define it) */
        const sbtwr_real a = (sbtwr_real)(int32_t)ph * to_rad;
        right += SBTWR_SIN(a);
        left += SBTWR_COS(a);
    }
    if (d->ramp > 0.0f && (sbtwr_real)k < (sbtwr_real)d->ramp) {
        s = (sbtwr_real)k / (sbtwr_real)d->ramp;
        e = s * s * s * (SBTWR_R(10.0) + s * (SBTWR_R(-15.0) + SBTWR_R(6.0) * s));
    }
    u[0] += e * (sbtwr_real)d->amplitude * right;
    u[1] += e * (sbtwr_real)d->amplitude * left;
}

#endif

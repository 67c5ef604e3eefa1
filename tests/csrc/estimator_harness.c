/* The finiteness contract of a generated estimator under one build of the library
 * (tests/test_c_flags.py compiles the library with the flags under test and this harness
 * without them, so the harness's own checks cannot be optimised away). estimator_config.h
 * names the estimator: E_STATE, E_INIT, E_STEP, E_ESTIMATE, E_DEFAULT_CONFIG, E_N_EST,
 * E_N_COV and E_COV_DIAG (the covariance diagonal's indices into the estimate; E_N_COV may be
 * 0), E_BIT_IMU, E_BIT_ENC.
 *
 * Every input entry (u and each entry of z) in turn gets NaN, +inf, -inf: the step must refuse
 * with SBTWR_ERR_INPUT and leave the state and x_out untouched; the same entry in a group that
 * is flagged missing must not be read (SBTWR_OK, finite). Then finite extremes (1e20, -1e20,
 * 3e38, -3e38, 1e10, a denormal in float; their double counterparts): the step may succeed or
 * return SBTWR_ERR_NUMERIC (or SBTWR_REINIT, an estimator that re-initialised itself, checked
 * as SBTWR_OK is), but never SBTWR_OK with a non-finite x_out, a non-finite estimator
 * state or a variance not > 0, and an error must leave the state and x_out untouched. Each
 * extreme is fed for several periods in a row (the state evolves under it). A plain sample
 * must succeed before and after (else the harness proves nothing). Prints
 * "cases=<n> failures=<n> ok=<n> numeric=<n> reinit=<n>"; exit status 1 on any failure. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "sbtwr_controller.h" /* sbtwr_table1_params */
#include "sbtwr_estimator.h"
#include "estimator_config.h"

static E_STATE state;

/* Non-finite by the bit pattern (the harness must not trust a floating-point test either). */
static int nonfinite(sbtwr_real v)
{
#if defined(SBTWR_DOUBLE)
    uint64_t b;
    memcpy(&b, &v, sizeof b);
    return (b & 0x7FF0000000000000ull) == 0x7FF0000000000000ull;
#else
    uint32_t b;
    memcpy(&b, &v, sizeof b);
    return (b & 0x7F800000u) == 0x7F800000u;
#endif
}

static sbtwr_real from_bits(int which)
{
#if defined(SBTWR_DOUBLE)
    const uint64_t pattern[3] = {0x7FF8000000000000ull, 0x7FF0000000000000ull,
                                 0xFFF0000000000000ull};
    double v;
#else
    const uint32_t pattern[3] = {0x7FC00000u, 0x7F800000u, 0xFF800000u};
    float v;
#endif
    memcpy(&v, &pattern[which], sizeof v);
    return v;
}

#define N_IN (2 + (int)SBTWR_N_Z) /* u[2], z[SBTWR_N_Z] (the registry's layout) */

static const uint32_t z_group[SBTWR_N_Z] = {E_Z_GROUP}; /* the group of each entry of z */
static const sbtwr_real V[SBTWR_N_V] = {(sbtwr_real)1.5f, (sbtwr_real)-0.5f};
static const sbtwr_real motor[SBTWR_N_M] = {E_MOTOR};

static int failures = 0, cases = 0, oks = 0, numerics = 0, reinits = 0;

/* Inputs of a robot at rest, upright: gravity on the accelerometer. */
static void plain(sbtwr_real in[N_IN])
{
    for (int i = 0; i < N_IN; i++) {
        in[i] = (sbtwr_real)0;
    }
    in[2 + SBTWR_Z_ACCEL + 2u] = (sbtwr_real)9.81f; /* accel_z: g, upright */
}

/* One step on in[] with the groups of `valid`; must_refuse: SBTWR_ERR_INPUT expected. */
static void check(const sbtwr_real in[N_IN], uint32_t valid, int must_refuse,
                  const char *what, int index)
{
    static E_STATE before;
    sbtwr_real x_out[SBTWR_N_X], x_before[SBTWR_N_X];
    int bad = 0;
    for (int i = 0; i < (int)SBTWR_N_X; i++) {
        x_out[i] = x_before[i] = (sbtwr_real)(0.125f * (float)i - 7.0f);
    }
    memcpy(&before, &state, sizeof before);
    const sbtwr_status s = E_STEP(&state, &in[0], V, motor, &in[2], valid, x_out);
    const sbtwr_real *est = E_ESTIMATE(&state);
    cases++;
    /* SBTWR_REINIT: the estimator re-initialised itself; its outputs are written and must
     * pass the same checks as SBTWR_OK's */
    reinits += (s == SBTWR_REINIT);
    if ((s != SBTWR_OK) && (s != SBTWR_REINIT)) {
        numerics += (s == SBTWR_ERR_NUMERIC);
        bad = must_refuse ? (s != SBTWR_ERR_INPUT) : (s != SBTWR_ERR_NUMERIC);
        /* untouched: the current estimate (the active half) and x_out */
        bad |= memcmp(x_out, x_before, sizeof x_out) != 0;
        bad |= state.active != before.active || state.magic != before.magic;
        bad |= memcmp(state.est[state.active], before.est[before.active],
                      sizeof state.est[0]) != 0;
    } else if (must_refuse) {
        bad = 1;
    } else {
        oks++;
        bad = (est == NULL);
        for (int i = 0; i < (int)SBTWR_N_X; i++) {
            bad |= nonfinite(x_out[i]);
        }
        for (int i = 0; est != NULL && i < (int)E_N_EST; i++) {
            bad |= nonfinite(est[i]);
        }
#if E_N_COV > 0
        {
            static const int diag[E_N_COV] = {E_COV_DIAG};
            for (int i = 0; est != NULL && i < E_N_COV; i++) {
                bad |= !(est[diag[i]] > (sbtwr_real)0);
            }
        }
#endif
    }
    if (bad) {
        failures++;
        printf("FAIL %s at input %d (valid %u): status %d\n", what, index, (unsigned)valid,
               (int)s);
    }
}

/* Back to a fresh, plain estimate (so each case starts from the same state). */
static int reset(void)
{
    const sbtwr_real x0[SBTWR_N_X] = {0.0f, -0.3f, -0.2f, 0.02f, 0.1f, 0.3f, 0.05f};
    return E_INIT(sbtwr_table1_params, E_DEFAULT_CONFIG, x0, &state) == SBTWR_OK;
}

int main(void)
{
#if defined(SBTWR_DOUBLE)
    const sbtwr_real extremes[6] = {1e300, -1e300, 1.7e308, -1.7e308, 1e150, 1e-310};
#else
    const sbtwr_real extremes[6] = {1e20f, -1e20f, 3e38f, -3e38f, 1e10f, 1e-40f};
#endif
    static const char *names[3] = {"NaN", "+inf", "-inf"};
    const uint32_t all = E_ALL;
    sbtwr_real in[N_IN];
    if (!reset()) {
        printf("init failed\n");
        return 1;
    }
    plain(in);
    check(in, all, 0, "plain sample", -1);
    if (oks != 1) {
        printf("FAIL the plain sample did not succeed\n");
        failures++;
    }
    for (int i = 0; i < N_IN; i++) {
        /* the group entry i belongs to: u is always read */
        const uint32_t group = (i < 2) ? 0u : z_group[i - 2];
        for (int w = 0; w < 3; w++) {
            plain(in);
            in[i] = from_bits(w);
            check(in, all, 1, names[w], i);
            if (group != 0u) {
                check(in, all & ~group, 0, "non-finite entry of a missing group", i);
            }
        }
        for (int e = 0; e < 6; e++) {
            if (!reset()) {
                return 1;
            }
            plain(in);
            in[i] = extremes[e];
            for (int k = 0; k < 5; k++) {
                check(in, all, 0, "finite extreme", i);
            }
        }
    }
    for (int e = 0; e < 6; e++) { /* every entry at once */
        if (!reset()) {
            return 1;
        }
        for (int i = 0; i < N_IN; i++) {
            in[i] = extremes[e];
        }
        for (int k = 0; k < 5; k++) {
            check(in, all, 0, "every entry a finite extreme", -1);
        }
    }
    check(in, (all + 1u) | all, 1, "an unknown bit in valid", -1);
    if (!reset()) {
        return 1;
    }
    plain(in);
    {
        const int before = oks;
        check(in, all, 0, "plain sample after the extremes", -1);
        if (oks != before + 1) {
            printf("FAIL the plain sample after the extremes did not succeed\n");
            failures++;
        }
    }
    printf("cases=%d failures=%d ok=%d numeric=%d reinit=%d\n", cases, failures, oks, numerics,
           reinits);
    return failures != 0;
}

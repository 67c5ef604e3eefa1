/* The finiteness contract of a generated controller under one build of the library
 * (tests/test_c_flags.py compiles the library with the flags under test and this harness
 * without them, so the harness's own checks cannot be optimised away). contract_config.h names
 * the controller: C_STATE, C_INIT, C_STEP, C_COPY_THETA (adaptive), C_N_DIAG, C_N_THETA,
 * C_TAU_MAX (index of tau_max in the gains), C_DIAG_ARG(d).
 *
 * Every input entry in turn gets NaN, +inf, -inf (the step must refuse: SBTWR_ERR_INPUT and
 * zero torque) and finite extremes (1e20, -1e20, 3e38, -3e38, 1e10, a denormal; the step may
 * succeed or return SBTWR_ERR_NUMERIC, but never SBTWR_OK with a non-finite torque, diag or
 * theta, or a torque beyond +-tau_max), plus the pair v = omega = 3e38 and the reported
 * defect x[0] = 1e20; each case with diag_out and, for a controller with diagnostics, with
 * NULL for it. A plain state must succeed (else the harness proves nothing). Prints
 * "cases=<n> failures=<n> ok=<n> numeric=<n>"; exit status 1 on any failure. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "sbtwr_controller.h"
#include "contract_config.h"

static C_STATE state;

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

static int failures = 0, cases = 0, oks = 0, numerics = 0;

static void check_one(const sbtwr_real x[7], const sbtwr_real ref[7], int must_refuse,
                      const char *what, int index, int with_diag)
{
    sbtwr_real u[2] = {(sbtwr_real)1, (sbtwr_real)1};
    sbtwr_real diag_buf[C_N_DIAG > 0 ? C_N_DIAG : 1];
    sbtwr_real *diag = with_diag ? diag_buf : NULL;
    const sbtwr_real tau_max = state.gains[C_TAU_MAX];
    int bad = 0;
    const sbtwr_status s = C_STEP(&state, x, ref, u C_DIAG_ARG(diag));
    cases++;
    if (must_refuse) {
        bad = (s != SBTWR_ERR_INPUT) || u[0] != 0 || u[1] != 0;
    } else if (s == SBTWR_OK) {
        oks++;
        for (int i = 0; i < 2; i++) {
            bad |= nonfinite(u[i]) || u[i] > tau_max || u[i] < -tau_max;
        }
        for (int i = 0; (diag != NULL) && (i < C_N_DIAG); i++) {
            bad |= nonfinite(diag[i]);
        }
#if C_N_THETA > 0
        {
            static sbtwr_real th[C_N_THETA];
            bad |= C_COPY_THETA(&state, th) != SBTWR_OK;
            for (int i = 0; i < C_N_THETA; i++) {
                bad |= nonfinite(th[i]);
            }
        }
#endif
    } else {
        numerics += (s == SBTWR_ERR_NUMERIC);
        bad = (s != SBTWR_ERR_NUMERIC) || u[0] != 0 || u[1] != 0;
    }
    if (bad) {
        failures++;
        printf("FAIL %s at input %d%s: status %d, u = [%g, %g]\n", what, index,
               with_diag ? "" : " (diag_out NULL)", (int)s, (double)u[0], (double)u[1]);
    }
}

/* With diag_out, then (a controller with diagnostics) with NULL for it: the firmware call,
 * which may run an evaluation without them. */
static void check(const sbtwr_real x[7], const sbtwr_real ref[7], int must_refuse,
                  const char *what, int index)
{
    check_one(x, ref, must_refuse, what, index, 1);
    if (C_N_DIAG > 0) {
        check_one(x, ref, must_refuse, what, index, 0);
    }
}

int main(void)
{
    const sbtwr_real x0[7] = {0.0f, -0.3f, -0.2f, 0.02f, 0.1f, 0.3f, 0.05f};
    const sbtwr_real r0[7] = {0.1f, 0.0f, 0.0f, 0.5f, 0.0f, 0.0f, 0.0f};
#if defined(SBTWR_DOUBLE)
    const sbtwr_real extremes[6] = {1e300, -1e300, 1.7e308, -1.7e308, 1e150, 1e-310};
#else
    const sbtwr_real extremes[6] = {1e20f, -1e20f, 3e38f, -3e38f, 1e10f, 1e-40f};
#endif
    static const char *names[3] = {"NaN", "+inf", "-inf"};
    sbtwr_real x[7], ref[7];
    if (C_INIT(sbtwr_table1_params, C_DEFAULT_GAINS, &state) != SBTWR_OK) {
        printf("init failed\n");
        return 1;
    }
    check(x0, r0, 0, "plain state", -1);
    if (oks != ((C_N_DIAG > 0) ? 2 : 1)) {
        printf("FAIL the plain state did not succeed\n");
        failures++;
    }
    for (int i = 0; i < 14; i++) {
        for (int w = 0; w < 3; w++) {
            memcpy(x, x0, sizeof x);
            memcpy(ref, r0, sizeof ref);
            (i < 7 ? x : ref)[i % 7] = from_bits(w);
            check(x, ref, 1, names[w], i);
        }
        for (int e = 0; e < 6; e++) {
            memcpy(x, x0, sizeof x);
            memcpy(ref, r0, sizeof ref);
            (i < 7 ? x : ref)[i % 7] = extremes[e];
            check(x, ref, 0, "finite extreme", i);
        }
    }
    memcpy(x, x0, sizeof x);
    memcpy(ref, r0, sizeof ref);
    x[5] = x[6] = extremes[2];
    check(x, ref, 0, "v = omega = the largest extreme", 5);
    memcpy(x, x0, sizeof x);
    x[0] = (sbtwr_real)1e20f; /* the reported defect (float); finite in double */
    check(x, r0, 0, "x[0] = 1e20", 0);
    check(x0, r0, 0, "plain state after the extremes", -1);
    printf("cases=%d failures=%d ok=%d numeric=%d\n", cases, failures, oks, numerics);
    return failures != 0;
}

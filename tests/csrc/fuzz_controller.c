/* libFuzzer harness for a generated controller (tests/test_c_fuzz.py), built with
 * clang -fsanitize=fuzzer,address,undefined. fuzz_config.h (written by the test) names the
 * controller: F_STATE, F_INIT, F_SET_PARAMS, F_STEP, F_SET_THETA, F_DEFAULT_GAINS,
 * F_N_GAINS, F_N_DIAG, F_N_THETA, F_TAU_MAX (index of tau_max in the gains, or -1).
 *
 * Input: a flags byte, then values. flags bit 0: parameters from the input (else Table I);
 * bit 1: gains from the input (else the defaults); bit 2: values as int16 / 256 (realistic
 * magnitudes) instead of raw sbtwr_real bit patterns (anything: NaN, inf, denormals, huge);
 * bits 4-7: number of steps - 1. Then p (if bit 0), gains (if bit 1), theta (adaptive, if the
 * input is long enough, through set_theta), a set_params vector, then x[7] and ref[7] per
 * step; values past the end of the input are 0.
 *
 * Checked (abort on violation): a step that returns SBTWR_OK writes finite torques within
 * +-tau_max, finite diag, and a finite theta; a step that does not returns zero torque and
 * leaves diag and the state's value as they were (every byte but the inactive half of an
 * adaptive controller's theta double buffer); a failed set_params / set_theta leaves
 * the state as it was. ASan/UBSan catch memory errors and undefined behaviour. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "sbtwr_controller.h"
#include "fuzz_config.h"

typedef struct {
    const uint8_t *data;
    size_t size, pos;
    int small;
} reader;

static sbtwr_real next(reader *r)
{
    sbtwr_real v = (sbtwr_real)0;
    if (r->small) {
        int16_t i = 0;
        if (r->pos + sizeof i <= r->size) {
            memcpy(&i, r->data + r->pos, sizeof i);
        }
        r->pos += sizeof i;
        v = (sbtwr_real)i / (sbtwr_real)256;
    } else {
        if (r->pos + sizeof v <= r->size) {
            memcpy(&v, r->data + r->pos, sizeof v);
        }
        r->pos += sizeof v;
    }
    return v;
}

static void fill(reader *r, sbtwr_real *dst, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        dst[i] = next(r);
    }
}

static int all_finite(const sbtwr_real *v, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(v[i])) {
            return 0;
        }
    }
    return 1;
}

/* A failed step must leave the state's value as it was: every byte, except (adaptive) the
 * inactive half of the theta double buffer (and of its rounding residuals), which the step
 * may have used as scratch. */
static int same_current(const F_STATE *a, const F_STATE *b)
{
#if F_N_THETA > 0
    return memcmp(a->params, b->params, sizeof a->params) == 0 &&
           memcmp(a->gains, b->gains, sizeof a->gains) == 0 && a->active == b->active &&
           a->magic == b->magic && a->active <= 1u &&
           a->seq == b->seq &&
#if F_COMPENSATED
           memcmp(a->theta_lo[a->active], b->theta_lo[b->active], sizeof a->theta_lo[0]) == 0 &&
#endif
           memcmp(a->theta[a->active], b->theta[b->active], sizeof a->theta[0]) == 0;
#else
    return memcmp(a, b, sizeof *a) == 0;
#endif
}

#define CHECK(c)          \
    do {                  \
        if (!(c)) {       \
            abort();      \
        }                 \
    } while (0)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    F_STATE st, before;
    sbtwr_real p[SBTWR_N_PARAMS], g[F_N_GAINS], x[SBTWR_N_X], ref[SBTWR_N_REF], u[2];
    sbtwr_real diag[F_N_DIAG + 1], diag_before[F_N_DIAG + 1];
    reader r = {data, size, 1, 0};
    unsigned flags, steps;

    if (size < 1) {
        return 0;
    }
    flags = data[0];
    r.small = (flags & 4u) != 0u;
    steps = 1u + (flags >> 4);
    memset(&st, 0, sizeof st);
    if (flags & 1u) {
        fill(&r, p, SBTWR_N_PARAMS);
    } else {
        memcpy(p, sbtwr_table1_params, sizeof p);
    }
    if (flags & 2u) {
        fill(&r, g, F_N_GAINS);
    } else {
        memcpy(g, F_DEFAULT_GAINS, sizeof g);
    }
    if (F_INIT(p, g, &st) != SBTWR_OK) {
        u[0] = u[1] = (sbtwr_real)1;
        CHECK(F_STEP(&st, sbtwr_table1_params, sbtwr_table1_params, u F_DIAG_ARG(diag)) ==
              SBTWR_ERR_STATE);
        CHECK(u[0] == (sbtwr_real)0 && u[1] == (sbtwr_real)0);
        return 0;
    }
#if F_N_THETA > 0
    if (r.pos < r.size) {
        static sbtwr_real th[F_N_THETA];
        fill(&r, th, F_N_THETA);
        memcpy(&before, &st, sizeof st);
        if (F_SET_THETA(th, &st) != SBTWR_OK) {
            CHECK(memcmp(&before, &st, sizeof st) == 0);
        }
    }
#endif
    if (r.pos < r.size && (flags & 8u)) {
        sbtwr_real p2[SBTWR_N_PARAMS];
        fill(&r, p2, SBTWR_N_PARAMS);
        memcpy(&before, &st, sizeof st);
        if (F_SET_PARAMS(p2, &st) != SBTWR_OK) {
            CHECK(memcmp(&before, &st, sizeof st) == 0);
        }
    }
    for (unsigned k = 0; k < steps; k++) {
        sbtwr_status status;
        fill(&r, x, SBTWR_N_X);
        fill(&r, ref, SBTWR_N_REF);
        for (size_t i = 0; i <= F_N_DIAG; i++) {
            diag[i] = diag_before[i] = (sbtwr_real)(-12345);
        }
        memcpy(&before, &st, sizeof st);
        u[0] = u[1] = (sbtwr_real)7;
        status = F_STEP(&st, x, ref, u F_DIAG_ARG(diag));
        if (status == SBTWR_OK) {
            CHECK(all_finite(u, 2));
            CHECK(all_finite(diag, F_N_DIAG));
#if F_TAU_MAX >= 0
            CHECK(fabs((double)u[0]) <= (double)st.gains[F_TAU_MAX]);
            CHECK(fabs((double)u[1]) <= (double)st.gains[F_TAU_MAX]);
#endif
#if F_N_THETA > 0
            CHECK(all_finite(F_THETA(&st), F_N_THETA));
            {
                static sbtwr_real snap[F_N_THETA];
                CHECK(F_COPY_THETA(&st, snap) == SBTWR_OK);
                CHECK(memcmp(snap, F_THETA(&st), sizeof snap) == 0);
            }
#endif
        } else {
            CHECK(u[0] == (sbtwr_real)0 && u[1] == (sbtwr_real)0);
            CHECK(memcmp(diag, diag_before, sizeof diag) == 0);
            CHECK(same_current(&before, &st));
        }
    }
    return 0;
}

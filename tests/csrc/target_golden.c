/* Golden-input harness for the generated controllers on the Cortex-M4F (tests/test_c_target.py).
 *
 * golden.h (written by the test) defines the controller (G_STATE, G_INIT, G_STEP, G_SET_THETA,
 * G_N_GAINS, G_N_DIAG, G_N_THETA), the precision's bit type (g_bits: uint32_t for float,
 * uint64_t for double) and the inputs as bit patterns: GOLDEN_N samples of x[7], ref[7],
 * p[SBTWR_N_PARAMS], gains[G_N_GAINS] and (adaptive) theta[G_N_THETA]. For each sample: init, set_theta,
 * step on a fresh state, then one line "status u0 u1 diag... theta..." with every real printed
 * as its bit pattern in hex (newlib's printf has no %a).
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "sbtwr_controller.h"
#include "golden.h"

static sbtwr_real real_of(g_bits b)
{
    sbtwr_real v;
    memcpy(&v, &b, sizeof v);
    return v;
}

static void put(sbtwr_real v)
{
    g_bits b;
    memcpy(&b, &v, sizeof b);
    printf(" %0*llx", (int)(2u * sizeof b), (unsigned long long)b);
}

static void load(sbtwr_real *dst, const g_bits *src, unsigned n)
{
    for (unsigned i = 0u; i < n; i++) {
        dst[i] = real_of(src[i]);
    }
}

static G_STATE st;

int main(void)
{
    sbtwr_real x[7], ref[7], p[SBTWR_N_PARAMS], g[G_N_GAINS], u[2], diag[G_N_DIAG > 0 ? G_N_DIAG : 1];
#if G_N_THETA > 0
    static sbtwr_real th[G_N_THETA];
#endif
    for (unsigned k = 0u; k < GOLDEN_N; k++) {
        int status;
        u[0] = u[1] = (sbtwr_real)0;
        for (unsigned i = 0u; i < (G_N_DIAG > 0 ? G_N_DIAG : 1); i++) {
            diag[i] = (sbtwr_real)0;
        }
        load(x, golden_x[k], 7u);
        load(ref, golden_ref[k], 7u);
        load(p, golden_p[k], SBTWR_N_PARAMS);
        load(g, golden_gains[k], G_N_GAINS);
        status = (int)G_INIT(p, g, &st);
#if G_N_THETA > 0
        load(th, golden_theta[k], G_N_THETA);
        if (status == 0) {
            status = (int)G_SET_THETA(th, &st);
        }
#endif
        if (status == 0) {
            status = (int)G_STEP(&st, x, ref, u G_DIAG_ARG(diag));
        }
        printf("%d", status);
        put(u[0]);
        put(u[1]);
        for (unsigned i = 0u; i < G_N_DIAG; i++) {
            put(diag[i]);
        }
#if G_N_THETA > 0
        {
            /* the current theta; an uninitialised state has none: print the first half */
            const sbtwr_real *t = G_THETA(&st);
            for (unsigned i = 0u; i < G_N_THETA; i++) {
                put(t != NULL ? t[i] : st.theta[0][i]);
            }
        }
#endif
        printf("\n");
    }
    return 0;
}

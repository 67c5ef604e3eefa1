/* The output stage's contract under any build flags (tests/test_c_flags.py): for a valid call
 * and for every argument entry set to NaN, +inf or -inf, and for finite extreme inputs, the
 * status is SBTWR_OK only with finite outputs, a non-finite input is always refused, and a
 * refused call leaves every output zero. Compiled without the library's flags. Prints
 * "cases=N failures=F ok=K numeric=M". */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sbtwr_drive.h"

#define N_ARGS 5

static const sbtwr_real P0[SBTWR_N_PARAMS] = {
    8.25e-3, 6.45e-3, 2.19e-3, 0.04, 0.0666, 4.65e-5, 2.37e-5, 0.9, 0.05, 0.1, 9.81, 3.8e-6, 30.0};
static const sbtwr_real M0[9] = {2.18, 0.01115, 0.01115, 0.0, 12.0, 3.0, 0.0, 0.0669, 0.05};

static int all_finite(const sbtwr_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite((double)v[i]))
            return 0;
    return 1;
}

static int all_zero(const sbtwr_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (v[i] != (sbtwr_real)0)
            return 0;
    return 1;
}

int main(void)
{
    sbtwr_real tau[2] = {0.3, -0.2}, w[2] = {5.0, -3.0}, p[SBTWR_N_PARAMS], m[9],
               drive[2] = {12.0, 1.0};
    sbtwr_real *args[N_ARGS] = {tau, w, p, m, drive};
    const int sizes[N_ARGS] = {2, 2, (int)SBTWR_N_PARAMS, 9, 2};
    const sbtwr_real big = sizeof(sbtwr_real) == 4 ? (sbtwr_real)3e38 : (sbtwr_real)1e300;
    const sbtwr_real bad_values[3] = {NAN, INFINITY, -INFINITY};
    int cases = 0, failures = 0, ok = 0, numeric = 0, a, k, j;
    memcpy(p, P0, sizeof p);
    memcpy(m, M0, sizeof m);
    for (a = -1; a < N_ARGS; ++a) {
        for (k = 0; k < (a < 0 ? 1 : sizes[a]); ++k) {
            for (j = 0; j < (a < 0 ? 3 : 5); ++j) {
                sbtwr_real V[2], duty[2], i_exp[2], tq[2], saved = 0;
                sbtwr_status st;
                int nonfinite_in = 0;
                if (a >= 0) {
                    saved = args[a][k];
                    if (j < 3) {
                        args[a][k] = bad_values[j];
                        nonfinite_in = 1;
                    } else {
                        args[a][k] = j == 3 ? big : -big;
                    }
                } else if (j > 0) {
                    tau[0] = j == 1 ? big : -big;
                }
                st = sbtwr_output_stage(tau, w, p, m, drive, V, duty, i_exp, tq);
                cases++;
                if (st == SBTWR_OK) {
                    ok++;
                    if (nonfinite_in || !all_finite(V, 2) || !all_finite(duty, 2) ||
                        !all_finite(i_exp, 2) || !all_finite(tq, 2)) {
                        failures++;
                        printf("FAIL: ok with a non-finite input or output (arg %d, entry %d, "
                               "case %d)\n", a, k, j);
                    }
                } else {
                    if (st == SBTWR_ERR_NUMERIC)
                        numeric++;
                    if (!all_zero(V, 2) || !all_zero(duty, 2) || !all_zero(i_exp, 2) ||
                        !all_zero(tq, 2)) {
                        failures++;
                        printf("FAIL: refused (%d) but outputs not zero (arg %d, entry %d)\n",
                               (int)st, a, k);
                    }
                }
                if (a >= 0)
                    args[a][k] = saved;
                else
                    tau[0] = (sbtwr_real)0.3;
            }
        }
    }
    if (sbtwr_output_stage(NULL, w, p, m, drive, tau, tau, tau, tau) != SBTWR_ERR_NULL) {
        failures++;
        printf("FAIL: NULL not refused\n");
    }
    printf("cases=%d failures=%d ok=%d numeric=%d\n", cases, failures, ok, numeric);
    return failures != 0;
}

/* A checked function's contract under any build flags (tests/test_c_flags.py), for any function
 * of a "checked" unit (sbtwr_drive.c, sbtwr_track.c): for a valid call and for every argument
 * entry set to NaN, +inf or -inf, and to finite extremes, the status is SBTWR_OK only with
 * finite outputs, a non-finite input is always refused, and a refused call leaves every output
 * zero; a NULL argument is SBTWR_ERR_NULL. Compiled without the library's flags. The function
 * and its arguments come from checked_config.h (written by the test from sbtwr_c.json):
 *   CHK_HEADER      the unit's header, as a string
 *   CHK_N_ARGS      its number of array arguments, CHK_N_OUTS of outputs
 *   CHK_SIZES       the arguments' sizes, CHK_OUT_SIZES the outputs'
 *   CHK_VALID       a valid call's argument entries, concatenated in argument order
 *   CHK_CALL(a, o)  the call on argument pointers a[] and output pointers o[]
 * Prints "cases=N failures=F ok=K numeric=M". */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "checked_config.h"
#include CHK_HEADER

#define CHK_MAX 256 /* entries of all arguments (and of all outputs) together */

static const int sizes[CHK_N_ARGS] = {CHK_SIZES};
static const int out_sizes[CHK_N_OUTS] = {CHK_OUT_SIZES};
static const double valid[] = {CHK_VALID};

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
    sbtwr_real in[CHK_MAX], out[CHK_MAX];
    sbtwr_real *args[CHK_N_ARGS], *outs[CHK_N_OUTS];
    const sbtwr_real big = sizeof(sbtwr_real) == 4 ? (sbtwr_real)3e38 : (sbtwr_real)1e300;
    const sbtwr_real bad_values[3] = {NAN, INFINITY, -INFINITY};
    int cases = 0, failures = 0, ok = 0, numeric = 0, a, k, j, n_in = 0, n_out = 0;
    for (a = 0; a < CHK_N_ARGS; ++a) {
        args[a] = in + n_in;
        n_in += sizes[a];
    }
    for (a = 0; a < CHK_N_OUTS; ++a) {
        outs[a] = out + n_out;
        n_out += out_sizes[a];
    }
    if (n_in > CHK_MAX || n_out > CHK_MAX || n_in != (int)(sizeof valid / sizeof valid[0])) {
        printf("FAIL: checked_config.h: %d argument entries, %d valid values\n", n_in,
               (int)(sizeof valid / sizeof valid[0]));
        return 2;
    }
    for (k = 0; k < n_in; ++k)
        in[k] = (sbtwr_real)valid[k];
    for (a = -1; a < CHK_N_ARGS; ++a) {
        for (k = 0; k < (a < 0 ? 1 : sizes[a]); ++k) {
            for (j = 0; j < (a < 0 ? 1 : 5); ++j) {
                sbtwr_real saved = 0;
                sbtwr_status st;
                int nonfinite_in = 0, finite_out = 1, zero_out = 1, i;
                if (a >= 0) {
                    saved = args[a][k];
                    if (j < 3) {
                        args[a][k] = bad_values[j];
                        nonfinite_in = 1;
                    } else {
                        args[a][k] = j == 3 ? big : -big;
                    }
                }
                for (i = 0; i < n_out; ++i)
                    out[i] = (sbtwr_real)1; /* a refusal must zero them */
                st = CHK_CALL(args, outs);
                cases++;
                for (i = 0; i < CHK_N_OUTS; ++i) {
                    finite_out = finite_out && all_finite(outs[i], out_sizes[i]);
                    zero_out = zero_out && all_zero(outs[i], out_sizes[i]);
                }
                if (st == SBTWR_OK) {
                    ok++;
                    if (nonfinite_in || !finite_out) {
                        failures++;
                        printf("FAIL: ok with a non-finite input or output (arg %d, entry %d, "
                               "case %d)\n", a, k, j);
                    }
                } else {
                    if (st == SBTWR_ERR_NUMERIC)
                        numeric++;
                    if (!zero_out) {
                        failures++;
                        printf("FAIL: refused (%d) but outputs not zero (arg %d, entry %d)\n",
                               (int)st, a, k);
                    }
                }
                if (a < 0 && st != SBTWR_OK) {
                    failures++;
                    printf("FAIL: the valid call was refused (%d)\n", (int)st);
                }
                if (a >= 0)
                    args[a][k] = saved;
            }
        }
    }
    args[0] = NULL;
    if (CHK_CALL(args, outs) != SBTWR_ERR_NULL) {
        failures++;
        printf("FAIL: NULL not refused\n");
    }
    printf("cases=%d failures=%d ok=%d numeric=%d\n", cases, failures, ok, numeric);
    return failures != 0;
}

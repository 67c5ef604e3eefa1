/* The re-entry guard (tests/test_c_reentry.py): an interrupt that calls a step on the state the
 * interrupted step is working on. The library is compiled with SBTWR_FENCE() and
 * SBTWR_BARRIER() defined as r_isr(), so the "interrupt" fires inside the step at every point
 * where the library orders its accesses (after the guard is taken, inside the publication of
 * an adaptive theta, before the guard is released) and runs one nested step there.
 * reentry_config.h names the unit: R_STATE, R_INIT(s), R_STEP(s), R_VALUE(s) (the current
 * theta or estimate, R_N_VALUE entries).
 * Every nested call must return SBTWR_ERR_BUSY, every outer step SBTWR_OK, and the state at the
 * end must equal that of a second state stepped as many times as steps succeeded, one after
 * another (a nested step that got through, or an outer step mixed with one, would not).
 * Prints "steps=<n> nested=<n> busy=<n> ok=<n> same=<0|1>"; exit status 1 on any failure. */
#include <stdio.h>
#include <string.h>

#include "sbtwr_controller.h"
#include "sbtwr_estimator.h"
#include "reentry_config.h"

#define N_STEPS 50

static R_STATE state;
static R_STATE replay;
static int armed = 0;
static int nested = 0, nested_busy = 0, nested_ok = 0;

/* The interrupt: one nested step on the state being stepped, where the library calls it. */
void r_isr(void)
{
    if (armed) {
        armed = 0; /* the nested step's own fences do not nest again */
        const sbtwr_status st = R_STEP(&state);
        nested++;
        nested_busy += (st == SBTWR_ERR_BUSY);
        nested_ok += (st == SBTWR_OK);
        armed = 1;
    }
}

int main(void)
{
    int ok = 0;
    int failed = 0;
    if ((R_INIT(&state) != SBTWR_OK) || (R_INIT(&replay) != SBTWR_OK)) {
        printf("init failed\n");
        return 1;
    }
    for (int k = 0; k < N_STEPS; k++) {
        armed = 1;
        const sbtwr_status st = R_STEP(&state);
        armed = 0;
        ok += (st == SBTWR_OK);
        failed += (st != SBTWR_OK);
    }
    for (int k = 0; k < ok + nested_ok; k++) {
        (void)R_STEP(&replay);
    }
    const int same = (memcmp(R_VALUE(&state), R_VALUE(&replay), R_N_VALUE * sizeof(sbtwr_real))
                      == 0);
    printf("steps=%d nested=%d busy=%d ok=%d same=%d\n", ok, nested, nested_busy, nested_ok,
           same);
    return ((failed == 0) && (nested >= N_STEPS) && (nested_busy == nested) && same) ? 0 : 1;
}

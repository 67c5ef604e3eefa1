/* The concurrency contract of an adaptive controller (tests/test_c_concurrency.py): one
 * thread runs steps (the control loop), another takes snapshots of theta with
 * <prefix>_copy_theta at the same time (a logging task, here on the other core). Every
 * snapshot must be a theta that init or some step produced: the stepping thread hashes theta
 * after each step (in its own context, where reading it is safe), and every snapshot's hash
 * must be among those. conc_config.h names the controller (K_STATE, K_INIT, K_STEP,
 * K_COPY_THETA, K_THETA, K_DEFAULT_GAINS, K_N_THETA, K_N_DIAG, K_DIAG_ARG).
 * Prints "steps=<n> snapshots=<n> distinct=<n> overlapping=<n> busy=<n> torn=<n>" (overlapping:
 * snapshots taken after a step published since the previous one, i.e. while steps ran); exit 1
 * if torn > 0. */
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sbtwr_controller.h"
#include "conc_config.h"

#define N_STEPS 400000 /* at most: the stepper stops once the reader has enough overlaps */
#define MAX_SNAPS 400000
#define OVERLAPS 3000

static K_STATE state;
static uint64_t produced[N_STEPS + 1];
static volatile int stop = 0;
static int n_steps = 0;
static uint64_t snaps[MAX_SNAPS];
static volatile int done = 0, reading = 0;
static long n_snaps = 0, n_busy = 0, n_seqs = 0, n_copies = 0;

static uint64_t hash(const sbtwr_real *v, size_t n)
{
    const unsigned char *b = (const unsigned char *)v;
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n * sizeof *v; i++) {
        h = (h ^ b[i]) * 1099511628211ull;
    }
    return h;
}

static void *stepper(void *arg)
{
    sbtwr_real x[7], ref[7] = {0, 0, 0, 0.5, 0, 0, 0}, u[2];
    sbtwr_real diag[K_N_DIAG > 0 ? K_N_DIAG : 1];
    (void)arg;
    while (!reading) {
    }
    for (int k = 0; (k < N_STEPS) && !stop; k++) {
        const double t = 1e-3 * (k % 20000);
        x[0] = (sbtwr_real)(0.5 * t - 0.1);
        x[1] = (sbtwr_real)(-0.3 + 0.1 * sin(t));
        x[2] = (sbtwr_real)(0.2 * sin(3.0 * t));
        x[3] = (sbtwr_real)(0.05 * sin(7.0 * t));
        x[4] = (sbtwr_real)(0.3 * cos(7.0 * t));
        x[5] = (sbtwr_real)(0.4 + 0.1 * sin(t));
        x[6] = (sbtwr_real)(0.2 * cos(3.0 * t));
        ref[0] = (sbtwr_real)(0.5 * t);
        if (K_STEP(&state, x, ref, u K_DIAG_ARG(diag)) != SBTWR_OK) {
            printf("step %d failed\n", k);
            exit(2);
        }
        produced[k + 1] = hash(K_THETA(&state), K_N_THETA);
        n_steps = k + 1;
    }
    done = 1;
    return NULL;
}

static int cmp(const void *a, const void *b)
{
    const uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

int main(void)
{
    static sbtwr_real snap[K_N_THETA];
    pthread_t t;
    if (K_INIT(sbtwr_table1_params, K_DEFAULT_GAINS, &state) != SBTWR_OK) {
        return 2;
    }
    produced[0] = hash(K_THETA(&state), K_N_THETA);
    if (pthread_create(&t, NULL, stepper, NULL) != 0) {
        return 2;
    }
    uint32_t last_seq = state.seq;
    reading = 1;
    while (!done && n_snaps < MAX_SNAPS && n_seqs < OVERLAPS) {
        const uint32_t seq = state.seq;
        const sbtwr_status s = K_COPY_THETA(&state, snap);
        if (s == SBTWR_OK) {
            /* a snapshot equal to the previous one is that value again: store the changes */
            const uint64_t h = hash(snap, K_N_THETA);
            n_copies++;
            if ((n_snaps == 0) || (h != snaps[n_snaps - 1])) {
                snaps[n_snaps++] = h;
            }
            n_seqs += (seq != last_seq); /* steps published since the last snapshot */
            last_seq = seq;
        } else if (s == SBTWR_ERR_BUSY) {
            n_busy++;
        } else {
            printf("copy_theta returned %d\n", (int)s);
            return 2;
        }
    }
    stop = 1;
    pthread_join(t, NULL);
    qsort(produced, (size_t)n_steps + 1u, sizeof produced[0], cmp);
    long torn = 0, distinct = 0;
    qsort(snaps, (size_t)n_snaps, sizeof snaps[0], cmp);
    for (long i = 0; i < n_snaps; i++) {
        if (i == 0 || snaps[i] != snaps[i - 1]) {
            distinct++;
        }
        if (bsearch(&snaps[i], produced, (size_t)n_steps + 1u, sizeof produced[0], cmp) == NULL) {
            torn++;
        }
    }
    printf("steps=%d snapshots=%ld distinct=%ld overlapping=%ld busy=%ld torn=%ld\n", n_steps,
           n_copies, distinct, n_seqs, n_busy, torn);
    return torn != 0;
}

/* pil_libm.c - the C library functions the generated float C calls (tanhf in the output
 * stage; sinf, cosf, expf outside the range of the library's own inline versions; floorf and
 * sqrtf are exact by definition), evaluated on the same float inputs by newlib (on the
 * emulated Cortex-M4F) and by the host's libm (glibc), for bench/pil_libm.py. The inputs:
 * every STRIDE-th float between two bit patterns, both signs. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#ifndef LIBM_STRIDE
#define LIBM_STRIDE 997u
#endif

typedef float (*fn_t)(float);

/* {function, first bit pattern, last bit pattern} */
static const struct { fn_t f; uint32_t lo, hi; } table[] = {
    {tanhf, 0x33800000u, 0x41200000u}, /* 6e-8 .. 10 (beyond 9.01 tanhf is 1) */
    {sinf, 0x43480000u, 0x47c35000u},  /* 200 .. 1e5 */
    {cosf, 0x43480000u, 0x47c35000u},
    {expf, 0x3f800000u, 0x42b20000u},  /* 1 .. 89 (expf(-x) on the negative side) */
};

static float from_bits(uint32_t b)
{
    float v;
    memcpy(&v, &b, sizeof v);
    return v;
}

/* Writes the results of function i into out (NULL: only counts); returns their number. */
uint32_t libm_eval(uint32_t i, uint32_t *out)
{
    uint32_t n = 0, b, s;
    for (s = 0; s < 2u; ++s)
        for (b = table[i].lo; b <= table[i].hi; b += LIBM_STRIDE) {
            if (out) {
                float r = table[i].f(from_bits(b | (s << 31)));
                memcpy(&out[n], &r, sizeof r);
            }
            ++n;
        }
    return n;
}

uint32_t libm_functions(void) { return (uint32_t)(sizeof table / sizeof table[0]); }

#ifdef __arm__
#include "pil_semihost.h"

static uint32_t chunk[1u << 19]; /* 2 MB of the 16 MB PSRAM */

int main(void)
{
    const int32_t fd = pil_sh_open("libm.out", 5u); /* "wb" */
    uint32_t i;
    if (fd < 0)
        return 2;
    for (i = 0; i < libm_functions(); ++i) {
        uint32_t n = libm_eval(i, NULL);
        if (n > sizeof chunk / sizeof chunk[0])
            return 3;
        (void)libm_eval(i, chunk);
        if (pil_sh_transfer(PIL_SYS_WRITE, fd, chunk, n * 4u) != 0)
            return 4;
    }
    return 0;
}
#endif

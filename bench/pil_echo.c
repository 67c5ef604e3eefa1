/* pil_echo.c - the PIL exchange alone, for bench/pil_transport.py: the firmware echoes
 * fixed-size blocks back to the host, over semihosting FIFOs (PIL_ECHO_UART undefined: what
 * sbtwr pil uses) or over the CMSDK APB UART0 of the MPS2 AN386 (-serial chardev), polling
 * its status register. It counts the polls spent waiting (UART) and reports them in the last
 * block, so the bench shows how much virtual time the wait costs. */
#include <stdint.h>
#include <string.h>

#ifndef PIL_ECHO_BLOCK
#define PIL_ECHO_BLOCK 128
#endif
#ifndef PIL_ECHO_N
#define PIL_ECHO_N 2000
#endif

static uint8_t buf[PIL_ECHO_BLOCK];

#ifdef PIL_ECHO_UART
#define UART_DATA (*(volatile uint32_t *)0x40004000u)
#define UART_STATE (*(volatile uint32_t *)0x40004004u)
#define UART_CTRL (*(volatile uint32_t *)0x40004008u)
#define UART_BAUDDIV (*(volatile uint32_t *)0x40004010u)

static uint32_t polls;

static void xfer_in(uint8_t *p, uint32_t n)
{
    while (n--) {
        while (!(UART_STATE & 2u)) /* RX buffer full */
            polls++;
        *p++ = (uint8_t)UART_DATA;
    }
}

static void xfer_out(const uint8_t *p, uint32_t n)
{
    while (n--) {
        while (UART_STATE & 1u) /* TX buffer full */
            ;
        UART_DATA = *p++;
    }
}

int main(void)
{
    uint32_t k;
    UART_BAUDDIV = 16u;
    UART_CTRL = 3u; /* TX and RX enable */
    for (k = 0; k < PIL_ECHO_N; ++k) {
        xfer_in(buf, sizeof buf);
        if (k + 1u == PIL_ECHO_N)
            memcpy(buf, &polls, sizeof polls);
        xfer_out(buf, sizeof buf);
    }
    return 0;
}
#else
#include "pil_semihost.h"

int main(void)
{
    uint32_t k, zero = 0u;
    const int32_t fin = pil_sh_open("pil.in", 1u), fout = pil_sh_open("pil.out", 5u);
    for (k = 0; k < PIL_ECHO_N; ++k) {
        if (pil_sh_transfer(PIL_SYS_READ, fin, buf, sizeof buf) != 0)
            return 2;
        if (k + 1u == PIL_ECHO_N)
            memcpy(buf, &zero, sizeof zero); /* no polling: the read blocks */
        if (pil_sh_transfer(PIL_SYS_WRITE, fout, buf, sizeof buf) != 0)
            return 3;
    }
    return 0;
}
#endif

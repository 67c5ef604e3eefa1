/* pil_main.c - the processor-in-the-loop firmware's main (Cortex-M4F, qemu-system-arm -M
 * mps2-an386, -icount): a 1 kHz SysTick paces the control periods; in each the firmware reads
 * that period's samples from the host and writes its outputs back, over two host files the
 * host bridge created as FIFOs (semihosting SYS_OPEN/READ/WRITE: a read blocks the emulated
 * CPU without advancing its virtual clock, so the exchange costs the firmware no time and the
 * two sides run in lockstep). The stack is painted at start; the final report gives its
 * high-water mark. Sources: pil_app.c (the application), startup.c (vectors, reset). */
#include <stdint.h>
#include <string.h>

#include "pil_app.h"
#include "pil_semihost.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define PIL_SYSCLK_HZ 25000000u /* the MPS2 AN386's SYSCLK, SysTick's clock source */
#define PIL_PAINT 0xA5A5A5A5u

extern uint32_t __StackLimit, __StackTop;

static volatile uint32_t ticks;
static uint32_t period_start;

void SysTick_Handler(void) { ticks++; }

/* Markers for the instruction counter (sbtwr_icount.c, marks=): noipa keeps GCC from
 * inlining, cloning or merging the identical bodies. */
#define PIL_MARK(name) \
    __attribute__((noipa)) void name(void) { __asm__ volatile("" ::: "memory"); }
PIL_MARK(pil_mark_begin)
PIL_MARK(pil_mark_est)
PIL_MARK(pil_mark_ctl)
PIL_MARK(pil_mark_stage)
PIL_MARK(pil_mark_end)

uint32_t pil_ticks_since_begin(void) { return ticks - period_start; }

void pil_burn(uint32_t instructions)
{
    uint32_t n = instructions / 2u + 1u; /* two instructions per iteration */
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
}

static uint32_t stack_high_water(void)
{
    const uint32_t *w = &__StackLimit;
    while (w < &__StackTop && *w == PIL_PAINT)
        ++w;
    return (uint32_t)((uintptr_t)&__StackTop - (uintptr_t)w);
}

static void paint_stack(void)
{
    uint32_t here;
    volatile uint32_t *w = &__StackLimit;
    while ((uintptr_t)w + 256u < (uintptr_t)&here) /* leave this frame alone */
        *w++ = PIL_PAINT;
}

typedef struct {
    uint32_t magic, stack_bytes, stack_size, periods, missed_ticks;
    int32_t init_status;
} pil_report;

static pil_init_block init;
static pil_sample in;
static pil_output out;

int main(void)
{
    pil_report rep;
    uint32_t seen;
    const int32_t fin = pil_sh_open("pil.in", 1u), fout = pil_sh_open("pil.out", 5u); /* rb, wb */
    memset(&rep, 0, sizeof rep);
    rep.magic = PIL_MAGIC;
    rep.stack_size = (uint32_t)((uintptr_t)&__StackTop - (uintptr_t)&__StackLimit);
    if (fin < 0 || fout < 0 || pil_sh_transfer(PIL_SYS_READ, fin, &init, sizeof init) != 0)
        return 2;
    paint_stack();
    rep.init_status = pil_app_init(&init);
    if (pil_sh_transfer(PIL_SYS_WRITE, fout, &rep, sizeof rep) != 0 || rep.init_status != 0)
        return 3;
    SYST_RVR = PIL_SYSCLK_HZ / 1000u - 1u;
    SYST_CVR = 0u;
    SYST_CSR = 7u; /* processor clock, interrupt, enable */
    seen = ticks;
    for (;;) {
        while (ticks == seen)
            __asm__ volatile("wfi");
        rep.missed_ticks += ticks - seen - 1u;
        seen = ticks;
        if (pil_sh_transfer(PIL_SYS_READ, fin, &in, sizeof in) != 0)
            return 4;
        if (in.flags & PIL_STOP)
            break;
        period_start = ticks;
        (void)pil_app_period(&in, &out);
        rep.periods++;
        if (pil_sh_transfer(PIL_SYS_WRITE, fout, &out, sizeof out) != 0)
            return 5;
    }
    rep.stack_bytes = stack_high_water();
    return pil_sh_transfer(PIL_SYS_WRITE, fout, &rep, sizeof rep) == 0 ? 0 : 6;
}

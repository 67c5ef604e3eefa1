/*
 * startup.c - vector table and reset code for Cortex-M4F firmware run under
 * `qemu-system-arm -M mps2-an386` with semihosting (newlib + librdimon).
 *
 * Link with: -nostartfiles --specs=rdimon.specs -T mps2_an386.ld
 * (newlib's crt0 is not used; this file does its job.)
 *
 * Reset sequence: enable the FPU -> copy .data -> zero .bss -> open the
 * semihosting stdio handles -> run constructors -> exit(main()).
 * exit() ends in a semihosting SYS_EXIT_EXTENDED call, so QEMU terminates
 * with main's return value as its own exit status.
 *
 * Any exception without a handler prints "sbtwr: unhandled exception N" on
 * the semihosting console and makes QEMU exit with status 128 + N
 * (e.g. 131 for a HardFault), instead of hanging until a timeout.
 */
#include <stdint.h>
#include <stdlib.h>

extern uint32_t __data_load__, __data_start__, __data_end__;
extern uint32_t __bss_start__, __bss_end__;
extern uint32_t __StackTop;

extern int main(void);
extern void initialise_monitor_handles(void); /* librdimon: opens :tt for stdin/stdout/stderr */
extern void __libc_init_array(void);

void Reset_Handler(void);
void Default_Handler(void);

/* Weak aliases: firmware may define any of these to override the default. */
void NMI_Handler(void) __attribute__((weak, alias("Default_Handler")));
void HardFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void MemManage_Handler(void) __attribute__((weak, alias("Default_Handler")));
void BusFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void UsageFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void SVC_Handler(void) __attribute__((weak, alias("Default_Handler")));
void DebugMon_Handler(void) __attribute__((weak, alias("Default_Handler")));
void PendSV_Handler(void) __attribute__((weak, alias("Default_Handler")));
void SysTick_Handler(void) __attribute__((weak, alias("Default_Handler")));

/* Entry 0 is a data address, the rest are handlers: a union keeps this ISO C. */
typedef union {
    uint32_t *stack_top;
    void (*handler)(void);
} vector_t;

/* Only the 16 system exceptions: the harness never enables a peripheral IRQ. */
__attribute__((section(".vectors"), used))
const vector_t sbtwr_vectors[16] = {
    {.stack_top = &__StackTop}, /* initial MSP: top of PSRAM */
    {.handler = Reset_Handler},
    {.handler = NMI_Handler},
    {.handler = HardFault_Handler},
    {.handler = MemManage_Handler},
    {.handler = BusFault_Handler},
    {.handler = UsageFault_Handler},
    {0}, {0}, {0}, {0}, /* reserved */
    {.handler = SVC_Handler},
    {.handler = DebugMon_Handler},
    {0}, /* reserved */
    {.handler = PendSV_Handler},
    {.handler = SysTick_Handler},
};

/* newlib's __libc_init_array/__libc_fini_array call these (normally from crti.o). */
void _init(void) {}
void _fini(void) {}

/* Everything after the FPU enable lives here, so no FP instruction can precede it. */
__attribute__((noinline, noreturn)) static void sbtwr_c_start(void)
{
    const uint32_t *src = &__data_load__;
    uint32_t *dst = &__data_start__;
    while (dst < &__data_end__) {
        *dst++ = *src++;
    }
    for (dst = &__bss_start__; dst < &__bss_end__; ) {
        *dst++ = 0u;
    }
    initialise_monitor_handles();
    __libc_init_array();
    exit(main());
}

void Reset_Handler(void)
{
    /* CPACR: full access to CP10+CP11 (bits 20-23); an FP instruction before this faults. */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    sbtwr_c_start();
}

/* Raw semihosting call (BKPT 0xAB), usable even when the C library state is broken. */
static uint32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void Default_Handler(void)
{
    static char msg[] = "sbtwr: unhandled exception ???\n";
    uint32_t ipsr;
    __asm__ volatile("mrs %0, ipsr" : "=r"(ipsr));
    ipsr &= 0x1FFu;
    msg[27] = (char)('0' + (ipsr / 100u) % 10u);
    msg[28] = (char)('0' + (ipsr / 10u) % 10u);
    msg[29] = (char)('0' + ipsr % 10u);
    semihost(0x04u, msg); /* SYS_WRITE0 */
    /* SYS_EXIT_EXTENDED {ADP_Stopped_ApplicationExit, status}: QEMU exits with status. */
    const uint32_t block[2] = {0x20026u, 128u + ipsr};
    for (;;) {
        semihost(0x20u, block);
    }
}

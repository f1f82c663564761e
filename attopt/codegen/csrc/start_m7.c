/* start_m7.c -- bare-metal start-up of the test driver for QEMU's mps2-an500 machine
 * (Cortex-M7, qemu-system-arm): vector table, .data/.bss set-up, FPU enable, output through
 * semihosting (BKPT 0xAB: SYS_OPEN ":tt", SYS_WRITE), exit through SYS_EXIT, and a step counter
 * from SysTick (processor clock; under -icount shift=0 QEMU advances 1 ns per instruction, the
 * 25 MHz SysTick one tick per 40 instructions).  Test harness only, not flight code. */
#include <stdint.h>
#include "at_io.h"
extern uint32_t _estack, _sidata, _sdata, _edata, _sbss, _ebss;
int main(void);
void Reset_Handler(void);
static void Default_Handler(void) { for (;;) { } }
__attribute__((section(".isr_vector"), used))
static void (*const vectors[16])(void) = {
    (void (*)(void))(&_estack), Reset_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, 0, 0, 0, 0, Default_Handler,
    Default_Handler, 0, Default_Handler, Default_Handler};

static int semihost(int op, void *arg)
{
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static int tt_handle = -1;

void at_write(const char *s, int len)
{
    uint32_t args[3];
    if (tt_handle < 0) {               /* SYS_OPEN ":tt" for writing: the console */
        static const char tt[] = ":tt";
        args[0] = (uint32_t)tt;
        args[1] = 4;
        args[2] = 3;
        tt_handle = semihost(0x01, args);
    }
    args[0] = (uint32_t)tt_handle;
    args[1] = (uint32_t)s;
    args[2] = (uint32_t)len;
    (void)semihost(0x05, args);       /* SYS_WRITE */
}

/* instructions since the first call (SysTick, 24-bit down counter, differences mod 2^24) */
unsigned long at_counter(void)
{
    volatile uint32_t *syst = (volatile uint32_t *)0xE000E010u;
    static uint32_t last = 0, started = 0;
    static unsigned long total = 0;
    uint32_t now;
    if (!started) {
        syst[1] = 0x00FFFFFFu;         /* RVR */
        syst[2] = 0;                   /* CVR */
        syst[0] = 5u;                  /* enable, processor clock, no interrupt */
        started = 1;
        last = syst[2];
        return 0;
    }
    now = syst[2];
    total += (unsigned long)((last - now) & 0x00FFFFFFu) * 40ul;
    last = now;
    return total;
}

void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst = &_sdata;
    volatile uint32_t *cpacr = (volatile uint32_t *)0xE000ED88u;
    while (dst < &_edata) *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss;) *dst++ = 0;
    *cpacr |= (0xFu << 20);    /* CP10, CP11 full access: the FPU */
    __asm__ volatile("dsb\n isb");
    {
        const int rc = main();
        uint32_t args[2];
        args[0] = 0x20026;      /* ADP_Stopped_ApplicationExit */
        args[1] = (uint32_t)rc;
        (void)semihost(0x18, args);
    }
    for (;;) { }
}

/* io_qemu.c -- freestanding start-up and output for running the Cortex-M7 object code under
 * qemu-arm (user mode): Linux EABI system calls write (4) and exit (1) through "svc 0".  Test
 * harness only: the flight code itself never calls it. */
#include "at_io.h"

int main(void);
void _start(void);

static long at_syscall3(long n, long a, long b, long c)
{
    register long r0 __asm__("r0") = a;
    register long r1 __asm__("r1") = b;
    register long r2 __asm__("r2") = c;
    register long r7 __asm__("r7") = n;
    __asm__ volatile("svc 0" : "+r"(r0) : "r"(r1), "r"(r2), "r"(r7) : "memory");
    return r0;
}

void at_write(const char *s, int len)
{
    (void)at_syscall3(4, 1, (long)s, (long)len);
}

void _start(void)
{
    const int rc = main();
    (void)at_syscall3(1, rc, 0, 0);
    for (;;) {
    }
}

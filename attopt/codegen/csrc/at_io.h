/* at_io.h -- output of the test driver: one function the platform provides (io_host.c writes
 * to stdout with stdio; io_qemu.c issues the Linux write/exit system calls for the Cortex-M7
 * build run under qemu-arm). */
#ifndef AT_IO_H
#define AT_IO_H

void at_write(const char *s, int len);

#endif

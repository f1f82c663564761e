/* io_host.c -- at_write for a hosted build (stdio). */
#include <stdio.h>

#include "at_io.h"

void at_write(const char *s, int len)
{
    (void)fwrite(s, 1, (size_t)len, stdout);
}

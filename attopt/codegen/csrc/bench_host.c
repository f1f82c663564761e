/* bench_host.c -- wall time of the generated NMPC step over the closed loop of the driver
 * (host only: POSIX clock_gettime).  Prints one line per step: "step <k> <ns> <status>", then
 * the same for the allocator when present ("alloc <ns>"). */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "attopt_flight.h"

static long now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long)ts.tv_sec * 1000000000L + ts.tv_nsec;
}

/* CPU time of this thread: excludes the time the (shared) machine ran other processes */
static long cpu_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (long)ts.tv_sec * 1000000000L + ts.tv_nsec;
}

int main(void)
{
#ifdef ATTOPT_HAS_NMPC
    {
        static at_real x[NMPC_NX], xn[NMPC_NX], u[NMPC_NU];
        nmpc_output out;
        int k, rep;
        for (rep = 0; rep < 3; ++rep) {
            attopt_nmpc_initial_state(x);
            nmpc_reset();
            for (k = 0; k < ATTOPT_NMPC_DRIVER_STEPS; ++k) {
                const long c0 = cpu_ns(), t0 = now_ns();
                const int rc = nmpc_step((at_real)k * NMPC_DT, x, u, &out);
                const long t1 = now_ns(), c1 = cpu_ns();
                printf("step %d %ld %d %d %ld\n", k, t1 - t0, rc, out.qp_iterations, c1 - c0);
                attopt_nmpc_plant(x, u, xn);
                memcpy(x, xn, sizeof x);
            }
        }
    }
#endif
#ifdef ATTOPT_HAS_ALLOC
    {
        at_real T[3], u[ALLOC_NMAX], a[3], h[ALLOC_NMAX], w[3] = {0, 0, 0};
        alloc_info info;
        unsigned s = 12345u;
        int k, i;
        for (k = 0; k < 10000; ++k) {
            long t0, t1;
            for (i = 0; i < 3; ++i) {
                s = s * 1103515245u + 12345u;
                T[i] = (at_real)(((double)(s >> 8) / 16777216.0) * 0.5 - 0.25);
            }
            for (i = 0; i < ATTOPT_ALLOC_CONFIG.n; ++i) h[i] = 0;
            t0 = now_ns();
            (void)alloc_wheels(&ATTOPT_ALLOC_CONFIG, T, h, w, u, a, &info);
            t1 = now_ns();
            printf("alloc %ld %d\n", t1 - t0, info.status);
            (void)i;
        }
    }
#endif
#ifdef ATTOPT_HAS_MEKF
    {
        static mekf_state st;
        static mekf_sensor_stats ss;
        const at_real q0[4] = {0, 0, 0, 1}, w[3] = {1e-3, -2e-3, 5e-4};
        at_real R[9] = {1e-10, 0, 0, 0, 1e-10, 0, 0, 0, 1e-10}, nis, y[3];
        int k;
        attopt_mekf_init(&st, q0);
        memset(&ss, 0, sizeof ss);
        for (k = 0; k < 10000; ++k) {
            long t0 = now_ns(), t1;
            (void)mekf_propagate(&st, &ATTOPT_MEKF_CONFIG, w, 0.1);
            t1 = now_ns();
            printf("mekf_propagate %ld\n", t1 - t0);
            if (k % 10 == 9) {
                t0 = now_ns();
                (void)mekf_update_quaternion(&st, &ATTOPT_MEKF_CONFIG, &ss, st.q, R, &nis, y);
                t1 = now_ns();
                printf("mekf_update %ld\n", t1 - t0);
            }
        }
    }
#endif
    return 0;
}

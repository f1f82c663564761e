/* driver.c -- test driver of the generated flight code.
 *
 * Runs every generated component on a deterministic input stream (xorshift pseudo-random numbers,
 * no libc beyond libm) plus a fuzz of bad inputs (NaN, +-inf, huge, denormal), and prints each
 * result as the hexadecimal bit pattern of the number, one record per line, so that two builds
 * (x86-64, Cortex-M7 under QEMU) can be compared bit for bit.  The last line is "end <status>":
 * 0 when no output was non-finite where a finite one was promised.
 */
#include <stdint.h>
#include <string.h>

#include "at_io.h"
#include "attopt_flight.h"


static int failures = 0;

#ifdef ATTOPT_STEP_COUNTER
unsigned long at_counter(void);   /* start_m7.c: instructions counted by QEMU's -icount */
#endif

#if defined(ATTOPT_HAS_MEKF) || defined(ATTOPT_HAS_ALLOC)
static uint32_t rng_state = 2463534242u;

static uint32_t xorshift32(void)
{
    uint32_t x = rng_state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    rng_state = x;
    return x;
}

/* uniform in [a, b) */
static at_real uni(at_real a, at_real b)
{
    return a + (b - a) * (at_real)((double)xorshift32() / 4294967296.0);
}

#endif

static void put_str(const char *s)
{
    at_write(s, (int)strlen(s));
}

static void put_hex(at_real v)
{
    char buf[20];
    int i, nd = (int)(2 * sizeof(at_real));
#ifdef ATTOPT_FLOAT
    uint32_t bits;
#else
    uint64_t bits;
#endif
    memcpy(&bits, &v, sizeof bits);
    buf[0] = ' ';
    for (i = 0; i < nd; ++i) {
        const int d = (int)((bits >> (4 * (nd - 1 - i))) & 0xF);
        buf[1 + i] = (char)(d < 10 ? '0' + d : 'a' + d - 10);
    }
    at_write(buf, nd + 1);
}

static void put_int(long v)
{
    char buf[24];
    int i = 23, neg = v < 0;
    unsigned long u = neg ? (unsigned long)(-v) : (unsigned long)v;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + (int)(u % 10u));
        u /= 10u;
    } while (u != 0u && i > 1);
    if (neg) buf[--i] = '-';
    buf[--i] = ' ';
    put_str(buf + i);
}

static void put_vec(const char *name, const at_real *v, int n)
{
    int i;
    put_str(name);
    for (i = 0; i < n; ++i) put_hex(v[i]);
    put_str("\n");
}

static void check_finite(const at_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!AT_ISFINITE(v[i])) failures += 1;
}

/* bad values of the fuzz */
static at_real fuzz_value(int k)
{
    switch (k % 6) {
    case 0: return (at_real)NAN;
    case 1: return (at_real)INFINITY;
    case 2: return -(at_real)INFINITY;
    case 3: return AT_LIT(1e30);
#ifdef ATTOPT_FLOAT
    case 4: return AT_LIT(1e-40);
#else
    case 4: return AT_LIT(5e-324);
#endif
    default: return AT_LIT(-3e38);
    }
}

#ifdef ATTOPT_HAS_MEKF
static void run_mekf(void)
{
    static mekf_state s;
    static mekf_sensor_stats st;
    const at_real q0[4] = {AT_LIT(0.0), AT_LIT(0.0), AT_LIT(0.0), AT_LIT(1.0)};
    at_real w[3], qm[4], R[9], nis, innov[3], n;
    int k, rc;
    attopt_mekf_init(&s, q0);
    memset(&st, 0, sizeof st);
    memset(R, 0, sizeof R);
    R[0] = R[4] = R[8] = AT_LIT(1e-8);
    for (k = 0; k < 2000; ++k) {
        w[0] = AT_LIT(1e-3) + uni(AT_LIT(-1e-4), AT_LIT(1e-4));
        w[1] = AT_LIT(-2e-3) + uni(AT_LIT(-1e-4), AT_LIT(1e-4));
        w[2] = AT_LIT(5e-4) + uni(AT_LIT(-1e-4), AT_LIT(1e-4));
        if (k % 97 == 13) w[k % 3] = fuzz_value(k);
        rc = mekf_propagate(&s, &ATTOPT_MEKF_CONFIG, w, AT_LIT(0.1));
        if (k % 10 == 9) {
            qm[0] = s.q[0] + uni(AT_LIT(-1e-4), AT_LIT(1e-4));
            qm[1] = s.q[1] + uni(AT_LIT(-1e-4), AT_LIT(1e-4));
            qm[2] = s.q[2] + uni(AT_LIT(-1e-4), AT_LIT(1e-4));
            qm[3] = s.q[3];
            n = AT_SQRT(qm[0] * qm[0] + qm[1] * qm[1] + qm[2] * qm[2] + qm[3] * qm[3]);
            qm[0] /= n; qm[1] /= n; qm[2] /= n; qm[3] /= n;
            if (k % 130 == 49) qm[k % 4] = fuzz_value(k);
            rc = mekf_update_quaternion(&s, &ATTOPT_MEKF_CONFIG, &st, qm, R, &nis, innov);
        }
        if (k % 7 == 3) {
            at_real b[3], r[3];
            b[0] = uni(AT_LIT(-1.0), AT_LIT(1.0)); b[1] = uni(AT_LIT(-1.0), AT_LIT(1.0));
            b[2] = uni(AT_LIT(-1.0), AT_LIT(1.0));
            r[0] = b[0]; r[1] = b[1]; r[2] = b[2];
            if (k % 91 == 3) b[k % 3] = fuzz_value(k);
            rc = mekf_update_vector(&s, &ATTOPT_MEKF_CONFIG, &st, b, r, AT_LIT(1e-3), &nis,
                                    innov);
        }
        (void)rc;
        check_finite(s.q, 4);
        check_finite(s.P, 36);
        if (k % 200 == 199) put_vec("mekf_q", s.q, 4);
    }
    put_vec("mekf_bias", s.bias, 3);
    put_vec("mekf_P", s.P, 36);
    put_str("mekf_counts");
    put_int(st.accepted);
    put_int(st.rejected);
    put_int(st.missing);
    put_int(st.resets);
    put_int(s.gyro_missing);
    put_str("\n");
}
#endif

#ifdef ATTOPT_HAS_ALLOC
static void run_alloc(void)
{
    at_real T[3], h[ALLOC_NMAX], w[3], u[ALLOC_NMAX], a[3], acc[ALLOC_NMAX];
    alloc_info info;
    int k, i;
    const int n = ATTOPT_ALLOC_CONFIG.n;
#ifdef ATTOPT_STEP_COUNTER
    unsigned long count_sum = 0, count_max = 0;
#endif
    for (i = 0; i < n; ++i) acc[i] = AT_LIT(0.0);
    for (k = 0; k < 2000; ++k) {
        T[0] = uni(AT_LIT(-0.25), AT_LIT(0.25));
        T[1] = uni(AT_LIT(-0.25), AT_LIT(0.25));
        T[2] = uni(AT_LIT(-0.25), AT_LIT(0.25));
        for (i = 0; i < n; ++i) h[i] = uni(AT_LIT(-2.1), AT_LIT(2.1));
        w[0] = uni(AT_LIT(-0.05), AT_LIT(0.05));
        w[1] = uni(AT_LIT(-0.05), AT_LIT(0.05));
        w[2] = uni(AT_LIT(-0.05), AT_LIT(0.05));
        if (k % 53 == 7) T[k % 3] = fuzz_value(k);
        if (k % 71 == 5) h[k % n] = fuzz_value(k);
#ifdef ATTOPT_STEP_COUNTER
        {
            const unsigned long c0 = at_counter();
            (void)alloc_wheels(&ATTOPT_ALLOC_CONFIG, T, (k & 1) ? h : 0, (k & 1) ? w : 0, u, a,
                               &info);
            const unsigned long dc = at_counter() - c0;
            count_sum += dc;
            if (dc > count_max) count_max = dc;
        }
#else
        (void)alloc_wheels(&ATTOPT_ALLOC_CONFIG, T, (k & 1) ? h : 0, (k & 1) ? w : 0, u, a,
                           &info);
#endif
        check_finite(u, n);
        for (i = 0; i < n; ++i) acc[i] += u[i];
        if (k % 250 == 0) {
            put_vec("alloc_u", u, n);
            put_str("alloc_status");
            put_int(info.status);
            put_str("\n");
        }
    }
    put_vec("alloc_sum", acc, n);
#ifdef ATTOPT_STEP_COUNTER
    put_str("alloc_count");
    put_int((long)(count_sum / 2000ul));
    put_int((long)count_max);
    put_str("\n");
#endif
}
#endif

#ifdef ATTOPT_HAS_NMPC
static void run_nmpc(void)
{
    static at_real x[NMPC_NX], xn[NMPC_NX], u[NMPC_NU];
    nmpc_output out;
    int k, rc;
    attopt_nmpc_initial_state(x);
    nmpc_reset();
    for (k = 0; k < ATTOPT_NMPC_DRIVER_STEPS; ++k) {
#ifdef ATTOPT_STEP_COUNTER
        {
            const unsigned long c0 = at_counter();
            rc = nmpc_step((at_real)k * (at_real)NMPC_DT, x, u, &out);
            put_str("nmpc_count");
            put_int((long)(at_counter() - c0));
            put_str("\n");
        }
#else
        rc = nmpc_step((at_real)k * (at_real)NMPC_DT, x, u, &out);
#endif
        put_vec("nmpc_u", u, NMPC_NU);
        put_str("nmpc_status");
        put_int(rc);
        put_int(out.qp_iterations);
        put_str("\n");
        check_finite(u, NMPC_NU);
        attopt_nmpc_plant(x, u, xn);
        memcpy(x, xn, sizeof x);
    }
    put_vec("nmpc_x", x, NMPC_NX);
    /* fuzz: bad states must give a finite, clipped command and an error status */
    for (k = 0; k < 12; ++k) {
        at_real xb[NMPC_NX];
        memcpy(xb, x, sizeof xb);
        xb[k % NMPC_NX] = fuzz_value(k);
        if (k >= 6) xb[3] = AT_LIT(2.0); /* non-unit quaternion */
        rc = nmpc_step(AT_LIT(60.0), xb, u, &out);
        check_finite(u, NMPC_NU);
        put_str("nmpc_fuzz");
        put_int(rc);
        put_str("\n");
    }
}
#endif

int main(void)
{
#ifdef ATTOPT_HAS_MEKF
    run_mekf();
#endif
#ifdef ATTOPT_HAS_ALLOC
    run_alloc();
#endif
#ifdef ATTOPT_HAS_NMPC
    run_nmpc();
#endif
    put_str("end");
    put_int(failures);
    put_str("\n");
    return failures == 0 ? 0 : 1;
}

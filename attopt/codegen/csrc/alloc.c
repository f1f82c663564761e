/* alloc.c -- wheel torque allocation (see alloc.h).  Workspaces are static (one allocator call
 * at a time: not reentrant), every loop is bounded by the number of wheels or facets. */
#include "alloc.h"

#include "aqp.h"

static at_real al_work[AQP_WORK_SIZE(ALLOC_NMAX, 3, 0)];
static int al_iwork[AQP_IWORK_SIZE(ALLOC_NMAX, 3, 0)];
static at_real al_H[ALLOC_NMAX * ALLOC_NMAX];

static at_real amin(at_real a, at_real b) { return a < b ? a : b; }
static at_real amax(at_real a, at_real b) { return a > b ? a : b; }

void alloc_wheel_limits(const alloc_config *c, const at_real *h_w, const at_real *omega_B,
                        at_real *lo, at_real *hi)
{
    int i, j;
    for (i = 0; i < c->n; ++i) {
        lo[i] = -c->tmax[i];
        hi[i] = c->tmax[i];
        if (h_w == 0) continue;
        if (c->speed_limited) {
            /* relative wheel speed h / I_s - a_i . omega, with a_i = -M(:, i) */
            at_real ws = h_w[i] / c->spin_inertia[i], dot = AT_LIT(0.0);
            if (omega_B != 0) {
                for (j = 0; j < 3; ++j) dot += omega_B[j] * (-c->M[j * c->n + i]);
            }
            ws -= dot;
            hi[i] = amin(hi[i], amax(c->emf_gain[i] * (c->sat_speed - ws), AT_LIT(0.0)));
            lo[i] = amax(lo[i], amin(-c->emf_gain[i] * (c->sat_speed + ws), AT_LIT(0.0)));
        }
        if (c->dt > AT_LIT(0.0)) {
            hi[i] = amin(hi[i], amax((c->hmax[i] - h_w[i]) / c->dt, AT_LIT(0.0)));
            lo[i] = amax(lo[i], amin((-c->hmax[i] - h_w[i]) / c->dt, AT_LIT(0.0)));
        }
    }
    for (i = 0; i < c->n; ++i) {
        lo[i] = amin(lo[i], AT_LIT(0.0));
        hi[i] = amax(hi[i], AT_LIT(0.0));
    }
}

static void apply_M(const alloc_config *c, const at_real *u, at_real a[3])
{
    int j, i;
    for (j = 0; j < 3; ++j) {
        at_real v = AT_LIT(0.0);
        for (i = 0; i < c->n; ++i) v += c->M[j * c->n + i] * u[i];
        a[j] = v;
    }
}

/* solve min 1/2 u'Hu + g'u s.t. Aeq u = beq (meq rows, 0 for none), lo <= u <= hi with the
 * workspace in al_H/al_work/al_iwork; adds the QP iterations to info, returns the QP status */
static int box_qp(const alloc_config *c, const at_real *g, const at_real *Aeq,
                  const at_real *beq, int meq, const at_real *lo, const at_real *hi, at_real *u,
                  alloc_info *info)
{
    aqp_problem P;
    aqp_info qi;
    aqp_settings set = aqp_default_settings(c->n, 0);
    P.n = c->n;
    P.meq = meq;
    P.m = 0;
    P.H = al_H;
    P.g = g;
    P.Aeq = Aeq;
    P.beq = beq;
    P.lbx = lo;
    P.ubx = hi;
    P.A = 0;
    P.lbA = 0;
    P.ubA = 0;
    aqp_solve(&P, &set, u, al_work, al_iwork, &qi);
    info->qp_iterations += qi.iterations;
    info->qp_status = qi.status;
    return qi.status;
}

/* minimum effort 1/2 u'Wu with M u = target, lo <= u <= hi */
static int effort_qp(const alloc_config *c, const at_real target[3], const at_real *lo,
                     const at_real *hi, at_real *u, alloc_info *info)
{
    at_real g[ALLOC_NMAX];
    int i, j;
    for (i = 0; i < c->n; ++i) {
        g[i] = AT_LIT(0.0);
        for (j = 0; j < c->n; ++j) al_H[i * c->n + j] = i == j ? c->w[i] : AT_LIT(0.0);
    }
    return box_qp(c, g, c->M, target, 3, lo, hi, u, info);
}

/* least torque error: min rho/2 |M u - T|^2 + 1e-9 cs/2 u'Wu within the limits, then the least
 * effort giving exactly the torque found */
static int least_error(const alloc_config *c, const at_real T[3], const at_real *lo,
                       const at_real *hi, at_real *u, alloc_info *info)
{
    at_real g[ALLOC_NMAX], a[3], rho, cs = AT_LIT(0.0);
    int i, j, k;
    rho = AT_LIT(1.0) / (c->range * c->range);
    for (i = 0; i < c->n; ++i) cs = amax(cs, c->w[i] * c->tmax[i] * c->tmax[i]);
    cs = AT_LIT(1.0) / cs;
    for (i = 0; i < c->n; ++i) {
        at_real gi = AT_LIT(0.0);
        for (j = 0; j < c->n; ++j) {
            at_real v = AT_LIT(0.0);
            for (k = 0; k < 3; ++k) v += c->M[k * c->n + i] * c->M[k * c->n + j];
            al_H[i * c->n + j] = rho * v + (i == j ? AT_LIT(1e-9) * cs * c->w[i] : AT_LIT(0.0));
        }
        for (k = 0; k < 3; ++k) gi += c->M[k * c->n + i] * T[k];
        g[i] = -rho * gi;
    }
    {
        int st = box_qp(c, g, 0, 0, 0, lo, hi, u, info);
        if (st != AQP_OK) return st;
    }
    apply_M(c, u, a);
    {
        at_real u2[ALLOC_NMAX];
        if (effort_qp(c, a, lo, hi, u2, info) == AQP_OK)
            for (i = 0; i < c->n; ++i) u[i] = u2[i];
    }
    info->qp_status = AQP_OK;
    return AQP_OK;
}

int alloc_wheels(const alloc_config *c, const at_real T[3], const at_real *h_w,
                 const at_real *omega_B, at_real *u, at_real a[3], alloc_info *info)
{
    at_real lo[ALLOC_NMAX], hi[ALLOC_NMAX], nT, tol, best, s, err, Ts[3];
    int i, j, f, qs;
    info->status = ALLOC_SOLVED;
    info->scale = AT_LIT(1.0);
    info->error = AT_LIT(0.0);
    info->feasible = 1;
    info->qp_iterations = 0;
    info->qp_status = 0;
    for (i = 0; i < c->n; ++i) u[i] = AT_LIT(0.0);
    a[0] = a[1] = a[2] = AT_LIT(0.0);
    {
        int bad = !(AT_ISFINITE(T[0]) && AT_ISFINITE(T[1]) && AT_ISFINITE(T[2]));
        if (h_w != 0)
            for (i = 0; i < c->n; ++i) bad |= !AT_ISFINITE(h_w[i]);
        if (omega_B != 0)
            for (i = 0; i < 3; ++i) bad |= !AT_ISFINITE(omega_B[i]);
        nT = T[0] * T[0] + T[1] * T[1] + T[2] * T[2];
        if (bad || !AT_ISFINITE(nT)) {
            info->status = ALLOC_NONFINITE_INPUT;
            info->feasible = 0;
            info->scale = AT_LIT(0.0);
            return info->status;
        }
    }
    nT = AT_SQRT(nT);
    tol = c->tolerance * (nT > c->range ? nT : c->range);
    if (nT == AT_LIT(0.0)) {
        info->status = ALLOC_ZERO_COMMAND;
        return info->status;
    }
    alloc_wheel_limits(c, h_w, omega_B, lo, hi);
    /* stage 1: s = min over facets with c.T > 0 of h(c) / c.T */
    best = AT_INF;
    for (f = 0; f < c->nf; ++f) {
        const at_real *cf = c->C + 3 * f;
        const at_real ct = cf[0] * T[0] + cf[1] * T[1] + cf[2] * T[2];
        at_real hv = AT_LIT(0.0);
        for (i = 0; i < c->n; ++i) {
            at_real gi = AT_LIT(0.0);
            for (j = 0; j < 3; ++j) gi += cf[j] * c->M[j * c->n + i];
            hv += amax(gi * lo[i], gi * hi[i]);
        }
        if (ct > AT_LIT(0.0) && hv < best * ct) best = hv / ct;
    }
    s = best >= AT_LIT(1.0) ? AT_LIT(1.0) : amax(best, AT_LIT(0.0));
    if (s < AT_LIT(1.0) && (!c->full_rank || s <= AT_LIT(1e-12))) {
        qs = least_error(c, T, lo, hi, u, info);
        info->status = ALLOC_LEAST_ERROR;
    } else {
        const at_real f2 = s < AT_LIT(1.0) ? s * (AT_LIT(1.0) - AT_LIT(1e-12)) : AT_LIT(1.0);
        for (j = 0; j < 3; ++j) Ts[j] = T[j] * f2;
        qs = effort_qp(c, Ts, lo, hi, u, info);
        if (s < AT_LIT(1.0)) info->status = ALLOC_SATURATED;
    }
    if (qs != AQP_OK) {
        /* fallback: clipped weighted pseudo-inverse */
        for (i = 0; i < c->n; ++i) {
            at_real v = AT_LIT(0.0);
            for (j = 0; j < 3; ++j) v += c->pinv[i * 3 + j] * T[j];
            u[i] = AT_ISFINITE(v) ? v : AT_LIT(0.0);
        }
        info->status = ALLOC_FALLBACK;
        s = AT_LIT(0.0);
    }
    for (i = 0; i < c->n; ++i) u[i] = amin(amax(u[i], lo[i]), hi[i]);
    apply_M(c, u, a);
    err = AT_SQRT((a[0] - T[0]) * (a[0] - T[0]) + (a[1] - T[1]) * (a[1] - T[1]) +
                  (a[2] - T[2]) * (a[2] - T[2]));
    info->error = err;
    info->feasible = err <= tol;
    if (info->status == ALLOC_LEAST_ERROR) {
        at_real at = a[0] * T[0] + a[1] * T[1] + a[2] * T[2];
        s = amin(amax(at / (nT * nT), AT_LIT(0.0)), AT_LIT(1.0));
    }
    if (info->feasible) {
        s = AT_LIT(1.0);
        info->status &= ~(ALLOC_SATURATED | ALLOC_LEAST_ERROR);
    } else if (info->status == ALLOC_SOLVED) {
        info->status = ALLOC_INFEASIBLE_TOL;
    }
    info->scale = s;
    return info->status;
}

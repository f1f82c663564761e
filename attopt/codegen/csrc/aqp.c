/* aqp.c -- dense Goldfarb-Idnani dual active-set QP solver (see aqp.h).  C99, no malloc, no
 * recursion, every loop bounded by the problem size or by settings.max_iter.
 *
 * Reference: D. Goldfarb, A. Idnani, "A numerically stable dual method for solving strictly
 * convex quadratic programs", Math. Programming 27 (1983) 1-33.  Notation: H = L L', J = L^-T Q
 * with the active normals N = Q [R; 0], so that J J' = H^-1; d = J' n, z = J2 d2 (primal step
 * direction), r = R^-1 d1 (dual step direction).
 */
#include "aqp.h"

#include <string.h>

/* relative size of the component of a constraint normal (in the metric of H^-1) outside the
 * span of the active normals below which it counts as linearly dependent on them */
#ifdef ATTOPT_FLOAT
#define AQP_DEP_TOL AT_LIT(1e-4)
#else
#define AQP_DEP_TOL AT_LIT(1e-10)
#endif

/* workspace views */
typedef struct {
    int n, meq, m, nin;
    at_real *J, *R, *L, *d, *z, *r, *u, *np, *xold, *s;
    int *act, *excl, *isact;
} aqp_ws;

int aqp_work_size(int n, int meq, int m) { return AQP_WORK_SIZE(n, meq, m); }
int aqp_iwork_size(int n, int meq, int m) { return AQP_IWORK_SIZE(n, meq, m); }

aqp_settings aqp_default_settings(int n, int m)
{
    aqp_settings s;
    s.max_iter = 4 * (n + m) + 20;
    s.factored = 0;
    s.lam = 0;
#ifdef ATTOPT_FLOAT
    s.feas_tol = AT_LIT(1e-5);
#else
    s.feas_tol = AT_LIT(1e-10);
#endif
    return s;
}

static int has_bound(const at_real *b, int i)
{
    return b != 0 && AT_FABS(b[i]) < AT_INF;
}

/* inequality p as  nrm' x >= b : fills np (n) and returns b */
static at_real ineq_normal(const aqp_problem *P, int p, at_real *np)
{
    const int n = P->n, m = P->m;
    int i;
    if (p < 2 * n) {
        const int k = p < n ? p : p - n;
        memset(np, 0, (size_t)n * sizeof(at_real));
        if (p < n) {
            np[k] = AT_LIT(1.0);
            return P->lbx[k];
        }
        np[k] = AT_LIT(-1.0);
        return -P->ubx[k];
    }
    p -= 2 * n;
    {
        const int row = p < m ? p : p - m;
        const at_real sg = p < m ? AT_LIT(1.0) : AT_LIT(-1.0);
        const at_real *a = P->A + (size_t)row * (size_t)n;
        for (i = 0; i < n; ++i) np[i] = sg * a[i];
        return p < m ? P->lbA[row] : -P->ubA[row];
    }
}

static int ineq_present(const aqp_problem *P, int p)
{
    const int n = P->n, m = P->m;
    if (p < n) return has_bound(P->lbx, p);
    if (p < 2 * n) return has_bound(P->ubx, p - n);
    p -= 2 * n;
    if (p < m) return has_bound(P->lbA, p);
    return has_bound(P->ubA, p - m);
}

/* slack nrm' x - b of inequality p (without forming the normal for box rows) */
static at_real ineq_slack(const aqp_problem *P, int p, const at_real *x)
{
    const int n = P->n, m = P->m;
    int i;
    at_real v = AT_LIT(0.0);
    if (p < n) return x[p] - P->lbx[p];
    if (p < 2 * n) return P->ubx[p - n] - x[p - n];
    p -= 2 * n;
    {
        const int row = p < m ? p : p - m;
        const at_real *a = P->A + (size_t)row * (size_t)n;
        for (i = 0; i < n; ++i) v += a[i] * x[i];
        return p < m ? v - P->lbA[row] : P->ubA[row] - v;
    }
}

/* d = J' np  (J column-major: column k contiguous) */
static void compute_d(const aqp_ws *w, const at_real *np)
{
    const int n = w->n;
    int i, k;
    for (k = 0; k < n; ++k) {
        const at_real *Jk = w->J + (size_t)k * (size_t)n;
        at_real v = AT_LIT(0.0);
        for (i = 0; i < n; ++i) v += Jk[i] * np[i];
        w->d[k] = v;
    }
}

/* d = J' (sg e_i): the row i of J, times sg (a bound constraint) */
static void compute_d_box(const aqp_ws *w, int i, at_real sg)
{
    const int n = w->n;
    int k;
    for (k = 0; k < n; ++k) w->d[k] = sg * w->J[(size_t)k * (size_t)n + (size_t)i];
}

/* z = J(:, iq:) d(iq:),  r = R(0:iq, 0:iq)^-1 d(0:iq) */
static void step_directions(const aqp_ws *w, int iq)
{
    const int n = w->n;
    int i, k;
    for (i = 0; i < n; ++i) w->z[i] = AT_LIT(0.0);
    for (k = iq; k < n; ++k) {
        const at_real dk = w->d[k];
        const at_real *Jk = w->J + (size_t)k * (size_t)n;
        if (dk == AT_LIT(0.0)) continue;
        for (i = 0; i < n; ++i) w->z[i] += Jk[i] * dk;
    }
    for (i = iq - 1; i >= 0; --i) {
        at_real v = w->d[i];
        for (k = i + 1; k < iq; ++k) v -= w->R[(size_t)i * (size_t)n + (size_t)k] * w->r[k];
        w->r[i] = v / w->R[(size_t)i * (size_t)n + (size_t)i];
    }
}

/* append the constraint whose d = J' n is in w->d: Givens rotations zero d(iq+1:), the new
 * column of R is d(0:iq+1).  Returns 0 if it is (numerically) dependent on the active set. */
static int add_constraint(aqp_ws *w, int *iq, at_real dd)
{
    const int n = w->n;
    int j, k;
    for (j = n - 1; j >= *iq + 1; --j) {
        at_real cc = w->d[j - 1], ss = w->d[j], h, xny;
        h = AT_SQRT(cc * cc + ss * ss);
        if (h == AT_LIT(0.0)) continue;
        w->d[j] = AT_LIT(0.0);
        ss /= h;
        cc /= h;
        if (cc < AT_LIT(0.0)) {
            cc = -cc;
            ss = -ss;
            w->d[j - 1] = -h;
        } else {
            w->d[j - 1] = h;
        }
        xny = ss / (AT_LIT(1.0) + cc);
        {
            at_real *Ja = w->J + (size_t)(j - 1) * (size_t)n;
            at_real *Jb = w->J + (size_t)j * (size_t)n;
            for (k = 0; k < n; ++k) {
                const at_real t1 = Ja[k], t2 = Jb[k];
                const at_real a = t1 * cc + t2 * ss;
                Ja[k] = a;
                Jb[k] = xny * (t1 + a) - t2;
            }
        }
    }
    *iq += 1;
    for (k = 0; k < *iq; ++k) w->R[(size_t)k * (size_t)n + (size_t)(*iq - 1)] = w->d[k];
    /* dependent when the part of d outside the active span is rounding noise */
    if (!(w->d[*iq - 1] * w->d[*iq - 1] > AQP_DEP_TOL * AQP_DEP_TOL * dd)) return 0;
    return 1;
}

/* remove active constraint l (an inequality index); restore R triangular by Givens rotations */
static void delete_constraint(aqp_ws *w, int *iq, int l)
{
    const int n = w->n;
    int i, j, k, qq = -1;
    for (i = w->meq; i < *iq; ++i) {
        if (w->act[i] == l) {
            qq = i;
            break;
        }
    }
    if (qq < 0) return;
    if (l >= 0) w->isact[l] = 0;
    for (i = qq; i < *iq - 1; ++i) {
        w->act[i] = w->act[i + 1];
        w->u[i] = w->u[i + 1];
        for (j = 0; j < n; ++j)
            w->R[(size_t)j * (size_t)n + (size_t)i] = w->R[(size_t)j * (size_t)n + (size_t)i + 1];
    }
    w->act[*iq - 1] = w->act[*iq];
    w->u[*iq - 1] = w->u[*iq];
    w->act[*iq] = 0;
    w->u[*iq] = AT_LIT(0.0);
    for (j = 0; j < *iq; ++j) w->R[(size_t)j * (size_t)n + (size_t)(*iq - 1)] = AT_LIT(0.0);
    *iq -= 1;
    for (j = qq; j < *iq; ++j) {
        at_real *Rj = w->R + (size_t)j * (size_t)n;
        at_real *Rj1 = w->R + (size_t)(j + 1) * (size_t)n;
        at_real cc = Rj[j], ss = Rj1[j], h, xny;
        h = AT_SQRT(cc * cc + ss * ss);
        if (h == AT_LIT(0.0)) continue;
        cc /= h;
        ss /= h;
        Rj1[j] = AT_LIT(0.0);
        if (cc < AT_LIT(0.0)) {
            Rj[j] = -h;
            cc = -cc;
            ss = -ss;
        } else {
            Rj[j] = h;
        }
        xny = ss / (AT_LIT(1.0) + cc);
        for (k = j + 1; k < *iq; ++k) {
            const at_real t1 = Rj[k], t2 = Rj1[k];
            Rj[k] = t1 * cc + t2 * ss;
            Rj1[k] = xny * (t1 + Rj[k]) - t2;
        }
        {
            at_real *Ja = w->J + (size_t)j * (size_t)n;
            at_real *Jb = w->J + (size_t)(j + 1) * (size_t)n;
            for (k = 0; k < n; ++k) {
                const at_real t1 = Ja[k], t2 = Jb[k];
                const at_real a = t1 * cc + t2 * ss;
                Ja[k] = a;
                Jb[k] = xny * (a + t1) - t2;
            }
        }
    }
}

/* 1 if the len entries are finite: v - v is 0 for a finite v and NaN for inf or NaN, so the
 * sums are 0 exactly when every entry is finite (no branch per entry, four chains) */
int aqp_all_finite(const at_real *v, int len)
{
    at_real z0 = AT_LIT(0.0), z1 = AT_LIT(0.0), z2 = AT_LIT(0.0), z3 = AT_LIT(0.0);
    int i;
    if (v == 0) return 1;
    for (i = 0; i + 3 < len; i += 4) {
        z0 += v[i] - v[i];
        z1 += v[i + 1] - v[i + 1];
        z2 += v[i + 2] - v[i + 2];
        z3 += v[i + 3] - v[i + 3];
    }
    for (; i < len; ++i) z0 += v[i] - v[i];
    return (z0 + z1) + (z2 + z3) == AT_LIT(0.0);
}

static int no_nan(const at_real *v, int len)
{
    int i;
    if (v == 0) return 1;
    for (i = 0; i < len; ++i)
        if (v[i] != v[i]) return 0;
    return 1;
}

/* H = L L' (lower, row-major), by the right-looking (outer-product) form on U = L' in the
 * scratch T (row j of U scales, then updates the rows below: contiguous, vectorisable loops;
 * the same sequence of subtractions as the dot-product form), then L = U'.  Returns 0 if H is
 * not (numerically) positive definite. */
/* y -= a x over len entries (y and x distinct rows: restrict lets the compiler pack the pairs
 * into vector operations, with the same operations and result as the plain loop) */
static void sub_scaled(at_real *restrict y, const at_real *restrict x, at_real a, int len)
{
    int i;
    for (i = 0; i + 1 < len; i += 2) {
        y[i] -= a * x[i];
        y[i + 1] -= a * x[i + 1];
    }
    if (i < len) y[i] -= a * x[i];
}

/* y = (y - a x1) - b x2 over len entries (distinct rows; pairs packed as in sub_scaled) */
static void sub_scaled2(at_real *restrict y, const at_real *restrict x1, at_real a,
                        const at_real *restrict x2, at_real b, int len)
{
    int i;
    for (i = 0; i + 1 < len; i += 2) {
        y[i] = (y[i] - a * x1[i]) - b * x2[i];
        y[i + 1] = (y[i + 1] - a * x1[i + 1]) - b * x2[i + 1];
    }
    if (i < len) y[i] = (y[i] - a * x1[i]) - b * x2[i];
}

static int chol_L(const at_real *H, int n, at_real *L, at_real *T)
{
    int i, j, k;
    at_real tr = AT_LIT(0.0);
    for (i = 0; i < n; ++i) tr += AT_FABS(H[(size_t)i * (size_t)n + (size_t)i]);
    for (i = 0; i < n; ++i)
        for (j = i; j < n; ++j) T[(size_t)i * (size_t)n + (size_t)j] = H[(size_t)i * (size_t)n + (size_t)j];
    /* two pivots per pass: rows j and j + 1 are finished first (row j + 1 takes its update
     * from row j), then every later row takes both updates in one sweep, in the order of the
     * one-pivot algorithm ((t - a x_j) - b x_{j+1}: the same result, half the row traffic) */
    for (j = 0; j < n; j += 2) {
        at_real *Uj = T + (size_t)j * (size_t)n;
        at_real *Uj1 = Uj + n;
        const at_real piv = AT_LIT(100.0) * AT_EPS * tr / (at_real)n;
        at_real v = Uj[j], d;
        if (!(v > piv) || !AT_ISFINITE(v)) return 0;
        d = AT_SQRT(v);
        Uj[j] = d;
        for (i = j + 1; i < n; ++i) Uj[i] = Uj[i] / d;
        if (j + 1 == n) break;
        if (Uj[j + 1] != AT_LIT(0.0)) sub_scaled(Uj1 + j + 1, Uj + j + 1, Uj[j + 1], n - j - 1);
        v = Uj1[j + 1];
        if (!(v > piv) || !AT_ISFINITE(v)) return 0;
        d = AT_SQRT(v);
        Uj1[j + 1] = d;
        for (i = j + 2; i < n; ++i) Uj1[i] = Uj1[i] / d;
        for (k = j + 2; k < n; ++k) {          /* zero multipliers skipped, as one by one */
            at_real *Uk = T + (size_t)k * (size_t)n + k;
            const at_real a = Uj[k], b = Uj1[k];
            if (a != AT_LIT(0.0) && b != AT_LIT(0.0)) sub_scaled2(Uk, Uj + k, a, Uj1 + k, b, n - k);
            else if (a != AT_LIT(0.0)) sub_scaled(Uk, Uj + k, a, n - k);
            else if (b != AT_LIT(0.0)) sub_scaled(Uk, Uj1 + k, b, n - k);
        }
    }
    for (i = 0; i < n; ++i)
        for (j = 0; j <= i; ++j)
            L[(size_t)i * (size_t)n + (size_t)j] = T[(size_t)j * (size_t)n + (size_t)i];
    return 1;
}

/* J = L^-T, stored column-major, i.e. the rows of L^-1 (row by row, contiguous updates) */
static void build_J(const at_real *L, int n, at_real *J)
{
    int i, j, k;
    memset(J, 0, (size_t)n * (size_t)n * sizeof(at_real));
    for (i = 0; i < n; ++i) {
        const at_real *Li = L + (size_t)i * (size_t)n;
        at_real *Yi = J + (size_t)i * (size_t)n;
        const at_real dinv = AT_LIT(1.0) / Li[i];
        for (k = 0; k < i; ++k) {
            const at_real lik = Li[k];
            const at_real *Yk = J + (size_t)k * (size_t)n;
            if (lik == AT_LIT(0.0)) continue;
            for (j = 0; j <= k; ++j) Yi[j] -= lik * Yk[j];
        }
        for (j = 0; j < i; ++j) Yi[j] *= dinv;
        Yi[i] = dinv;
    }
}

int aqp_factor(const at_real *H, int n, at_real *work)
{
    at_real *L = work + 2 * (size_t)n * (size_t)n;
    if (n < 1) return AQP_BAD_DIMENSION;
    if (!aqp_all_finite(H, n * n)) return AQP_NONFINITE_INPUT;
    return chol_L(H, n, L, work) ? AQP_OK : AQP_NOT_CONVEX;
}

/* factored solve without H: 1/2 x'Hx + g'x with 1/2 x'Hx = 1/2 |L'x|^2 (L lower, row-major);
 * the step direction z is no longer needed and holds L'x */
static at_real objective_from_factor(const aqp_problem *P, const at_real *x, aqp_ws *w)
{
    const int n = P->n;
    at_real *ltx = w->z, f = AT_LIT(0.0);
    int i, j;
    for (j = 0; j < n; ++j) ltx[j] = AT_LIT(0.0);
    for (i = 0; i < n; ++i) {
        const at_real *Li = w->L + (size_t)i * (size_t)n;
        for (j = 0; j <= i; ++j) ltx[j] += Li[j] * x[i];
    }
    for (j = 0; j < n; ++j) f += AT_LIT(0.5) * ltx[j] * ltx[j] + P->g[j] * x[j];
    return f;
}

static void finish(const aqp_problem *P, const at_real *x, aqp_ws *w, aqp_info *info)
{
    const int n = P->n;
    int i, j;
    at_real f = AT_LIT(0.0), viol = AT_LIT(0.0);
    if (P->H != 0) {
        for (i = 0; i < n; ++i) {
            at_real hx = AT_LIT(0.0);
            for (j = 0; j < n; ++j) hx += P->H[(size_t)i * (size_t)n + (size_t)j] * x[j];
            f += x[i] * (AT_LIT(0.5) * hx + P->g[i]);
        }
    } else {
        f = objective_from_factor(P, x, w);
    }
    for (i = 0; i < P->meq; ++i) {
        at_real v = -P->beq[i];
        for (j = 0; j < n; ++j) v += P->Aeq[(size_t)i * (size_t)n + (size_t)j] * x[j];
        if (AT_FABS(v) > viol) viol = AT_FABS(v);
    }
    for (i = 0; i < w->nin; ++i) {
        if (ineq_present(P, i)) {
            const at_real s = ineq_slack(P, i, x);
            if (-s > viol) viol = -s;
        }
    }
    info->objective = f;
    info->max_violation = viol;
}

int aqp_solve(const aqp_problem *P, const aqp_settings *set, at_real *x, at_real *work,
              int *iwork, aqp_info *info)
{
    aqp_ws w;
    int i, k, iq = 0, it = 0, n = P->n;
    aqp_settings dflt;
    info->status = AQP_OK;
    info->iterations = 0;
    info->n_active = 0;
    info->objective = AT_LIT(0.0);
    info->max_violation = AT_LIT(0.0);
    if (n < 1 || P->meq < 0 || P->m < 0) {
        info->status = AQP_BAD_DIMENSION;
        return info->status;
    }
    if (set == 0) {
        dflt = aqp_default_settings(n, P->m);
        set = &dflt;
    }
    w.n = n;
    w.meq = P->meq;
    w.m = P->m;
    w.nin = 2 * n + 2 * P->m;
    w.J = work;
    w.R = w.J + (size_t)n * (size_t)n;
    w.L = w.R + (size_t)n * (size_t)n;
    w.d = w.L + (size_t)n * (size_t)n;
    w.z = w.d + n;
    w.r = w.z + n;
    w.u = w.r + n + 1;
    w.np = w.u + n + 2;
    w.xold = w.np + n;
    w.s = w.xold + n;
    w.act = iwork;
    w.excl = iwork + n + 2;
    w.isact = w.excl + w.nin;
    for (i = 0; i < n; ++i) x[i] = AT_LIT(0.0);
    /* inputs */
    if (!aqp_all_finite(P->H, n * n) || !aqp_all_finite(P->g, n) ||
        !aqp_all_finite(P->Aeq, P->meq * n) || !aqp_all_finite(P->beq, P->meq) ||
        !aqp_all_finite(P->A, P->m * n) || !no_nan(P->lbx, n) || !no_nan(P->ubx, n) ||
        !no_nan(P->lbA, P->m) || !no_nan(P->ubA, P->m)) {
        info->status = AQP_NONFINITE_INPUT;
        return info->status;
    }
    for (i = 0; i < n; ++i) {
        if (has_bound(P->lbx, i) && has_bound(P->ubx, i) && P->lbx[i] > P->ubx[i]) {
            info->status = AQP_INFEASIBLE;
            return info->status;
        }
        if (P->lbx != 0 && P->lbx[i] >= AT_INF) info->status = AQP_INFEASIBLE;
        if (P->ubx != 0 && P->ubx[i] <= -AT_INF) info->status = AQP_INFEASIBLE;
    }
    for (i = 0; i < P->m; ++i) {
        if (has_bound(P->lbA, i) && has_bound(P->ubA, i) && P->lbA[i] > P->ubA[i])
            info->status = AQP_INFEASIBLE;
        if (P->lbA != 0 && P->lbA[i] >= AT_INF) info->status = AQP_INFEASIBLE;
        if (P->ubA != 0 && P->ubA[i] <= -AT_INF) info->status = AQP_INFEASIBLE;
    }
    if (info->status != AQP_OK) return info->status;
    if (!set->factored && P->H == 0) {     /* H may be left out only with its factor given */
        info->status = AQP_BAD_DIMENSION;
        return info->status;
    }
    if (!set->factored && !chol_L(P->H, n, w.L, w.J)) {
        info->status = AQP_NOT_CONVEX;
        return info->status;
    }
    for (i = 0; i < w.nin; ++i) w.excl[i] = w.isact[i] = 0;
    for (i = 0; i < n + 2; ++i) {
        w.u[i] = AT_LIT(0.0);
        w.act[i] = 0;
    }
    /* unconstrained minimum x = -H^-1 g by the Cholesky factor (L y = -g, L' x = y) */
    for (i = 0; i < n; ++i) {
        const at_real *Li = w.L + (size_t)i * (size_t)n;
        at_real v = -P->g[i];
        for (k = 0; k < i; ++k) v -= Li[k] * w.d[k];
        w.d[i] = v / Li[i];
    }
    for (i = n - 1; i >= 0; --i) {
        at_real v = w.d[i];
        for (k = i + 1; k < n; ++k) v -= w.L[(size_t)k * (size_t)n + (size_t)i] * x[k];
        x[i] = v / w.L[(size_t)i * (size_t)n + (size_t)i];
    }
    /* J = L^-T only when a constraint has to be added: none violated means x is optimal */
    if (P->meq == 0) {
        int viol = 0;
        for (i = 0; i < 2 * n && !viol; ++i) {
            if (!ineq_present(P, i)) continue;
            if ((i < n ? x[i] - P->lbx[i] : P->ubx[i - n] - x[i - n]) < -set->feas_tol) viol = 1;
        }
        for (i = 0; i < P->m && !viol; ++i) {
            const at_real *a = P->A + (size_t)i * (size_t)n;
            at_real v = AT_LIT(0.0);
            for (k = 0; k < n; ++k) v += a[k] * x[k];
            if (has_bound(P->lbA, i) && v - P->lbA[i] < -set->feas_tol) viol = 1;
            if (has_bound(P->ubA, i) && P->ubA[i] - v < -set->feas_tol) viol = 1;
        }
        if (!viol) {
            if (!aqp_all_finite(x, n)) {
                for (i = 0; i < n; ++i) x[i] = AT_LIT(0.0);
                info->status = AQP_NONFINITE_OUTPUT;
                return info->status;
            }
            finish(P, x, &w, info);
            if (set->lam != 0)
                for (i = 0; i < w.nin; ++i) set->lam[i] = AT_LIT(0.0);
            return info->status;
        }
    }
    build_J(w.L, n, w.J);
    /* equality constraints, added one by one (full steps) */
    for (i = 0; i < P->meq; ++i) {
        const at_real *a = P->Aeq + (size_t)i * (size_t)n;
        at_real zn = AT_LIT(0.0), res = -P->beq[i], t2 = AT_LIT(0.0), dd = AT_LIT(0.0);
        compute_d(&w, a);
        for (k = 0; k < n; ++k) dd += w.d[k] * w.d[k];
        step_directions(&w, iq);
        for (k = 0; k < n; ++k) {
            zn += w.z[k] * a[k];
            res += a[k] * x[k];
        }
        if (zn > AQP_DEP_TOL * AQP_DEP_TOL * dd) t2 = -res / zn;
        for (k = 0; k < n; ++k) x[k] += t2 * w.z[k];
        w.u[iq] = t2;
        for (k = 0; k < iq; ++k) w.u[k] -= t2 * w.r[k];
        w.act[iq] = -i - 1;
        if (!add_constraint(&w, &iq, dd)) {
            /* dependent on the rows before it: fine if consistent (then it is redundant and
             * left out), otherwise the equalities are infeasible */
            iq -= 1;
            w.act[iq] = 0;
            w.u[iq] = AT_LIT(0.0);
            res = -P->beq[i];
            for (k = 0; k < n; ++k) res += a[k] * x[k];
            if (AT_FABS(res) > set->feas_tol) {
                info->status = AQP_INFEASIBLE;
                info->n_active = iq;
                finish(P, x, &w, info);
                return info->status;
            }
        }
    }
    w.meq = iq; /* equalities actually in the active set (redundant ones were left out) */
    /* main loop: add the most violated inequality, with partial (dual) steps that drop
     * constraints whose multiplier would turn negative */
    while (it < set->max_iter) {
        int p = -1, l;
        at_real ss = AT_LIT(0.0), sp, t1, t2, t;
        /* step 1: most violated constraint (each general row product formed once) */
        for (i = 0; i < 2 * n; ++i) {
            at_real s;
            if (w.excl[i] || w.isact[i] || !ineq_present(P, i)) continue;
            s = i < n ? x[i] - P->lbx[i] : P->ubx[i - n] - x[i - n];
            if (s < -set->feas_tol && s < ss) {
                ss = s;
                p = i;
            }
        }
        for (i = 0; i < P->m; ++i) {
            const int plo = 2 * n + i, pup = 2 * n + P->m + i;
            const int hlo = has_bound(P->lbA, i) && !w.excl[plo] && !w.isact[plo];
            const int hup = has_bound(P->ubA, i) && !w.excl[pup] && !w.isact[pup];
            const at_real *a = P->A + (size_t)i * (size_t)n;
            at_real v = AT_LIT(0.0), s;
            if (!hlo && !hup) continue;
            for (k = 0; k < n; ++k) v += a[k] * x[k];
            if (hlo) {
                s = v - P->lbA[i];
                if (s < -set->feas_tol && s < ss) {
                    ss = s;
                    p = plo;
                }
            }
            if (hup) {
                s = P->ubA[i] - v;
                if (s < -set->feas_tol && s < ss) {
                    ss = s;
                    p = pup;
                }
            }
        }
        if (p < 0) break; /* primal feasible: optimal */
        for (i = 0; i < n; ++i) w.xold[i] = x[i];
        (void)ineq_normal(P, p, w.np);
        sp = ss;
        w.u[iq] = AT_LIT(0.0);
        w.act[iq] = p;
        /* step 2: move until p is active, dropping blocking constraints (bounded by max_iter) */
        for (;;) {
            at_real zn = AT_LIT(0.0), dd = AT_LIT(0.0), d2 = AT_LIT(0.0);
            if (it >= set->max_iter) break;
            if (p < 2 * n) compute_d_box(&w, p < n ? p : p - n, p < n ? AT_LIT(1.0) : AT_LIT(-1.0));
            else compute_d(&w, w.np);
            for (k = 0; k < n; ++k) dd += w.d[k] * w.d[k];
            for (k = iq; k < n; ++k) d2 += w.d[k] * w.d[k];
            step_directions(&w, iq);
            for (k = 0; k < n; ++k) zn += w.z[k] * w.np[k];
            /* partial step: the largest dual step keeping active multipliers >= 0 */
            t1 = AT_INF;
            l = -1;
            for (k = w.meq; k < iq; ++k) {
                if (w.r[k] > AT_LIT(0.0)) {
                    const at_real v = w.u[k] / w.r[k];
                    if (v < t1) {
                        t1 = v;
                        l = w.act[k];
                    }
                }
            }
            /* full step: the primal step making p active (none if n is in the active span) */
            t2 = (d2 > AQP_DEP_TOL * AQP_DEP_TOL * dd && zn > AT_LIT(0.0)) ? -sp / zn : AT_INF;
            t = t1 < t2 ? t1 : t2;
            if (t >= AT_INF) {
                info->status = AQP_INFEASIBLE;
                info->iterations = it;
                info->n_active = iq;
                finish(P, x, &w, info);
                return info->status;
            }
            it += 1;
            if (t2 >= AT_INF) { /* dual step only */
                for (k = 0; k < iq; ++k) w.u[k] -= t * w.r[k];
                w.u[iq] += t;
                delete_constraint(&w, &iq, l);
                continue;
            }
            for (k = 0; k < n; ++k) x[k] += t * w.z[k];
            for (k = 0; k < iq; ++k) w.u[k] -= t * w.r[k];
            w.u[iq] += t;
            if (t == t2) {
                if (!add_constraint(&w, &iq, dd)) {
                    /* numerically dependent: leave it out of the active set from now on */
                    delete_constraint(&w, &iq, p);
                    w.excl[p] = 1;
                } else {
                    w.isact[p] = 1;
                }
                break;
            }
            delete_constraint(&w, &iq, l);
            sp = ineq_slack(P, p, x);
            if (sp >= AT_LIT(0.0)) break;
        }
        if (!aqp_all_finite(x, n)) {
            for (i = 0; i < n; ++i) x[i] = AT_LIT(0.0);
            info->status = AQP_NONFINITE_OUTPUT;
            info->iterations = it;
            return info->status;
        }
    }
    info->iterations = it;
    info->n_active = iq;
    if (!aqp_all_finite(x, n)) {
        for (i = 0; i < n; ++i) x[i] = AT_LIT(0.0);
        info->status = AQP_NONFINITE_OUTPUT;
        return info->status;
    }
    finish(P, x, &w, info);
    if (it >= set->max_iter && info->max_violation > set->feas_tol) info->status |= AQP_MAX_ITER;
    if (set->lam != 0) {       /* multipliers (>= 0) of the inequalities, 0 when inactive */
        for (i = 0; i < w.nin; ++i) set->lam[i] = AT_LIT(0.0);
        for (k = w.meq; k < iq; ++k)
            if (w.act[k] >= 0 && w.act[k] < w.nin) set->lam[w.act[k]] = w.u[k];
    }
    return info->status;
}

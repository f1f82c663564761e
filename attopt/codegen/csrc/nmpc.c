/* nmpc.c -- RTI step of attopt.mpc.nmpc in C99 (see nmpc.h and attopt/mpc/nmpc/rti.py).
 * Static storage only; every loop bounded by the problem sizes or the QP iteration cap.
 *
 * Condensing (the sums of rti.py up to the order of the floating-point additions):
 *  - the cost part by a backward recursion, without forming the prediction matrices G_k:
 *    W_N = R_N'R_N, W_k = R_k'R_k + A_k'W_{k+1}A_k, w_N = R_N'(R_N c_N + r_N),
 *    w_k = R_k'(R_k c_k + r_k) + A_k'w_{k+1} (c_k the free response, c_{k+1} = A_k c_k + d_k);
 *    then H_ij = 2 B_i' A_{i+1}' ... A_j' W_{j+1} B_j (+ 2 Ru'Ru on the diagonal blocks),
 *    G_U,j = 2 (A_0' ... A_j' W_{j+1} B_j)', g_U,j = 2 B_j' w_{j+1} + 2 Ru'ru: one column block
 *    Z = W_{j+1} B_j carried back through A_i' (O(N^2 nnz(A) nu) instead of the O(N^3) of
 *    sum M_k'M_k);
 *  - the constraint rows from the rows of G_k they read only (NMPC_NGS rows, closed under A;
 *    for attitude plants the wheel momenta), whose columns of du_j, j >= k, are zero;
 *  - every product skips the structural zeros of A and B (index arrays of nmpc_problem.h). */
#include "nmpc.h"

#include <string.h>

#include "aqp.h"

#define NU_T (NMPC_N * NMPC_NU)          /* dU entries */
#define NCOL (NMPC_NX + NU_T + 1)        /* columns of G_k: [dx0, dU, 1] */
#define CC (NCOL - 1)                    /* the constant column */
#define NROWS_FULL (NMPC_N * (NMPC_NH + NMPC_NC + NMPC_NS))
#define BIG AT_LIT(1e30)
#define NMPC_GUESS_ROUNDS 10              /* reduced QPs tried before the full one */

/* linearisation (col-major matrices as CasADi writes them) */
static at_real s_A[NMPC_N][NMPC_NX * NMPC_NX];
static at_real s_B[NMPC_N][NMPC_NX * NMPC_NU];
static at_real s_d[NMPC_N][NMPC_NX];
static at_real s_R[NMPC_N + 1][NMPC_NR * NMPC_NX];   /* cost Jacobian of node k (k >= 1) */
static at_real s_r[NMPC_N + 1][NMPC_NR];
static at_real s_c[(NMPC_N + 1) * NMPC_NX];          /* free response c_k */
/* condensed QP */
static at_real s_GS[2][NMPC_NGS1 * NCOL];            /* rows nmpc_gs_row of G_k, G_{k+1} */
static at_real s_RtR[NMPC_N][NMPC_NU * NMPC_NU];
static at_real s_H[NMPC_NV * NMPC_NV];
static at_real s_g0[NMPC_NV];
static at_real s_Gx[NMPC_NV * NMPC_NX];
static at_real s_L[NMPC_NROW1 * NMPC_NV];
static at_real s_E[NMPC_NROW1 * NMPC_NX];
static at_real s_lb0[NMPC_NROW1], s_ub0[NMPC_NROW1];
static at_real s_lbv[NMPC_NV], s_ubv[NMPC_NV];
static at_real s_dmax, s_viol;
static int s_factor = AQP_NONFINITE_INPUT;
/* working-set guess of the feedback QP: inputs of the shifted plan at a bound are fixed there,
 * the QP is solved in the free ones and accepted only if the KKT conditions of the full QP hold
 * (then it is the unique solution); otherwise the full QP is solved */
static int s_fix[NMPC_NV];             /* 0 free, 1 at lower, 2 at upper bound */
static int s_free[NMPC_NV], s_nfree, s_full_factored;
static at_real s_LF[NMPC_NROW1 * NMPC_NV];     /* the reduced H is gathered into s_work */
static at_real s_gF[NMPC_NV], s_lbF[NMPC_NV], s_ubF[NMPC_NV], s_vF[NMPC_NV];
static at_real s_lbAF[NMPC_NROW1], s_ubAF[NMPC_NROW1], s_xW[NMPC_NV];
static at_real s_lam[2 * NMPC_NV + 2 * NMPC_NROW1], s_grad[NMPC_NV];
/* feedback */
static at_real s_g[NMPC_NV], s_lbA[NMPC_NROW1], s_ubA[NMPC_NROW1], s_v[NMPC_NV];
static at_real s_work[AQP_WORK_SIZE(NMPC_NV, 0, NMPC_NROW1)];
static int s_iwork[AQP_IWORK_SIZE(NMPC_NV, 0, NMPC_NROW1)];

static at_real amax(at_real a, at_real b) { return a > b ? a : b; }
static at_real clip(at_real v, at_real lo, at_real up) { return v < lo ? lo : (v > up ? up : v); }

/* the feedback QPs: n variables in a box, the NMPC_NROW general rows, no equalities (H may be
 * 0 when it is already factored in s_work) */
static void ineq_qp(aqp_problem *P, int n, const at_real *H, const at_real *g,
                    const at_real *lbx, const at_real *ubx, const at_real *A,
                    const at_real *lbA, const at_real *ubA)
{
    P->n = n;
    P->meq = 0;
    P->m = NMPC_NROW;
    P->H = H;
    P->g = g;
    P->Aeq = 0;
    P->beq = 0;
    P->lbx = lbx;
    P->ubx = ubx;
    P->A = NMPC_NROW > 0 ? A : 0;
    P->lbA = NMPC_NROW > 0 ? lbA : 0;
    P->ubA = NMPC_NROW > 0 ? ubA : 0;
}

/* one general row: K = D G + extra (D col-major nd x NX, row i; G given by its rows
 * nmpc_gs_row, which hold every column D reads), written as the QP row of kept index ri:
 * L (dU part, first w - NX columns), E (dx0 part); returns the constant D c */
static at_real write_row(int ri, const at_real *D, int nd, int i, const at_real *GS, int w)
{
    int p, c;
    at_real lval = AT_LIT(0.0);
    at_real *Lr = ri >= 0 ? s_L + ri * NMPC_NV : 0;
    at_real *Er = ri >= 0 ? s_E + ri * NMPC_NX : 0;
    if (Lr != 0) {
        for (c = 0; c < NMPC_NV; ++c) Lr[c] = AT_LIT(0.0);
        for (c = 0; c < NMPC_NX; ++c) Er[c] = AT_LIT(0.0);
    }
    for (p = 0; p < NMPC_NGS; ++p) {
        const at_real dij = D[i + nmpc_gs_row[p] * nd];
        const at_real *Gj = GS + p * NCOL;
        if (dij == AT_LIT(0.0)) continue;
        if (Lr != 0) {
            for (c = 0; c < NMPC_NX; ++c) Er[c] += dij * Gj[c];
            for (c = NMPC_NX; c < w; ++c) Lr[c - NMPC_NX] += dij * Gj[c];
        }
        lval += dij * Gj[CC];
    }
    return lval;
}

/* y += a x over len entries (distinct arrays: restrict lets the compiler pack the pairs into
 * vector operations, with the result of the plain loop) */
static void add_scaled(at_real *restrict y, const at_real *restrict x, at_real a, int len)
{
    int i;
    for (i = 0; i + 1 < len; i += 2) {
        y[i] += a * x[i];
        y[i + 1] += a * x[i + 1];
    }
    if (i < len) y[i] += a * x[i];
}

/* out = A' Z for Z (NX x NU, row-major), A col-major with the structure of nmpc_a_* */
static void at_times(const at_real *A, const at_real *Z, at_real *out)
{
    int m, e, c;
    for (m = 0; m < NMPC_NX; ++m) {
        at_real acc[NMPC_NU];
        for (c = 0; c < NMPC_NU; ++c) acc[c] = AT_LIT(0.0);
        for (e = nmpc_a_colptr[m]; e < nmpc_a_colptr[m + 1]; ++e) {
            const int r = nmpc_a_row[e];
            const at_real a = A[r + m * NMPC_NX];
            for (c = 0; c < NMPC_NU; ++c) acc[c] += a * Z[r * NMPC_NU + c];
        }
        for (c = 0; c < NMPC_NU; ++c) out[m * NMPC_NU + c] = acc[c];
    }
}

/* the block (i, j) = 2 B_i' Z of H (row-major NV x NV) and, for i != j, its transpose (j, i) */
static void put_block(int i, int j, const at_real *Bi, const at_real *Z)
{
    int a, e, c;
    for (a = 0; a < NMPC_NU; ++a) {
        at_real acc[NMPC_NU];
        for (c = 0; c < NMPC_NU; ++c) acc[c] = AT_LIT(0.0);
        for (e = nmpc_b_colptr[a]; e < nmpc_b_colptr[a + 1]; ++e) {
            const int r = nmpc_b_row[e];
            const at_real b = Bi[r + a * NMPC_NX];
            for (c = 0; c < NMPC_NU; ++c) acc[c] += b * Z[r * NMPC_NU + c];
        }
        for (c = 0; c < NMPC_NU; ++c) {   /* H exactly symmetric (upper half of (j, j)) */
            const at_real v = AT_LIT(2.0) * acc[c];
            if (i == j && c < a) continue;
            s_H[(i * NMPC_NU + a) * NMPC_NV + j * NMPC_NU + c] = v;
            s_H[(j * NMPC_NU + c) * NMPC_NV + i * NMPC_NU + a] = v;
        }
    }
}

/* W += R'R and w += R'(R c + r) for the cost rows (R col-major NR x NX) of node k */
static void add_cost(int k, at_real *W, at_real *w)
{
    const at_real *R = s_R[k], *rr = s_r[k], *ck = s_c + k * NMPC_NX;
    int i, a, b;
    for (i = 0; i < NMPC_NR; ++i) {
        at_real m = rr[i];
        for (a = 0; a < NMPC_NX; ++a) m += R[i + a * NMPC_NR] * ck[a];
        for (a = 0; a < NMPC_NX; ++a) {
            const at_real ra = R[i + a * NMPC_NR];
            if (ra == AT_LIT(0.0)) continue;
            w[a] += ra * m;
            for (b = 0; b < NMPC_NX; ++b) W[a * NMPC_NX + b] += ra * R[i + b * NMPC_NR];
        }
    }
}

/* the cost part of the condensed QP by the backward recursion of the module comment */
static void condense_cost(void)
{
    static at_real W[NMPC_NX * NMPC_NX], T[NMPC_NX * NMPC_NX], At[NMPC_NX * NMPC_NX];
    static at_real w[NMPC_NX], wt[NMPC_NX];
    static at_real Z[2][NMPC_NX * NMPC_NU];
    int j, i, r, m, e, c;
    memset(W, 0, sizeof W);
    memset(w, 0, sizeof w);
    add_cost(NMPC_N, W, w);
    for (j = NMPC_N - 1; j >= 0; --j) {
        const at_real *Bj = s_B[j];
        int cur = 0;
        /* Z = W_{j+1} B_j, g_j = 2 B_j' w_{j+1} + 2 Ru'ru */
        for (r = 0; r < NMPC_NX; ++r)
            for (c = 0; c < NMPC_NU; ++c) {
                at_real acc = AT_LIT(0.0);
                for (e = nmpc_b_colptr[c]; e < nmpc_b_colptr[c + 1]; ++e)
                    acc += W[r * NMPC_NX + nmpc_b_row[e]] * Bj[nmpc_b_row[e] + c * NMPC_NX];
                Z[0][r * NMPC_NU + c] = acc;
            }
        for (c = 0; c < NMPC_NU; ++c) {
            at_real acc = AT_LIT(0.0);
            for (e = nmpc_b_colptr[c]; e < nmpc_b_colptr[c + 1]; ++e)
                acc += Bj[nmpc_b_row[e] + c * NMPC_NX] * w[nmpc_b_row[e]];
            s_g0[j * NMPC_NU + c] += AT_LIT(2.0) * acc;
        }
        put_block(j, j, Bj, Z[0]);
        for (i = 0; i < NMPC_NU; ++i)
            for (c = 0; c < NMPC_NU; ++c)
                s_H[(j * NMPC_NU + i) * NMPC_NV + j * NMPC_NU + c] += s_RtR[j][i * NMPC_NU + c];
        /* back through A_j', ..., A_0': the blocks (i, j), i < j, then G_U,j */
        for (i = j - 1; i >= -1; --i) {
            at_times(s_A[i + 1], Z[cur], Z[1 - cur]);
            cur = 1 - cur;
            if (i >= 0) put_block(i, j, s_B[i], Z[cur]);
        }
        for (c = 0; c < NMPC_NU; ++c)
            for (m = 0; m < NMPC_NX; ++m)
                s_Gx[(j * NMPC_NU + c) * NMPC_NX + m] = AT_LIT(2.0) * Z[cur][m * NMPC_NU + c];
        if (j == 0) break;
        /* W_j = R_j'R_j + (A_j' W_{j+1}) A_j, w_j = R_j'(R_j c_j + r_j) + A_j' w_{j+1}, by
         * row axpys: T = A_j' W (rows of W, W symmetric), then the upper half of T A_j from
         * the rows of A_j (its transpose At) */
        {
            const at_real *Aj = s_A[j];
            for (m = 0; m < NMPC_NX; ++m) {
                at_real acc = AT_LIT(0.0);
                for (c = 0; c < NMPC_NX; ++c) T[m * NMPC_NX + c] = AT_LIT(0.0);
                for (e = nmpc_a_colptr[m]; e < nmpc_a_colptr[m + 1]; ++e) {
                    const int rr = nmpc_a_row[e];
                    const at_real a = Aj[rr + m * NMPC_NX];
                    add_scaled(T + m * NMPC_NX, W + rr * NMPC_NX, a, NMPC_NX);
                    acc += a * w[rr];
                }
                wt[m] = acc;
                for (c = 0; c < NMPC_NX; ++c) At[c * NMPC_NX + m] = Aj[c + m * NMPC_NX];
            }
            for (m = 0; m < NMPC_NX; ++m) {
                at_real *Wm = W + m * NMPC_NX;
                for (c = m; c < NMPC_NX; ++c) Wm[c] = AT_LIT(0.0);
                for (r = 0; r < NMPC_NX; ++r) {
                    const at_real t = T[m * NMPC_NX + r];
                    if (t != AT_LIT(0.0))
                        add_scaled(Wm + m, At + r * NMPC_NX + m, t, NMPC_NX - m);
                }
                for (c = 0; c < m; ++c) Wm[c] = W[c * NMPC_NX + m];
            }
            memcpy(w, wt, sizeof w);
            add_cost(j, W, w);
        }
    }
}

/* y = y0 + H v (y0 = 0 for none) with the symmetric H of the QP, as axpys over the rows of H:
 * y_i sums H_ij v_j in the order of j as the row dot product would (the same result), but
 * without its chain of dependent additions */
static void h_times(const at_real *y0, const at_real *v, at_real *restrict y)
{
    int i, j;
    for (i = 0; i < NMPC_NV; ++i) y[i] = y0 != 0 ? y0[i] : AT_LIT(0.0);
    for (j = 0; j < NMPC_NV; ++j) {
        const at_real vj = v[j];
        const at_real *restrict Hj = s_H + j * NMPC_NV;
        for (i = 0; i < NMPC_NV; ++i) y[i] += Hj[i] * vj;
    }
}

/* the reduced QP in the free inputs s_free: its Hessian into the head of s_work (where
 * aqp_factor's Cholesky works in place: the workspace doubles as the matrix, no copy of H
 * is kept), its rows into s_LF */
static void gather_reduced(void)
{
    int i, j;
    for (i = 0; i < s_nfree; ++i)
        for (j = 0; j < s_nfree; ++j)
            s_work[i * s_nfree + j] = s_H[s_free[i] * NMPC_NV + s_free[j]];
    for (i = 0; i < NMPC_NROW; ++i)
        for (j = 0; j < s_nfree; ++j) s_LF[i * s_nfree + j] = s_L[i * NMPC_NV + s_free[j]];
}

int nmpc_prepare(const at_real *Xbar, const at_real *Ubar, const at_real *P)
{
    static at_real ru[NMPC_NU], Ru[NMPC_NU * NMPC_NU];
    static at_real h[NMPC_NH1], Hx[NMPC_NH1 * NMPC_NX], Hu[NMPC_NH1 * NMPC_NU];
    static at_real re[NMPC_NR1], Rex[NMPC_NR1 * NMPC_NX], c[NMPC_NC1], Cx[NMPC_NC1 * NMPC_NX];
    static at_real cs[NMPC_NS1], CSx[NMPC_NS1 * NMPC_NX];
    int k, i, j, p, e, col, cur = 0, ok = 1;
    memset(s_GS[0], 0, sizeof s_GS[0]);
    for (p = 0; p < NMPC_NGS; ++p) s_GS[0][p * NCOL + nmpc_gs_row[p]] = AT_LIT(1.0);
    memset(s_c, 0, NMPC_NX * sizeof(at_real));
    if (NMPC_NS > 0) memset(s_H, 0, sizeof s_H);
    memset(s_g0, 0, sizeof s_g0);
    s_dmax = AT_LIT(0.0);
    s_viol = AT_LIT(0.0);
    for (k = 0; k < NMPC_N; ++k) {
        const int w = NMPC_NX + k * NMPC_NU;       /* active columns of G_k */
        const at_real *Gk = s_GS[cur];
        at_real *Gn = s_GS[1 - cur];
        const at_real *xk = Xbar + k * NMPC_NX, *uk = Ubar + k * NMPC_NU;
        const at_real *Ak = s_A[k];
        if (nmpc_eval_stage(xk, uk, P + k * NMPC_NP, Xbar + (k + 1) * NMPC_NX, s_A[k], s_B[k],
                            s_d[k], s_r[k], s_R[k], ru, Ru, h, Hx, Hu) != 0)
            ok = 0;
        ok &= aqp_all_finite(s_A[k], NMPC_NX * NMPC_NX) & aqp_all_finite(s_B[k], NMPC_NX * NMPC_NU) &
              aqp_all_finite(s_d[k], NMPC_NX);
        for (i = 0; i < NMPC_NX; ++i) s_dmax = amax(s_dmax, AT_FABS(s_d[k][i]));
        for (i = 0; i < NMPC_NU; ++i) {
            const at_real lbu = nmpc_u_lo[i] - uk[i], ubu = nmpc_u_up[i] - uk[i];
            s_viol = amax(s_viol, amax(-ubu, lbu));
            s_lbv[k * NMPC_NU + i] = lbu;
            s_ubv[k * NMPC_NU + i] = ubu;
        }
        /* free response c_{k+1} = A_k c_k + d_k */
        for (i = 0; i < NMPC_NX; ++i) {
            at_real acc = s_d[k][i];
            for (e = nmpc_a_rowptr[i]; e < nmpc_a_rowptr[i + 1]; ++e)
                acc += Ak[i + nmpc_a_col[e] * NMPC_NX] * s_c[k * NMPC_NX + nmpc_a_col[e]];
            s_c[(k + 1) * NMPC_NX + i] = acc;
        }
        /* 2 Ru'Ru and 2 Ru'ru into the dU block of stage k (Ru col-major NU x NU) */
        for (i = 0; i < NMPC_NU; ++i) {
            at_real acc2 = AT_LIT(0.0);
            for (j = 0; j < NMPC_NU; ++j) {
                at_real acc = AT_LIT(0.0);
                int l;
                for (l = 0; l < NMPC_NU; ++l) acc += Ru[l + i * NMPC_NU] * Ru[l + j * NMPC_NU];
                s_RtR[k][i * NMPC_NU + j] = AT_LIT(2.0) * acc;
            }
            for (j = 0; j < NMPC_NU; ++j) acc2 += Ru[j + i * NMPC_NU] * ru[j];
            s_g0[k * NMPC_NU + i] = AT_LIT(2.0) * acc2;
        }
        /* stage rows L_h,k = Hx G_k + [0, E_k(Hu), h] */
        for (i = 0; i < NMPC_NH; ++i) {
            const int full = k * NMPC_NH + i, ri = nmpc_row_index[full];
            at_real lval = write_row(ri, Hx, NMPC_NH, i, Gk, w) + h[i];
            if (ri >= 0) {
                for (j = 0; j < NMPC_NU; ++j)
                    s_L[ri * NMPC_NV + k * NMPC_NU + j] += Hu[i + j * NMPC_NH];
                s_lb0[ri] = nmpc_row_lo[full] - lval;
                s_ub0[ri] = nmpc_row_up[full] - lval;
            }
            s_viol = amax(s_viol, amax(nmpc_row_lo[full] - lval, lval - nmpc_row_up[full]));
        }
        /* rows nmpc_gs_row of G_{k+1} = A_k G_k + [0, E_k(B_k), d_k] (closed under A) */
        for (p = 0; p < NMPC_NGS; ++p) {
            const int ig = nmpc_gs_row[p];
            at_real *Gi = Gn + p * NCOL;
            for (col = 0; col < w; ++col) Gi[col] = AT_LIT(0.0);
            Gi[CC] = AT_LIT(0.0);
            for (e = nmpc_a_rowptr[ig]; e < nmpc_a_rowptr[ig + 1]; ++e) {
                const at_real aij = Ak[ig + nmpc_a_col[e] * NMPC_NX];
                const at_real *Gj = Gk + nmpc_gs_pos[nmpc_a_col[e]] * NCOL;
                if (aij == AT_LIT(0.0)) continue;
                for (col = 0; col < w; ++col) Gi[col] += aij * Gj[col];
                Gi[CC] += aij * Gj[CC];
            }
            for (j = 0; j < NMPC_NU; ++j) Gi[w + j] = s_B[k][ig + j * NMPC_NX];
            Gi[CC] += s_d[k][ig];
        }
        cur = 1 - cur;
        /* node k + 1: constraints and (at N) the terminal cost */
        if (nmpc_eval_node(Xbar + (k + 1) * NMPC_NX, P + (k + 1) * NMPC_NP, re, Rex, c, Cx, cs,
                           CSx) != 0)
            ok = 0;
        for (i = 0; i < NMPC_NC; ++i) {
            const int full = NMPC_N * NMPC_NH + k * NMPC_NC + i, ri = nmpc_row_index[full];
            const at_real lval = write_row(ri, Cx, NMPC_NC, i, Gn, w + NMPC_NU) + c[i];
            if (ri >= 0) {
                s_lb0[ri] = nmpc_row_lo[full] - lval;
                s_ub0[ri] = nmpc_row_up[full] - lval;
            }
            s_viol = amax(s_viol, amax(nmpc_row_lo[full] - lval, lval - nmpc_row_up[full]));
        }
        for (i = 0; i < NMPC_NS; ++i) {
            const int full = NMPC_N * (NMPC_NH + NMPC_NC) + k * NMPC_NS + i;
            const int ri = nmpc_row_index[full];
            const at_real lval = write_row(ri, CSx, NMPC_NS, i, Gn, w + NMPC_NU) + cs[i];
            if (ri >= 0) {
                s_L[ri * NMPC_NV + NU_T + k * NMPC_NS + i] = AT_LIT(-1.0);
                s_lb0[ri] = nmpc_row_lo[full] - lval;
                s_ub0[ri] = nmpc_row_up[full] - lval;
            }
        }
        if (k + 1 == NMPC_N) {
            memcpy(s_R[NMPC_N], Rex, sizeof s_R[NMPC_N]);
            memcpy(s_r[NMPC_N], re, sizeof s_r[NMPC_N]);
            ok &= aqp_all_finite(Rex, NMPC_NR * NMPC_NX) & aqp_all_finite(re, NMPC_NR);
        }
    }
    ok &= aqp_all_finite(s_c, (NMPC_N + 1) * NMPC_NX);   /* the recursion of finite A, d */
    /* H_U, g_U, G_U by the backward recursion (module comment) */
    if (ok) condense_cost();
    for (i = NU_T; i < NMPC_NV; ++i) {
        s_H[i * NMPC_NV + i] = AT_LIT(2.0) * NMPC_EPS;
        s_g0[i] = NMPC_RHO;
        s_lbv[i] = AT_LIT(0.0);
        s_ubv[i] = BIG;
    }
    ok &= aqp_all_finite(s_H, NMPC_NV * NMPC_NV) & aqp_all_finite(s_g0, NMPC_NV) &
          aqp_all_finite(s_Gx, NU_T * NMPC_NX) & aqp_all_finite(s_L, NMPC_NROW * NMPC_NV);
    /* the QP's Hessian and the working-set guess are known now: factor in the preparation */
    s_nfree = 0;
    for (i = 0; i < NMPC_NV; ++i) {
        const at_real tb = AT_LIT(1e-12) * (AT_LIT(1.0) + AT_FABS(i < NU_T ?
                                            nmpc_u_up[i % NMPC_NU] : AT_LIT(0.0)));
        s_fix[i] = 0;
        if (i < NU_T && s_lbv[i] >= -tb && s_lbv[i] < s_ubv[i]) s_fix[i] = 1;
        else if (i < NU_T && s_ubv[i] <= tb && s_lbv[i] < s_ubv[i]) s_fix[i] = 2;
        if (s_fix[i] == 0) s_free[s_nfree++] = i;
    }
    s_full_factored = 0;
    if (!ok) {
        s_factor = AQP_NONFINITE_INPUT;
    } else if (s_nfree == NMPC_NV || s_nfree == 0) {
        s_nfree = NMPC_NV;
        for (i = 0; i < NMPC_NV; ++i) s_fix[i] = 0;
        s_factor = aqp_factor(s_H, NMPC_NV, s_work);
        s_full_factored = 1;
    } else {
        gather_reduced();
        s_factor = aqp_factor(s_work, s_nfree, s_work);
    }
    return ok ? 0 : NMPC_NONFINITE;
}

/* reduced QPs of the working-set guess s_fix (module comment in nmpc_feedback); s_work (head) / s_LF
 * hold the reduced matrices, factored already when prefactored; returns the aqp status (0:
 * the full QP's solution is in s_v) and adds the iterations to *iters */
static int reduced_rounds(const aqp_settings *set, int prefactored, int *iters)
{
    int i, j, status = -1;
    int round;
    for (round = 0; round < NMPC_GUESS_ROUNDS && status != AQP_OK; ++round) {
        aqp_problem PF;
        aqp_settings sf = *set;
        aqp_info fi;
        int a, released = 0;
        at_real gmax = AT_LIT(0.0), tol;
        if ((round > 0 || !prefactored) && aqp_factor(s_work, s_nfree, s_work) != AQP_OK)
            break;
        for (i = 0; i < NMPC_NV; ++i)
            s_xW[i] = s_fix[i] == 1 ? s_lbv[i] : (s_fix[i] == 2 ? s_ubv[i] : AT_LIT(0.0));
        for (a = 0; a < s_nfree; ++a) {
            const int fa = s_free[a];
            at_real acc = s_g[fa];
            for (j = 0; j < NMPC_NV; ++j)
                if (s_fix[j] != 0) acc += s_H[fa * NMPC_NV + j] * s_xW[j];
            s_gF[a] = acc;
            s_lbF[a] = s_lbv[fa];
            s_ubF[a] = s_ubv[fa];
        }
        for (i = 0; i < NMPC_NROW; ++i) {
            at_real acc = AT_LIT(0.0);
            for (j = 0; j < NMPC_NV; ++j)
                if (s_fix[j] != 0) acc += s_L[i * NMPC_NV + j] * s_xW[j];
            s_lbAF[i] = s_lbA[i] - acc;
            s_ubAF[i] = s_ubA[i] - acc;
        }
        /* H factored in s_work: aqp_solve needs no H */
        ineq_qp(&PF, s_nfree, 0, s_gF, s_lbF, s_ubF, s_LF, s_lbAF, s_ubAF);
        sf.lam = s_lam;
        if (aqp_solve(&PF, &sf, s_vF, s_work, s_iwork, &fi) != AQP_OK) {
            *iters += fi.iterations;
            break;
        }
        *iters += fi.iterations;
        /* KKT of the full QP: multipliers of the fixed bounds must be >= 0 */
        for (i = 0; i < NMPC_NV; ++i) s_v[i] = s_xW[i];
        for (a = 0; a < s_nfree; ++a) s_v[s_free[a]] = s_vF[a];
        h_times(s_g, s_v, s_grad);
        for (i = 0; i < NMPC_NV; ++i) gmax = amax(gmax, AT_FABS(s_grad[i]));
        for (i = 0; i < NMPC_NROW; ++i) {
            const at_real y = s_lam[2 * s_nfree + i] - s_lam[2 * s_nfree + NMPC_NROW + i];
            if (y == AT_LIT(0.0)) continue;
            for (j = 0; j < NMPC_NV; ++j) s_grad[j] -= y * s_L[i * NMPC_NV + j];
        }
        tol = AT_LIT(1e-9) * (AT_LIT(1.0) + gmax);
        for (j = 0; j < NMPC_NV; ++j) {
            if ((s_fix[j] == 1 && s_grad[j] < -tol) || (s_fix[j] == 2 && s_grad[j] > tol)) {
                s_fix[j] = 0;
                released += 1;
            }
        }
        if (released == 0) {
            status = AQP_OK;
            break;
        }
        /* free inputs the reduced QP put on a bound join the fixed set of the next round */
        for (a = 0; a < s_nfree; ++a) {
            const int fa = s_free[a];
            if (fa >= NU_T || !(s_lbv[fa] < s_ubv[fa])) continue;
            if (s_vF[a] <= s_lbv[fa]) s_fix[fa] = 1;
            else if (s_vF[a] >= s_ubv[fa]) s_fix[fa] = 2;
        }
        /* rebuild the free set and its reduced matrices for the next round */
        s_nfree = 0;
        for (i = 0; i < NMPC_NV; ++i)
            if (s_fix[i] == 0) s_free[s_nfree++] = i;
        gather_reduced();
    }
    return status;
}

/* fix the bounds the unconstrained minimum violates (a cold start's guess) */
static int guess_from_unconstrained(void)
{
    int i, k, nfix = 0;
    const at_real *L = s_work + 2 * (size_t)NMPC_NV * (size_t)NMPC_NV;
    at_real y[NMPC_NV], x[NMPC_NV];
    for (i = 0; i < NMPC_NV; ++i) {
        at_real v = -s_g[i];
        for (k = 0; k < i; ++k) v -= L[i * NMPC_NV + k] * y[k];
        y[i] = v / L[i * NMPC_NV + i];
    }
    for (i = 0; i < NMPC_NV; ++i) x[i] = y[i];
    for (i = NMPC_NV - 1; i >= 0; --i) {      /* L'x = y by columns of L' (rows of L) */
        const at_real *Li = L + i * NMPC_NV;
        at_real xi;
        x[i] /= Li[i];
        xi = x[i];
        for (k = 0; k < i; ++k) x[k] -= Li[k] * xi;
    }
    s_nfree = 0;
    for (i = 0; i < NMPC_NV; ++i) {
        s_fix[i] = 0;
        if (i < NU_T && x[i] < s_lbv[i]) s_fix[i] = 1;
        else if (i < NU_T && x[i] > s_ubv[i]) s_fix[i] = 2;
        if (s_fix[i] == 0) s_free[s_nfree++] = i;
        else nfix += 1;
    }
    return nfix;
}

int nmpc_feedback(const at_real dx0[NMPC_NX], at_real *dX, at_real *dU, at_real *s,
                  at_real *kkt, int *qp_iterations)
{
    aqp_problem P;
    aqp_settings set = aqp_default_settings(NMPC_NV, NMPC_NROW);
    aqp_info info;
    int i, j, k, status;
    at_real res = AT_LIT(0.0);
    for (i = 0; i < NMPC_NV; ++i) {
        at_real acc = s_g0[i];
        for (j = 0; j < NMPC_NX; ++j) acc += s_Gx[i * NMPC_NX + j] * dx0[j];
        s_g[i] = acc;
    }
    for (i = 0; i < NMPC_NROW; ++i) {
        at_real acc = AT_LIT(0.0);
        for (j = 0; j < NMPC_NX; ++j) acc += s_E[i * NMPC_NX + j] * dx0[j];
        s_lbA[i] = s_lb0[i] - acc;
        s_ubA[i] = s_ub0[i] - acc;
    }
    ineq_qp(&P, NMPC_NV, s_H, s_g, s_lbv, s_ubv, s_L, s_lbA, s_ubA);
    set.max_iter = NMPC_QP_MAX_ITER;
    set.factored = 1;
    status = -1;
    info.iterations = 0;
    if (s_factor == AQP_OK) {
        int pre = 1, tried = 0;
        if (s_full_factored && guess_from_unconstrained() > 0 && s_nfree > 0) {
            gather_reduced();
            s_full_factored = 0;
            pre = 0;
        }
        if (!s_full_factored) {
            tried = 1;
            status = reduced_rounds(&set, pre, &info.iterations);
        }
        if (status != AQP_OK && tried) {   /* wrong guess: the full QP (factor it now) */
            s_factor = aqp_factor(s_H, NMPC_NV, s_work);
            s_full_factored = 1;
        }
    }
    if (status != AQP_OK) {
        if (s_factor != AQP_OK) {      /* H not positive definite: no QP solve */
            for (i = 0; i < NMPC_NV; ++i) s_v[i] = AT_LIT(0.0);
            status = s_factor;
        } else {
            const int it0 = info.iterations;
            status = aqp_solve(&P, &set, s_v, s_work, s_iwork, &info);
            info.iterations += it0;
        }
    }
    if (qp_iterations != 0) *qp_iterations = info.iterations;
    /* dX_0 = dx0, dX_{k+1} = A_k dX_k + B_k du_k + d_k  (= G_{k+1} zeta) */
    for (i = 0; i < NMPC_NX; ++i) dX[i] = dx0[i];
    for (k = 0; k < NMPC_N; ++k) {
        const at_real *xk = dX + k * NMPC_NX;
        at_real *xn = dX + (k + 1) * NMPC_NX;
        for (i = 0; i < NMPC_NX; ++i) {
            at_real acc = AT_LIT(0.0);
            for (j = 0; j < NMPC_NX; ++j) acc += s_A[k][i + j * NMPC_NX] * xk[j];
            for (j = 0; j < NMPC_NU; ++j) acc += s_B[k][i + j * NMPC_NX] * s_v[k * NMPC_NU + j];
            xn[i] = acc + s_d[k][i];
        }
    }
    for (i = 0; i < NU_T; ++i) dU[i] = s_v[i];
    if (s != 0)
        for (i = 0; i < NMPC_N * NMPC_NS; ++i) s[i] = s_v[NU_T + i];
    /* KKT residual: max(|H v|, max |d_k|, |dx0|, hard violation at z) */
    h_times(0, s_v, s_grad);
    for (i = 0; i < NMPC_NV; ++i) res = amax(res, AT_FABS(s_grad[i]));
    res = amax(res, s_dmax);
    for (i = 0; i < NMPC_NX; ++i) res = amax(res, AT_FABS(dx0[i]));
    res = amax(res, s_viol);
    if (kkt != 0) *kkt = res;
    if (status == AQP_OK && !aqp_all_finite(s_v, NMPC_NV)) status = AQP_NONFINITE_OUTPUT;
    return status;
}

/* ------------------------------------------------------------------------------------------
 * full controller step (attopt/mpc/nmpc/controller.py: _rti, _accept, _fail, prepare) */
static at_real c_Xbar[(NMPC_N + 1) * NMPC_NX], c_Ubar[NMPC_N * NMPC_NU];
static at_real c_P[(NMPC_N + 1) * NMPC_NP];
static at_real c_Xplan[(NMPC_N + 1) * NMPC_NX], c_Uplan[NMPC_N * NMPC_NU];
static at_real c_Xpred[(NMPC_N + 1) * NMPC_NX], c_Upred[NMPC_N * NMPC_NU];
static at_real c_dX[(NMPC_N + 1) * NMPC_NX], c_dU[NMPC_N * NMPC_NU], c_s[NMPC_NS1 * NMPC_N];
static at_real c_tplan, c_tnext, c_tdata;
static int c_have_xbar, c_have_plan, c_have_tnext, c_prepared, c_consecutive;
static int c_n_steps, c_n_fallbacks, c_n_shifted, c_n_safe, c_n_failures;

void nmpc_reset(void)
{
    c_have_xbar = c_have_plan = c_have_tnext = c_prepared = c_consecutive = 0;
    c_n_steps = c_n_fallbacks = c_n_shifted = c_n_safe = c_n_failures = 0;
    c_tplan = c_tnext = c_tdata = AT_LIT(0.0);
}

const at_real *nmpc_x_pred(void) { return c_Xpred; }
const at_real *nmpc_u_pred(void) { return c_Upred; }

/* Python's round(): nearest integer, ties to even; |v| bounded by the callers */
static long round_even(at_real v)
{
    at_real f, r;
    long n;
    if (!(v > AT_LIT(-1e9) && v < AT_LIT(1e9))) return v > 0 ? 1000000000L : -1000000000L;
    n = (long)v;                     /* toward zero */
    f = v - (at_real)n;
    if (f < AT_LIT(0.0)) {
        f = -f;
        r = AT_LIT(-1.0);
    } else {
        r = AT_LIT(1.0);
    }
    if (f > AT_LIT(0.5) || (f == AT_LIT(0.5) && (n % 2) != 0)) n += (long)r;
    return n;
}

static void prepare_at(at_real t)
{
    int k, i;
    for (k = 0; k <= NMPC_N; ++k) {
        at_real *p = c_P + k * NMPC_NP;
        p[0] = t + NMPC_DT * (at_real)k;
        for (i = 0; i < NMPC_NX; ++i) p[1 + i] = nmpc_x_ref[i];
        for (i = 0; i < NMPC_NU; ++i) p[1 + NMPC_NX + i] = nmpc_u_ref[i];
    }
    c_prepared = nmpc_prepare(c_Xbar, c_Ubar, c_P) == 0;
    c_tdata = t;
}

/* shift a trajectory by j nodes, repeating the last node: dst = [src[j:], src[-1] x j] */
static void shift_by(at_real *dst, const at_real *src, int nodes, int width, int j)
{
    int k;
    for (k = 0; k < nodes; ++k) {
        const int from = k + j < nodes ? k + j : nodes - 1;
        memcpy(dst + k * width, src + from * width, (size_t)width * sizeof(at_real));
    }
}

/* rate damping within the input box (attopt/mpc/nmpc/fallback.py):
 * u = pinv(B_w) (-k omega - f0), scaled uniformly into [u_lo, u_up] */
static void safe_law(const at_real *x, at_real t, at_real *u)
{
    at_real f0[3], Bw[3 * NMPC_NU], G[9], L[9], y[3], z[3], a = AT_LIT(1.0);
    int i, j, l, ok = 1;
    for (i = 0; i < NMPC_NU; ++i) u[i] = clip(AT_LIT(0.0), nmpc_u_lo[i], nmpc_u_up[i]);
    if (nmpc_eval_safe(x, t, f0, Bw) != 0 || !aqp_all_finite(f0, 3) || !aqp_all_finite(Bw, 3 * NMPC_NU))
        return;
    /* pinv(B) = B' (B B')^-1 for B of full row rank (B col-major 3 x NU) */
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) {
            at_real acc = AT_LIT(0.0);
            for (l = 0; l < NMPC_NU; ++l) acc += Bw[i + 3 * l] * Bw[j + 3 * l];
            G[i * 3 + j] = acc;
        }
    {
        const at_real tr = G[0] + G[4] + G[8];
        for (i = 0; i < 3 && ok; ++i)
            for (j = 0; j <= i; ++j) {
                at_real v = G[i * 3 + j];
                for (l = 0; l < j; ++l) v -= L[i * 3 + l] * L[j * 3 + l];
                if (i == j) {
                    if (!(v > AT_LIT(1e-18) * tr)) {
                        ok = 0;
                        break;
                    }
                    L[i * 3 + i] = AT_SQRT(v);
                } else {
                    L[i * 3 + j] = v / L[j * 3 + j];
                }
            }
    }
    if (!ok) return;          /* rank-deficient B_w: the C safe law gives the zero command */
    for (i = 0; i < 3; ++i) y[i] = -NMPC_FB_GAIN * x[NMPC_IW + i] - f0[i];
    for (i = 0; i < 3; ++i) {          /* L L' z = y */
        at_real v = y[i];
        for (l = 0; l < i; ++l) v -= L[i * 3 + l] * z[l];
        z[i] = v / L[i * 3 + i];
    }
    for (i = 2; i >= 0; --i) {
        at_real v = z[i];
        for (l = i + 1; l < 3; ++l) v -= L[l * 3 + i] * z[l];
        z[i] = v / L[i * 3 + i];
    }
    for (l = 0; l < NMPC_NU; ++l) {
        at_real acc = AT_LIT(0.0);
        for (i = 0; i < 3; ++i) acc += Bw[i + 3 * l] * z[i];
        u[l] = acc;
    }
    for (l = 0; l < NMPC_NU; ++l) {
        at_real ratio = AT_INF;
        if (u[l] > AT_LIT(0.0)) ratio = nmpc_u_up[l] / u[l];
        else if (u[l] < AT_LIT(0.0)) ratio = nmpc_u_lo[l] / u[l];
        if (ratio < a) a = ratio;
    }
    if (a < AT_LIT(0.0)) a = AT_LIT(0.0);
    for (l = 0; l < NMPC_NU; ++l) {
        const at_real v = clip(a * u[l], nmpc_u_lo[l], nmpc_u_up[l]);
        u[l] = AT_ISFINITE(v) ? v : AT_LIT(0.0);
    }
}

static int fail(at_real t, const at_real *x, int status, at_real *u, nmpc_output *out)
{
    int j = -1, k, i;
    c_n_failures += 1;
    c_n_fallbacks += 1;
    if (c_have_plan && c_consecutive < NMPC_FB_MAX_SHIFTED) {
        const long jj = round_even((t - c_tplan) / NMPC_DT);
        if (jj >= 0 && jj < NMPC_N) j = (int)jj;
    }
    if (j >= 0) {
        for (i = 0; i < NMPC_NU; ++i)
            u[i] = clip(c_Uplan[j * NMPC_NU + i], nmpc_u_lo[i], nmpc_u_up[i]);
        shift_by(c_Xpred, c_Xplan, NMPC_N + 1, NMPC_NX, j);
        shift_by(c_Upred, c_Uplan, NMPC_N, NMPC_NU, j);
        out->fallback = NMPC_FALLBACK_SHIFTED_PLAN;
        c_n_shifted += 1;
        shift_by(c_Xbar, c_Xpred, NMPC_N + 1, NMPC_NX, 1);
        shift_by(c_Ubar, c_Upred, NMPC_N, NMPC_NU, 1);
    } else {
        safe_law(x, t, u);
        for (k = 0; k <= NMPC_N; ++k) memcpy(c_Xpred + k * NMPC_NX, x, sizeof(at_real) * NMPC_NX);
        for (k = 0; k < NMPC_N; ++k) memcpy(c_Upred + k * NMPC_NU, u, sizeof(at_real) * NMPC_NU);
        out->fallback = NMPC_FALLBACK_SAFE_LAW;
        c_n_safe += 1;
        memcpy(c_Xbar, c_Xpred, sizeof c_Xbar);
        memcpy(c_Ubar, c_Upred, sizeof c_Ubar);
    }
    c_consecutive += 1;
    c_have_xbar = 1;
    c_tnext = t + NMPC_DT;
    c_have_tnext = 1;
    c_prepared = 0;
    out->status = status;
    return status;
}

static void counters(nmpc_output *out)
{
    out->n_steps = c_n_steps;
    out->n_fallbacks = c_n_fallbacks;
    out->n_shifted = c_n_shifted;
    out->n_safe = c_n_safe;
    out->n_failures = c_n_failures;
}

int nmpc_step(at_real t, const at_real x_in[NMPC_NX], at_real u[NMPC_NU], nmpc_output *out)
{
    at_real x[NMPC_NX], dx0[NMPC_NX], nq = AT_LIT(0.0), dot = AT_LIT(0.0);
    int i, k, qs, rc;
    out->status = NMPC_SOLVED;
    out->fallback = NMPC_FALLBACK_NONE;
    out->qp_status = 0;
    out->qp_iterations = 0;
    out->kkt = AT_INF;
    for (i = 0; i < NMPC_NU; ++i) u[i] = clip(AT_LIT(0.0), nmpc_u_lo[i], nmpc_u_up[i]);
    /* input validation (the Python NMPC raises; here: error status, zero command, state kept) */
    if (!aqp_all_finite(x_in, NMPC_NX) || !AT_ISFINITE(t)) {
        out->status = NMPC_BAD_STATE;
        counters(out);
        return out->status;
    }
    for (i = 0; i < 4; ++i) nq += x_in[NMPC_IQ + i] * x_in[NMPC_IQ + i];
    nq = AT_SQRT(nq);
    if (!(AT_FABS(nq - AT_LIT(1.0)) <= NMPC_QUAT_TOL)) {
        out->status = NMPC_BAD_STATE;
        counters(out);
        return out->status;
    }
    for (i = 0; i < NMPC_NX; ++i) x[i] = x_in[i];
    for (i = 0; i < 4; ++i) x[NMPC_IQ + i] /= nq;
    c_n_steps += 1;
    if (!c_have_xbar) {      /* first step: xbar_k = x0, ubar_k = clip(u_ref) */
        for (k = 0; k <= NMPC_N; ++k) memcpy(c_Xbar + k * NMPC_NX, x, sizeof x);
        for (k = 0; k < NMPC_N; ++k)
            for (i = 0; i < NMPC_NU; ++i)
                c_Ubar[k * NMPC_NU + i] = clip(nmpc_u_ref[i], nmpc_u_lo[i], nmpc_u_up[i]);
        c_have_xbar = 1;
    }
    {
        const at_real tol = AT_LIT(1e-9) * (AT_FABS(t) > AT_LIT(1.0) ? AT_FABS(t) : AT_LIT(1.0));
        if (!c_prepared || AT_FABS(c_tdata - t) > tol) {
            if (c_prepared && c_have_plan) {  /* feedback at an unexpected time: re-shift */
                long j = round_even((t - c_tplan) / NMPC_DT);
                if (j < 0) j = 0;
                if (j > NMPC_N) j = NMPC_N;
                shift_by(c_Xbar, c_Xplan, NMPC_N + 1, NMPC_NX, (int)j);
                shift_by(c_Ubar, c_Uplan, NMPC_N, NMPC_NU, (int)j);
            }
            c_tnext = t;
            c_have_tnext = 1;
            prepare_at(t);
        }
    }
    if (!c_prepared) {
        rc = fail(t, x, NMPC_NONFINITE, u, out);
    } else {
        for (i = 0; i < 4; ++i) dot += x[NMPC_IQ + i] * c_Xbar[NMPC_IQ + i];
        if (dot < AT_LIT(0.0))
            for (i = 0; i < 4; ++i) x[NMPC_IQ + i] = -x[NMPC_IQ + i];
        for (i = 0; i < NMPC_NX; ++i) dx0[i] = x[i] - c_Xbar[i];
        qs = nmpc_feedback(dx0, c_dX, c_dU, NMPC_NS > 0 ? c_s : 0, &out->kkt,
                           &out->qp_iterations);
        out->qp_status = qs;
        if (qs != AQP_OK) {
            rc = fail(t, x, NMPC_QP_FAILED, u, out);
        } else {
            for (i = 0; i < (NMPC_N + 1) * NMPC_NX; ++i) c_Xpred[i] = c_Xbar[i] + c_dX[i];
            for (i = 0; i < NMPC_N * NMPC_NU; ++i) c_Upred[i] = c_Ubar[i] + c_dU[i];
            if (!aqp_all_finite(c_Xpred, (NMPC_N + 1) * NMPC_NX) ||
                !aqp_all_finite(c_Upred, NMPC_N * NMPC_NU)) {
                rc = fail(t, x, NMPC_NONFINITE, u, out);
            } else {    /* accept: apply clip(U_0), keep the plan, shift for the next step */
                for (i = 0; i < NMPC_NU; ++i) u[i] = clip(c_Upred[i], nmpc_u_lo[i], nmpc_u_up[i]);
                memcpy(c_Xplan, c_Xpred, sizeof c_Xplan);
                memcpy(c_Uplan, c_Upred, sizeof c_Uplan);
                c_tplan = t;
                c_have_plan = 1;
                c_consecutive = 0;
                shift_by(c_Xbar, c_Xpred, NMPC_N + 1, NMPC_NX, 1);
                shift_by(c_Ubar, c_Upred, NMPC_N, NMPC_NU, 1);
                c_tnext = t + NMPC_DT;
                c_have_tnext = 1;
                c_prepared = 0;
                rc = NMPC_SOLVED;
            }
        }
    }
    /* preparation for the next step (the RTI's prepare(), after the feedback) */
    if (c_have_tnext && c_have_xbar) prepare_at(c_tnext);
    counters(out);
    return rc;
}

/* aqp.h -- attopt's dense convex QP solver (Goldfarb-Idnani dual active set), C99, no malloc.
 *
 *   minimise    1/2 x' H x + g' x                       (H n x n, symmetric positive definite)
 *   subject to  Aeq x = beq                             (meq rows)
 *               lbx <= x <= ubx                         (per variable; |bound| >= AT_INF: none)
 *               lbA <= A x <= ubA                       (m general rows; |bound| >= AT_INF: none)
 *
 * All matrices are dense, row-major.  The caller provides the workspace: AQP_WORK_SIZE(n, meq, m)
 * reals and AQP_IWORK_SIZE(n, meq, m) ints, sized at compile time by the macros below (static
 * memory only).  Every loop is bounded (at most max_iter active-set changes), no recursion.
 *
 * The dual method starts from the unconstrained minimum and adds the most violated constraint
 * while keeping dual feasibility; it ends at the exact solution of the QP (a finite active-set
 * method: the answer is exact up to rounding), or reports why not in the status word.
 */
#ifndef AQP_H
#define AQP_H

#include "at_real.h"

/* status word: 0 = solved; otherwise an OR of the bits below */
#define AQP_OK 0
#define AQP_MAX_ITER 1          /* iteration cap reached: x is the last (dual-feasible) iterate */
#define AQP_INFEASIBLE 2        /* the constraints admit no point (primal infeasible) */
#define AQP_NONFINITE_INPUT 4   /* NaN/inf in H, g, A, Aeq, beq, or NaN in a bound */
#define AQP_NONFINITE_OUTPUT 8  /* the iterate became non-finite (then x is zeroed) */
#define AQP_NOT_CONVEX 16       /* H is not (numerically) positive definite */
#define AQP_BAD_DIMENSION 32    /* n < 1 or negative sizes */

#define AQP_WORK_SIZE(n, meq, m) (3 * (n) * (n) + 8 * (n) + 2 * (n) + 2 * (m) + (meq) + 8)
#define AQP_IWORK_SIZE(n, meq, m) ((n) + 4 * (n) + 4 * (m) + (meq) + 8)

typedef struct {
    int n;              /* variables */
    int meq;            /* equality rows */
    int m;              /* general inequality rows */
    const at_real *H;   /* n x n, row-major, only read; may be 0 with settings.factored = 1
                         * (the factor of aqp_factor is all the solve needs; the objective
                         * is then computed from it) */
    const at_real *g;   /* n */
    const at_real *Aeq; /* meq x n (may be 0 when meq = 0) */
    const at_real *beq; /* meq */
    const at_real *lbx; /* n, or 0 for none */
    const at_real *ubx; /* n, or 0 for none */
    const at_real *A;   /* m x n (may be 0 when m = 0) */
    const at_real *lbA; /* m, or 0 for none */
    const at_real *ubA; /* m, or 0 for none */
} aqp_problem;

typedef struct {
    int max_iter;       /* cap on active-set changes (adds + drops), e.g. 4 (n + m) */
    at_real feas_tol;   /* accepted constraint violation (absolute, units of the row) */
    int factored;       /* 1: work already holds the factor of H from aqp_factor (same H) */
    at_real *lam;       /* optional (2n + 2m): multipliers of lbx, ubx, lbA, ubA rows */
} aqp_settings;

typedef struct {
    int status;         /* AQP_* bits */
    int iterations;     /* active-set changes made */
    int n_active;       /* active constraints at exit (equalities included) */
    at_real objective;  /* 1/2 x'Hx + g'x at x */
    at_real max_violation; /* largest constraint violation at x (>= 0) */
} aqp_info;

/* default settings for a problem size */
aqp_settings aqp_default_settings(int n, int m);

/* AQP_WORK_SIZE / AQP_IWORK_SIZE as functions (for callers that size buffers at run time) */
int aqp_work_size(int n, int meq, int m);
/* 1 if the len entries of v are finite (v may be 0: then 1); branch-free, four chains */
int aqp_all_finite(const at_real *v, int len);
int aqp_iwork_size(int n, int meq, int m);

/* Factor H once (Cholesky, then J = L^-T) into work, for solves with settings.factored = 1
 * (e.g. in the preparation phase of an MPC step, before the state is known) */
int aqp_factor(const at_real *H, int n, at_real *work);
/* (H may be work itself, i.e. the matrix written into the first n x n entries of the workspace:
 *  the factorisation then runs in place and no separate copy of H is needed) */

/* Solve; x (n) receives the solution (or the last iterate, see status).  Returns info.status. */
int aqp_solve(const aqp_problem *prob, const aqp_settings *set, at_real *x, at_real *work,
              int *iwork, aqp_info *info);

#endif

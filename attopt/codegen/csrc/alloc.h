/* alloc.h -- reaction-wheel torque allocation as C99 (the QP of attopt.mpc.allocation for a
 * WheelAllocator with Saturation.SCALE), no malloc, bounded loops.
 *
 * Units and frames: torque_B and achieved_B in N m, body frame B; u = motor torques on the
 * wheels tau_w (N m), wheel order of the WheelArraySpec; h_w wheel momenta (N m s); omega_B
 * body rate (rad/s, B).  Effectiveness M = -A (3 x n, row-major), body torque = M u.
 *
 * Two exact stages: (1) the largest scale s in [0, 1] with M u = s T attainable within the
 * limits, from the facet normals of the attainable zonotope (closed form); (2) the minimum effort
 * 1/2 u' W u subject to M u = s T (times 1 - 1e-12 when s < 1) and lo <= u <= hi, solved by the
 * dense QP solver (aqp).  A command whose direction cannot be produced at all (s <= 1e-12) gets
 * the least torque error instead (bounded least squares, then least effort for that torque).
 */
#ifndef ALLOC_H
#define ALLOC_H

#include "at_real.h"

#define ALLOC_NMAX 12                 /* wheels at most */
#define ALLOC_FMAX (ALLOC_NMAX * (ALLOC_NMAX - 1)) /* facet normals at most (+-, pairs) */

/* status word */
#define ALLOC_SOLVED 0
#define ALLOC_SATURATED 1        /* command beyond reach: direction kept, scaled by s */
#define ALLOC_LEAST_ERROR 2      /* direction unreachable: least torque error */
#define ALLOC_ZERO_COMMAND 4     /* T = 0 */
#define ALLOC_FALLBACK 8         /* QP failed: clipped pseudo-inverse returned */
#define ALLOC_NONFINITE_INPUT 16 /* T, h_w or omega_B not finite: zero command returned */
#define ALLOC_INFEASIBLE_TOL 32  /* result misses the target by more than the tolerance */

typedef struct {
    int n;                        /* wheels */
    at_real M[3 * ALLOC_NMAX];    /* -A, row-major 3 x n */
    at_real w[ALLOC_NMAX];        /* effort weights */
    at_real pinv[ALLOC_NMAX * 3]; /* weighted pseudo-inverse (n x 3), for the fallback */
    at_real tmax[ALLOC_NMAX];     /* motor torque limit (N m) */
    int speed_limited;            /* torque-speed characteristic present */
    at_real sat_speed;            /* Omega_sat (rad/s) */
    at_real emf_gain[ALLOC_NMAX]; /* k = tau_max / (Omega_sat - Omega_knee) */
    at_real spin_inertia[ALLOC_NMAX]; /* I_s (kg m^2) */
    at_real dt;                   /* step for the momentum limit (s); <= 0: none */
    at_real hmax[ALLOC_NMAX];     /* momentum limit (N m s) */
    int nf;                       /* facet normals (unit, both signs) */
    at_real C[3 * ALLOC_FMAX];    /* row-major nf x 3 */
    int full_rank;                /* rank M = 3 */
    at_real range;                /* |(|M| d)| with d the nominal command range */
    at_real tolerance;            /* relative torque tolerance */
} alloc_config;

typedef struct {
    int status;                   /* ALLOC_* bits */
    at_real scale;                /* s */
    at_real error;                /* |M u - T| (N m) */
    int feasible;                 /* error <= tolerance * max(|T|, range) */
    int qp_iterations;
    int qp_status;                /* aqp status of the last QP (0 if none) */
} alloc_info;

/* Allocate torque_B.  h_w and omega_B may be 0 (then only the motor torque limit applies;
 * omega_B = 0 means zero body rate).  Returns info->status. */
int alloc_wheels(const alloc_config *cfg, const at_real torque_B[3], const at_real *h_w,
                 const at_real *omega_B, at_real *u, at_real achieved_B[3], alloc_info *info);

/* the per-call limits [lo, hi] (N m) of alloc_wheels (always containing 0) */
void alloc_wheel_limits(const alloc_config *cfg, const at_real *h_w, const at_real *omega_B,
                        at_real *lo, at_real *hi);

#endif

/* nmpc.h -- the real-time iteration (RTI) step of attopt.mpc.nmpc in C99: CasADi-generated
 * stage/node linearisations, condensing, the dense QP (aqp), full step, shift/warm start,
 * input validation, clipping and the NMPC's fallback (shifted plan, then rate damping).
 *
 * The maths is the one written in the docstring of attopt/mpc/nmpc/rti.py, operation for
 * operation up to the order of the additions (H = 2 Q_UU + 2 blkdiag(Ru'Ru), here by a backward
 * recursion instead of the cost rows M_k of the prediction matrices G_k, rows L = [L_h; L_c;
 * L_s] with the unbounded ones dropped, feedback QP in v = [dU; s]), and the failure handling
 * of attopt/mpc/nmpc/controller.py.  Sizes come from the generated nmpc_problem.h.
 *
 * Layouts (row-major, node-major): state x (NMPC_NX) in plant.x_layout order (q_BN scalar last,
 * omega_B rad/s body, actuator states SI), input u (NMPC_NU) in plant.u_layout order (SI),
 * Xbar / X_pred ((NMPC_N + 1) x NMPC_NX), Ubar / U_pred (NMPC_N x NMPC_NU), parameters P
 * ((NMPC_N + 1) x NMPC_NP) with p_k = [t_k (s), x_ref(t_k) (NMPC_NX), u_ref(t_k) (NMPC_NU)].
 * Static storage: one controller per program, not reentrant.
 */
#ifndef NMPC_H
#define NMPC_H

#include "at_real.h"
#include "nmpc_problem.h"

/* step status (the StepStatus of the Python NMPC) */
#define NMPC_SOLVED 0
#define NMPC_QP_FAILED 1
#define NMPC_NONFINITE 2
#define NMPC_BAD_STATE 3  /* x non-finite or |q| off by more than the tolerance: u = clip(0) */

/* fallback (the Fallback of the Python NMPC) */
#define NMPC_FALLBACK_NONE 0
#define NMPC_FALLBACK_SHIFTED_PLAN 1
#define NMPC_FALLBACK_SAFE_LAW 2

typedef struct {
    int status;          /* NMPC_SOLVED ... */
    int fallback;        /* NMPC_FALLBACK_* */
    int qp_status;       /* aqp status word of the QP (0 solved) */
    int qp_iterations;
    at_real kkt;         /* KKT residual of rti.py */
    int n_steps, n_fallbacks, n_shifted, n_safe, n_failures; /* counters since nmpc_reset */
} nmpc_output;

/* ---- low level: the engine (the Python backend "c" uses these two) ---------------------- */
/* linearise + condense at (Xbar, Ubar, P); returns 0, or NMPC_NONFINITE */
int nmpc_prepare(const at_real *Xbar, const at_real *Ubar, const at_real *P);
/* the QP for dx0 = x0 - xbar_0 (after nmpc_prepare): dX ((N+1) x NX), dU (N x NU), s (N x NS,
 * may be 0 when NS = 0); returns the aqp status word (0 solved) */
int nmpc_feedback(const at_real dx0[NMPC_NX], at_real *dX, at_real *dU, at_real *s,
                  at_real *kkt, int *qp_iterations);

/* ---- full controller step (regulation to the constant reference nmpc_x_ref/nmpc_u_ref) ---- */
void nmpc_reset(void);
/* one control step at time t (s) from the plant state x; u receives the input to apply
 * (clipped to the input box, finite in every case); returns out->status */
int nmpc_step(at_real t, const at_real x[NMPC_NX], at_real u[NMPC_NU], nmpc_output *out);
/* the predicted trajectory of the last step ((N+1) x NX and N x NU) */
const at_real *nmpc_x_pred(void);
const at_real *nmpc_u_pred(void);

#endif

/* mekf.h -- multiplicative EKF (attitude + gyro bias) as C99, the same maths as
 * attopt.estimation.mekf (see its module docstring for the model).  No malloc, no recursion.
 *
 * Conventions: quaternion q_BN scalar last [x, y, z, w], Hamilton product; error state
 * [dtheta (rad, body), dbeta (rad/s, body)], q_true = q_est (x) dq(dtheta); P row-major 6 x 6.
 * Units: rad, rad/s, s.
 */
#ifndef MEKF_H
#define MEKF_H

#include "at_real.h"

/* status of a call (>= 0 outcomes, < 0 errors; on an error the state is left unchanged except
 * where noted for MEKF_ERR_NONFINITE after a reset, exactly as the Python filter does) */
#define MEKF_ACCEPTED 0
#define MEKF_REJECTED 1     /* gated out */
#define MEKF_MISSING 2      /* no data (NaN input or zero measured vector); counted */
#define MEKF_RESET 3        /* filter reset, measurement taken ungated */
#define MEKF_GYRO_MISSING 4 /* propagate: non-finite gyro sample replaced by the last good one */
#define MEKF_ERR_INPUT -1   /* dt <= 0, sigma <= 0, zero reference vector, non-unit q_meas */
#define MEKF_ERR_NONFINITE -2 /* the step would make the state non-finite (left unchanged) */

typedef struct {
    at_real sigma_arw;        /* rad/s^1/2 */
    at_real sigma_rrw;        /* rad/s^3/2 */
    at_real sigma0_att;       /* rad */
    at_real gate[3];          /* chi-square gate for 1, 2, 3 degrees of freedom */
    int gating;               /* 0/1 */
    int reset_after_rejections; /* 0 disables */
    at_real underweighting;   /* Lear's factor p >= 0 */
    at_real underweighting_ratio;
} mekf_config;

typedef struct {
    int accepted, rejected, missing, resets, consecutive_rejected;
} mekf_sensor_stats;

typedef struct {
    at_real q[4];             /* q_BN, scalar last */
    at_real bias[3];          /* rad/s, body */
    at_real P[36];            /* error-state covariance, row-major */
    at_real last_gyro[3];     /* rad/s, body */
    int have_last_gyro;
    int gyro_missing;
    at_real t_s;              /* time propagated (s) */
} mekf_state;

/* propagate over dt_s (s) with one gyro sample omega_meas (rad/s, body; NaN: missing) */
int mekf_propagate(mekf_state *s, const mekf_config *c, const at_real omega_meas[3],
                   at_real dt_s);

/* update with a measured direction b_B (body) of the inertial direction r_N, noise sigma_rad;
 * nis and innovation[2] (rad) are written when not 0 */
int mekf_update_vector(mekf_state *s, const mekf_config *c, mekf_sensor_stats *st,
                       const at_real b_B[3], const at_real r_N[3], at_real sigma_rad,
                       at_real *nis, at_real innovation[2]);

/* update with a measured attitude q_meas_BN (scalar last, unit within 1e-6) with error
 * covariance R_B (3 x 3 row-major, rad^2, body); innovation[3] is the rotation vector (rad) */
int mekf_update_quaternion(mekf_state *s, const mekf_config *c, mekf_sensor_stats *st,
                           const at_real q_meas[4], const at_real R_B[9], at_real *nis,
                           at_real innovation[3]);

#endif

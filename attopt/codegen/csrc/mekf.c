/* mekf.c -- the MEKF of attopt.estimation.mekf in C99 (see mekf.h).  Operation by operation the
 * same maths as the Python filter (closed-form transition matrix, Farrenkopf process noise,
 * tangent-plane vector innovation, rotation-vector quaternion innovation, chi-square gating,
 * reset after repeated rejections, Lear's underweighting, Joseph-form covariance update). */
#include "mekf.h"

#include <string.h>

static void qmul(const at_real p[4], const at_real q[4], at_real out[4])
{
    const at_real px = p[0], py = p[1], pz = p[2], pw = p[3];
    const at_real qx = q[0], qy = q[1], qz = q[2], qw = q[3];
    out[0] = pw * qx + qw * px + py * qz - pz * qy;
    out[1] = pw * qy + qw * py + pz * qx - px * qz;
    out[2] = pw * qz + qw * pz + px * qy - py * qx;
    out[3] = pw * qw - px * qx - py * qy - pz * qz;
}

static void qexp(at_real vx, at_real vy, at_real vz, at_real out[4])
{
    const at_real a = AT_SQRT(vx * vx + vy * vy + vz * vz);
    at_real s, c;
    if (!AT_ISFINITE(a)) {
        out[0] = out[1] = out[2] = out[3] = a - a; /* NaN, caught by the callers' checks */
        return;
    }
    if (a < AT_LIT(1e-8)) {
        s = AT_LIT(0.5) - a * a / AT_LIT(48.0);
        c = AT_LIT(1.0) - a * a / AT_LIT(8.0);
    } else {
        s = AT_SIN(a / 2) / a;
        c = AT_COS(a / 2);
    }
    out[0] = s * vx;
    out[1] = s * vy;
    out[2] = s * vz;
    out[3] = c;
}

static void qnormalise(at_real q[4])
{
    const at_real n = AT_SQRT(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    q[0] /= n;
    q[1] /= n;
    q[2] /= n;
    q[3] /= n;
}

/* inverse of a symmetric positive-definite m x m (m = 2, 3) from its upper triangle; 0 if not */
static int inv_sym(const at_real *S, int m, at_real *Si)
{
    if (m == 2) {
        const at_real a = S[0], b = S[1], d = S[3];
        const at_real det = a * d - b * b;
        at_real inv;
        if (!(det > AT_LIT(0.0)) || !AT_ISFINITE(det)) return 0;
        inv = AT_LIT(1.0) / det;
        Si[0] = d * inv;
        Si[1] = -b * inv;
        Si[2] = -b * inv;
        Si[3] = a * inv;
        return 1;
    } else {
        const at_real a = S[0], b = S[1], c = S[2], d = S[4], e = S[5], f = S[8];
        const at_real c00 = d * f - e * e, c01 = c * e - b * f, c02 = b * e - c * d;
        const at_real det = a * c00 + b * c01 + c * c02;
        at_real c11, c12, c22, inv;
        if (!(det > AT_LIT(0.0)) || !AT_ISFINITE(det)) return 0;
        c11 = a * f - c * c;
        c12 = b * c - a * e;
        c22 = a * d - b * b;
        inv = AT_LIT(1.0) / det;
        Si[0] = c00 * inv;
        Si[1] = c01 * inv;
        Si[2] = c02 * inv;
        Si[3] = c01 * inv;
        Si[4] = c11 * inv;
        Si[5] = c12 * inv;
        Si[6] = c02 * inv;
        Si[7] = c12 * inv;
        Si[8] = c22 * inv;
        return 1;
    }
}

static void rotation_vector(const at_real qin[4], at_real v[3])
{
    at_real x = qin[0], y = qin[1], z = qin[2], w = qin[3], s, f;
    if (w < AT_LIT(0.0)) {
        x = -x;
        y = -y;
        z = -z;
        w = -w;
    }
    s = AT_SQRT(x * x + y * y + z * z);
    if (s < AT_LIT(1e-12)) f = w > AT_LIT(0.0) ? AT_LIT(2.0) / w : AT_LIT(2.0);
    else f = AT_LIT(2.0) * AT_ATAN2(s, w) / s;
    v[0] = f * x;
    v[1] = f * y;
    v[2] = f * z;
}

static int finite_n(const at_real *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!AT_ISFINITE(v[i])) return 0;
    return 1;
}

int mekf_propagate(mekf_state *s, const mekf_config *c, const at_real omega_meas[3],
                   at_real dt)
{
    at_real w[3], wx, wy, wz, q[4], dq[4], n2, th, c1, c2, c3, Phi[36], T[36], Pn[36];
    at_real xx, yy, zz, xy, xz, yz, sv2, su2, acc;
    int i, j, k, missing = 0;
    if (!(dt > AT_LIT(0.0)) || !AT_ISFINITE(dt)) return MEKF_ERR_INPUT;
    if (omega_meas != 0 && finite_n(omega_meas, 3)) {
        for (i = 0; i < 3; ++i) w[i] = s->last_gyro[i] = omega_meas[i];
        s->have_last_gyro = 1;
    } else {
        missing = 1;
        for (i = 0; i < 3; ++i) w[i] = s->have_last_gyro ? s->last_gyro[i] : s->bias[i];
    }
    wx = w[0] - s->bias[0];
    wy = w[1] - s->bias[1];
    wz = w[2] - s->bias[2];
    qexp(wx * dt, wy * dt, wz * dt, dq);
    qmul(s->q, dq, q);
    qnormalise(q);
    n2 = wx * wx + wy * wy + wz * wz;
    if (!AT_ISFINITE(n2 * dt)) {
        if (missing) s->gyro_missing += 1;
        return MEKF_ERR_NONFINITE;
    }
    th = AT_SQRT(n2) * dt;
    if (th < AT_LIT(1e-5)) {
        c1 = dt - (th * th) * dt / AT_LIT(6.0);
        c2 = dt * dt * (AT_LIT(0.5) - th * th / AT_LIT(24.0));
        c3 = dt * dt * dt * (AT_LIT(1.0) / AT_LIT(6.0) - th * th / AT_LIT(120.0));
    } else {
        const at_real wn = AT_SQRT(n2), sn = AT_SIN(th), cs = AT_COS(th);
        c1 = sn / wn;
        c2 = (AT_LIT(1.0) - cs) / n2;
        c3 = (th - sn) / (n2 * wn);
    }
    xx = wx * wx - n2;
    yy = wy * wy - n2;
    zz = wz * wz - n2;
    xy = wx * wy;
    xz = wx * wz;
    yz = wy * wz;
    memset(Phi, 0, sizeof Phi);
    Phi[0] = 1 + c2 * xx; Phi[1] = c1 * wz + c2 * xy; Phi[2] = -c1 * wy + c2 * xz;
    Phi[3] = -c3 * xx - dt; Phi[4] = -c2 * wz - c3 * xy; Phi[5] = c2 * wy - c3 * xz;
    Phi[6] = -c1 * wz + c2 * xy; Phi[7] = 1 + c2 * yy; Phi[8] = c1 * wx + c2 * yz;
    Phi[9] = c2 * wz - c3 * xy; Phi[10] = -c3 * yy - dt; Phi[11] = -c2 * wx - c3 * yz;
    Phi[12] = c1 * wy + c2 * xz; Phi[13] = -c1 * wx + c2 * yz; Phi[14] = 1 + c2 * zz;
    Phi[15] = -c2 * wy - c3 * xz; Phi[16] = c2 * wx - c3 * yz; Phi[17] = -c3 * zz - dt;
    Phi[21] = Phi[28] = Phi[35] = AT_LIT(1.0);
    /* T = Phi P, Pn = T Phi' */
    for (i = 0; i < 6; ++i)
        for (j = 0; j < 6; ++j) {
            acc = AT_LIT(0.0);
            for (k = 0; k < 6; ++k) acc += Phi[i * 6 + k] * s->P[k * 6 + j];
            T[i * 6 + j] = acc;
        }
    for (i = 0; i < 6; ++i)
        for (j = 0; j < 6; ++j) {
            acc = AT_LIT(0.0);
            for (k = 0; k < 6; ++k) acc += T[i * 6 + k] * Phi[j * 6 + k];
            Pn[i * 6 + j] = acc;
        }
    sv2 = c->sigma_arw * c->sigma_arw;
    su2 = c->sigma_rrw * c->sigma_rrw;
    for (i = 0; i < 3; ++i) {
        Pn[i * 6 + i] += sv2 * dt + su2 * (dt * dt * dt) / AT_LIT(3.0);
        Pn[i * 6 + i + 3] += -su2 * (dt * dt) / AT_LIT(2.0);
        Pn[(i + 3) * 6 + i] += -su2 * (dt * dt) / AT_LIT(2.0);
        Pn[(i + 3) * 6 + i + 3] += su2 * dt;
    }
    for (i = 0; i < 6; ++i)
        for (j = 0; j <= i; ++j) {
            const at_real v = (Pn[i * 6 + j] + Pn[j * 6 + i]) * AT_LIT(0.5);
            T[i * 6 + j] = T[j * 6 + i] = v;
        }
    if (missing) s->gyro_missing += 1;
    if (!finite_n(q, 4) || !finite_n(T, 36)) return MEKF_ERR_NONFINITE;
    memcpy(s->q, q, sizeof q);
    memcpy(s->P, T, sizeof T);
    s->t_s += dt;
    return missing ? MEKF_GYRO_MISSING : MEKF_ACCEPTED;
}

/* PHt (6 x m) and HPH (m x m) for H = [Hx, 0] (Hx m x 3, or identity when Hx == 0) */
static void project(const at_real *P, const at_real *Hx, int m, at_real *PHt, at_real *HPH)
{
    int i, j, k;
    for (i = 0; i < 6; ++i)
        for (j = 0; j < m; ++j) {
            if (Hx == 0) {
                PHt[i * m + j] = P[i * 6 + j];
            } else {
                at_real acc = AT_LIT(0.0);
                for (k = 0; k < 3; ++k) acc += P[i * 6 + k] * Hx[j * 3 + k];
                PHt[i * m + j] = acc;
            }
        }
    for (i = 0; i < m; ++i)
        for (j = 0; j < m; ++j) {
            if (Hx == 0) {
                HPH[i * m + j] = PHt[i * m + j];
            } else {
                at_real acc = AT_LIT(0.0);
                for (k = 0; k < 3; ++k) acc += Hx[i * 3 + k] * PHt[k * m + j];
                HPH[i * m + j] = acc;
            }
        }
}

static at_real trace(const at_real *M, int m)
{
    return m == 3 ? (M[0] + M[4]) + M[8] : M[0] + M[3];
}

static int gate_and_apply(mekf_state *s, const mekf_config *c, mekf_sensor_stats *st,
                          const at_real *y, const at_real *Hx, const at_real *R, int m,
                          at_real *nis_out)
{
    at_real PHt[18], HPH[9], S[9], Sinv[9], K[18], dx[6], A[36], AHt[18], KR[18], Pn[36];
    at_real q[4], dq[4], bias[3], nis = AT_LIT(0.0);
    int i, j, k, status = MEKF_ACCEPTED;
    project(s->P, Hx, m, PHt, HPH);
    for (i = 0; i < m * m; ++i) S[i] = HPH[i] + R[i];
    if (!inv_sym(S, m, Sinv)) return MEKF_ERR_NONFINITE;
    for (i = 0; i < m; ++i) {
        at_real acc = AT_LIT(0.0);
        for (j = 0; j < m; ++j) acc += Sinv[i * m + j] * y[j];
        nis += y[i] * acc;
    }
    if (nis_out != 0) *nis_out = nis;
    if (c->gating && !(nis <= c->gate[m - 1])) {
        at_real s0, yy = AT_LIT(0.0);
        st->consecutive_rejected += 1;
        if (!(c->reset_after_rejections > 0 &&
              st->consecutive_rejected > c->reset_after_rejections)) {
            st->rejected += 1;
            return MEKF_REJECTED;
        }
        for (i = 0; i < m; ++i) yy += y[i] * y[i];
        s0 = c->sigma0_att * c->sigma0_att;
        if (yy > s0) s0 = yy;
        for (i = 0; i < 6; ++i)
            for (j = 0; j < 6; ++j)
                if (i < 3 || j < 3) s->P[i * 6 + j] = AT_LIT(0.0);
        s->P[0] = s->P[7] = s->P[14] = s0;
        st->resets += 1;
        status = MEKF_RESET;
        project(s->P, Hx, m, PHt, HPH);
        for (i = 0; i < m * m; ++i) S[i] = HPH[i] + R[i];
        if (!inv_sym(S, m, Sinv)) return MEKF_ERR_NONFINITE;
    }
    if (c->underweighting > AT_LIT(0.0) &&
        trace(HPH, m) > c->underweighting_ratio * trace(R, m)) {
        at_real Ki[9];
        for (i = 0; i < m * m; ++i) S[i] = (AT_LIT(1.0) + c->underweighting) * HPH[i] + R[i];
        if (inv_sym(S, m, Ki))
            for (i = 0; i < m * m; ++i) Sinv[i] = Ki[i];
    }
    /* K = PHt Sinv, dx = K y */
    for (i = 0; i < 6; ++i) {
        at_real acc2 = AT_LIT(0.0);
        for (j = 0; j < m; ++j) {
            at_real acc = AT_LIT(0.0);
            for (k = 0; k < m; ++k) acc += PHt[i * m + k] * Sinv[k * m + j];
            K[i * m + j] = acc;
        }
        for (j = 0; j < m; ++j) acc2 += K[i * m + j] * y[j];
        dx[i] = acc2;
    }
    /* A = P - K PHt' ; AHt = A(:, :3) Hx' ; P = A - (AHt - K R) K' */
    for (i = 0; i < 6; ++i)
        for (j = 0; j < 6; ++j) {
            at_real acc = AT_LIT(0.0);
            for (k = 0; k < m; ++k) acc += K[i * m + k] * PHt[j * m + k];
            A[i * 6 + j] = s->P[i * 6 + j] - acc;
        }
    for (i = 0; i < 6; ++i)
        for (j = 0; j < m; ++j) {
            at_real acc = AT_LIT(0.0);
            if (Hx == 0) {
                acc = A[i * 6 + j];
            } else {
                for (k = 0; k < 3; ++k) acc += A[i * 6 + k] * Hx[j * 3 + k];
            }
            AHt[i * m + j] = acc;
            acc = AT_LIT(0.0);
            for (k = 0; k < m; ++k) acc += K[i * m + k] * R[k * m + j];
            KR[i * m + j] = AHt[i * m + j] - acc;
        }
    for (i = 0; i < 6; ++i)
        for (j = 0; j < 6; ++j) {
            at_real acc = AT_LIT(0.0);
            for (k = 0; k < m; ++k) acc += KR[i * m + k] * K[j * m + k];
            Pn[i * 6 + j] = A[i * 6 + j] - acc;
        }
    for (i = 0; i < 6; ++i)
        for (j = 0; j <= i; ++j) {
            const at_real v = (Pn[i * 6 + j] + Pn[j * 6 + i]) * AT_LIT(0.5);
            A[i * 6 + j] = A[j * 6 + i] = v;
        }
    qexp(dx[0], dx[1], dx[2], dq);
    qmul(s->q, dq, q);
    qnormalise(q);
    for (i = 0; i < 3; ++i) bias[i] = s->bias[i] + dx[3 + i];
    if (!finite_n(A, 36) || !finite_n(bias, 3) || !finite_n(q, 4)) return MEKF_ERR_NONFINITE;
    memcpy(s->P, A, sizeof A);
    memcpy(s->q, q, sizeof q);
    memcpy(s->bias, bias, sizeof bias);
    if (status == MEKF_ACCEPTED) st->accepted += 1;
    st->consecutive_rejected = 0;
    return status;
}

int mekf_update_vector(mekf_state *s, const mekf_config *c, mekf_sensor_stats *st,
                       const at_real b_B[3], const at_real r_N[3], at_real sigma_rad,
                       at_real *nis, at_real innovation[2])
{
    at_real bx, by, bz, rx, ry, rz, nb, nr, hx, hy, hz, ax, ay, az, e1[3], e2[3], n1, y[2];
    at_real Hx[6], R[4], A[9];
    const at_real *q = s->q;
    if (nis != 0) *nis = (at_real)NAN;
    if (b_B == 0 || r_N == 0 || !finite_n(b_B, 3) || !finite_n(r_N, 3) ||
        !AT_ISFINITE(sigma_rad)) {
        st->missing += 1;
        return MEKF_MISSING;
    }
    if (!(sigma_rad > AT_LIT(0.0))) return MEKF_ERR_INPUT;
    bx = b_B[0]; by = b_B[1]; bz = b_B[2];
    rx = r_N[0]; ry = r_N[1]; rz = r_N[2];
    nb = AT_SQRT(bx * bx + by * by + bz * bz);
    nr = AT_SQRT(rx * rx + ry * ry + rz * rz);
    if (nr == AT_LIT(0.0)) return MEKF_ERR_INPUT;
    if (nb == AT_LIT(0.0)) {
        st->missing += 1;
        return MEKF_MISSING;
    }
    bx /= nb; by /= nb; bz /= nb;
    rx /= nr; ry /= nr; rz /= nr;
    {
        const at_real x = q[0], yq = q[1], z = q[2], w = q[3];
        const at_real xx = x * x, yy = yq * yq, zz = z * z, ww = w * w;
        const at_real xy = x * yq, xz = x * z, yz = yq * z, wx = w * x, wy = w * yq, wz = w * z;
        A[0] = ww + xx - yy - zz; A[1] = 2 * (xy + wz); A[2] = 2 * (xz - wy);
        A[3] = 2 * (xy - wz); A[4] = ww - xx + yy - zz; A[5] = 2 * (yz + wx);
        A[6] = 2 * (xz + wy); A[7] = 2 * (yz - wx); A[8] = ww - xx - yy + zz;
    }
    hx = A[0] * rx + A[1] * ry + A[2] * rz;
    hy = A[3] * rx + A[4] * ry + A[5] * rz;
    hz = A[6] * rx + A[7] * ry + A[8] * rz;
    ax = AT_FABS(hx); ay = AT_FABS(hy); az = AT_FABS(hz);
    if (ax <= ay && ax <= az) {
        e1[0] = AT_LIT(0.0); e1[1] = hz; e1[2] = -hy;
    } else if (ay <= az) {
        e1[0] = -hz; e1[1] = AT_LIT(0.0); e1[2] = hx;
    } else {
        e1[0] = hy; e1[1] = -hx; e1[2] = AT_LIT(0.0);
    }
    n1 = AT_SQRT(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]);
    e1[0] /= n1; e1[1] /= n1; e1[2] /= n1;
    e2[0] = hy * e1[2] - hz * e1[1];
    e2[1] = hz * e1[0] - hx * e1[2];
    e2[2] = hx * e1[1] - hy * e1[0];
    y[0] = e1[0] * bx + e1[1] * by + e1[2] * bz;
    y[1] = e2[0] * bx + e2[1] * by + e2[2] * bz;
    if (innovation != 0) {
        innovation[0] = y[0];
        innovation[1] = y[1];
    }
    Hx[0] = -e2[0]; Hx[1] = -e2[1]; Hx[2] = -e2[2];
    Hx[3] = e1[0]; Hx[4] = e1[1]; Hx[5] = e1[2];
    R[0] = R[3] = sigma_rad * sigma_rad;
    R[1] = R[2] = AT_LIT(0.0);
    return gate_and_apply(s, c, st, y, Hx, R, 2, nis);
}

int mekf_update_quaternion(mekf_state *s, const mekf_config *c, mekf_sensor_stats *st,
                           const at_real q_meas[4], const at_real R_B[9], at_real *nis,
                           at_real innovation[3])
{
    at_real n, qm[4], qc[4], dq[4], y[3];
    if (nis != 0) *nis = (at_real)NAN;
    if (q_meas == 0 || !finite_n(q_meas, 4)) {
        st->missing += 1;
        return MEKF_MISSING;
    }
    if (R_B == 0 || !finite_n(R_B, 9)) return MEKF_ERR_INPUT;
    n = AT_SQRT(q_meas[0] * q_meas[0] + q_meas[1] * q_meas[1] + q_meas[2] * q_meas[2] +
                q_meas[3] * q_meas[3]);
    if (AT_FABS(n - AT_LIT(1.0)) > AT_LIT(1e-6)) return MEKF_ERR_INPUT;
    qm[0] = q_meas[0] / n; qm[1] = q_meas[1] / n; qm[2] = q_meas[2] / n; qm[3] = q_meas[3] / n;
    qc[0] = -s->q[0]; qc[1] = -s->q[1]; qc[2] = -s->q[2]; qc[3] = s->q[3];
    qmul(qc, qm, dq);
    rotation_vector(dq, y);
    if (innovation != 0) {
        innovation[0] = y[0];
        innovation[1] = y[1];
        innovation[2] = y[2];
    }
    return gate_and_apply(s, c, st, y, 0, R_B, 3, nis);
}

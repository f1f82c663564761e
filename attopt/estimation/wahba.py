"""Wahba's problem and its classic solutions, vectorised over a leading batch axis.

Given unit vectors measured in the body frame ``b_B[k, i]`` and the same directions known in the
inertial frame ``r_N[k, i]`` (problem ``k``, vector ``i``), with weights ``a[k, i] >= 0`` (usually
``1/sigma_i**2``), find the attitude ``A_BN`` (:mod:`attopt.dynamics` conventions: scalar-last
quaternion ``q_BN``, ``b_B = A_BN r_N``) that minimises

    J(A) = 1/2 sum_i a_i |b_i - A r_i|^2 = sum_i a_i - tr(A B^T),   B = sum_i a_i b_i r_i^T.

Solvers (all take ``(batch, n, 3)`` arrays, or ``(n, 3)`` for one problem):

``svd``          ``A = U diag(1, 1, det U det V) V^T`` from ``B = U S V^T`` (Markley 1988).
``q_method``     Davenport: eigenvector of the largest eigenvalue of the 4x4 matrix ``K``.
``quest``        (default) Shuster's QUEST, made exact where it is ill-conditioned: for two
                 observations the closed-form optimum (Markley 1999, no eigenvalue iteration,
                 exact for any weight ratio and separation); otherwise Newton iteration on
                 the characteristic polynomial of ``K`` for ``lambda_max`` and the quaternion
                 from the best-conditioned column of ``adj(lambda I - K)`` (Shuster's
                 Rodrigues form is column 4; picking the largest column generalises the method
                 of sequential rotations near 180 deg); where the polynomial's slope shows a
                 near-double root (eigenvalue gap below 1e-3 of ``sum a``), the q-method's
                 eigen decomposition instead. Tested to 1e-7 rad against a 40-digit optimum.
``quest_gibbs``  the notes' Gibbs-vector approximation ``lambda_max ~ sum a_i``:
                 ``g = ((sum a + sigma) I - S)^-1 z`` (exact for noise-free data).
``triad``        two vectors; the first is kept exactly, the second only fixes the phase.
``triad_symmetric``  the notes' ``p* = (p + q)/2``, ``q* = (p - q)/2`` variant (both vectors
                 contribute equally).
``algebraic``    ``A = S W V^T (V W V^T)^-1`` (the notes' ``S V^-1`` / pseudo-inverse, weighted),
                 re-orthonormalised to the nearest rotation; needs reference vectors spanning 3D.

Validity policy
---------------
A vector with weight exactly 0 is *absent*: it is ignored entirely (its components are not read),
which is how a ragged batch is padded and how a missing measurement is marked. For every problem
the used vectors are checked; a problem is invalid, with a reason in :class:`WahbaFlag`, if

* a used vector or a weight is NaN/Inf (``NONFINITE``), a weight is negative (``BAD_WEIGHT``);
* a used vector is not of unit norm within ``unit_tol`` (``NOT_UNIT``; pass ``normalize=True``
  to accept raw vectors such as magnetometer readings, of any finite magnitude), or is the zero
  vector (``ZERO_VECTOR``, also with ``normalize=True``);
* fewer than two vectors have positive weight (``TOO_FEW``);
* the body or reference vectors are (nearly) parallel, so the rotation about their common
  direction is unobservable (``UNOBSERVABLE``: the geometric spread ``observability`` is below
  ``sin(min_angle_rad / 2)``, which for two vectors means they are less than ``min_angle_rad``
  apart);
* the algebraic method's reference vectors do not span 3D (``COPLANAR``), or QUEST's Newton
  iteration did not converge or a solver gave no finite attitude (``NO_CONVERGENCE``).

With ``on_invalid="raise"`` (default) any invalid problem raises :class:`SpecError` naming the
first one and its reason; with ``on_invalid="flag"`` the solution carries ``valid = False`` and a
NaN quaternion for those problems (never a plausible but wrong attitude) and never raises for a
per-problem defect, whatever the method: flagged problems are replaced by a harmless dummy
before any solver sees them. Shapes that cannot be interpreted raise :class:`DimensionError` in
both modes. The scalar options (``unit_tol >= 0``, ``min_angle_rad`` in ``[0, pi)``) are checked
by :func:`attopt.validate.checked` (``SpecError`` naming the option, also for NaN); the arrays
are left to the per-problem policy above, so a batch is never refused for one bad problem in
``"flag"`` mode. Only the weights' ratios matter: they are divided by their per-problem maximum
first, so weights up to the float maximum (whose sum overflows) or subnormal ones are exact.

Batches are processed in chunks of :data:`CHUNK` problems (temporaries stay in the CPU cache);
the default path is about 3x faster than a plain vectorised ``numpy.linalg.eigh`` q-method on
two- and three-vector problems (``benchmarks/bench_wahba.py``).

The attitude accuracy itself is given by :func:`wahba_covariance` (Shuster's QUEST measurement
model), valid when the weights are ``1/sigma^2``.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), sections
"Attitude determination": "Geometrical methods", "Algebraic methods" and "Statistical methods"
(pp. 32-38); see docs/references.md.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from attopt.dynamics.quaternion import dcm_to_quat, quat_positive
from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.validate import NonFiniteArgument, checked

__all__ = [
    "WahbaFlag", "WahbaSolution", "METHODS", "solve_wahba", "wahba_svd", "q_method", "quest",
    "quest_gibbs", "triad", "triad_symmetric", "algebraic", "attitude_profile_matrix",
    "davenport_matrix", "wahba_covariance", "wahba_loss",
]


class WahbaFlag(enum.IntFlag):
    """Reasons a Wahba problem has no trustworthy solution (bits, OR-ed per problem)."""

    OK = 0
    NONFINITE = 1
    NOT_UNIT = 2
    BAD_WEIGHT = 4
    TOO_FEW = 8
    UNOBSERVABLE = 16
    COPLANAR = 32
    NO_CONVERGENCE = 64
    ZERO_VECTOR = 128

    def describe(self) -> str:
        """Human-readable list of the reasons set in this flag."""
        text = {
            WahbaFlag.NONFINITE: "NaN or Inf in a used vector or weight",
            WahbaFlag.NOT_UNIT: "a used vector is not of unit norm (pass normalize=True for raw "
                                "vectors)",
            WahbaFlag.BAD_WEIGHT: "a weight is negative",
            WahbaFlag.TOO_FEW: "fewer than two vectors with positive weight",
            WahbaFlag.UNOBSERVABLE: "vectors are (nearly) parallel: the rotation about them is "
                                    "unobservable",
            WahbaFlag.COPLANAR: "reference vectors do not span 3D (algebraic method needs three "
                                "independent directions; use TRIAD or a statistical method)",
            WahbaFlag.NO_CONVERGENCE: "the solver did not converge (QUEST's Newton iteration) or "
                                      "gave no finite attitude",
            WahbaFlag.ZERO_VECTOR: "a used vector is the zero vector (no direction)",
        }
        return "; ".join(t for f, t in text.items() if f in self) or "ok"


@dataclass(frozen=True, eq=False)
class WahbaSolution:
    """Solution of a batch of Wahba problems.

    Attributes
    ----------
    q_BN : ndarray, shape (batch, 4) (or (4,) for a single problem)
        Attitude quaternion, scalar last, ``q4 >= 0``; NaN where ``valid`` is False.
    valid : ndarray of bool, shape (batch,)
    flags : ndarray of int, shape (batch,)
        :class:`WahbaFlag` bits; 0 where valid.
    observability : ndarray, shape (batch,)
        Geometric spread of the used vectors, ``sqrt(1 - lambda_max(mean b b^T))`` (the smaller
        of body and reference sets); ``sin(theta/2)`` for two vectors ``theta`` apart, 0 when
        all are parallel. Dimensionless.
    loss : ndarray, shape (batch,)
        Wahba loss ``sum a_i (1 - b_i . A r_i)``, evaluated as ``1/2 sum a_i |b_i - A r_i|^2``
        (no cancellation), at the solution (units of the weights; with
        ``a = 1/sigma^2``, ``2 loss`` is approximately chi-square with ``2n - 3`` dof).
    method : str
    """

    q_BN: np.ndarray
    valid: np.ndarray
    flags: np.ndarray
    observability: np.ndarray
    loss: np.ndarray
    method: str

    def reasons(self, k: int = 0) -> str:
        """Why problem ``k`` is invalid (``"ok"`` if it is valid)."""
        return WahbaFlag(int(np.atleast_1d(self.flags)[k])).describe()


# ----------------------------------------------------------------------------- input handling

def _shapes(b_B, r_N, weights, min_angle_rad):
    """Interpret the shapes: ``(b, r, a, single)`` with ``b``, ``r`` (nb, n, 3) and ``a``
    (nb, n); :class:`DimensionError` for shapes that cannot be interpreted."""
    b = np.asarray(b_B, dtype=float)
    r = np.asarray(r_N, dtype=float)
    single = b.ndim == 2
    if single:
        b, r = b[None], r[None]
    if b.ndim != 3 or b.shape[-1] != 3:
        raise DimensionError(f"b_B must have shape (batch, n, 3) or (n, 3), got {np.shape(b_B)}",
                             field="b_B")
    if r.shape != b.shape:
        raise DimensionError(f"r_N must have the shape of b_B {b.shape}, got {np.shape(r_N)}",
                             field="r_N")
    nb, n = b.shape[:2]
    if weights is None:
        a = np.ones((nb, n))
    else:
        a = np.asarray(weights, dtype=float)
        if single and a.ndim == 1:
            a = a[None]
        if a.ndim == 1 and a.shape == (n,):
            a = np.broadcast_to(a, (nb, n))
        if a.shape != (nb, n):
            raise DimensionError(f"weights must have shape (batch, n) = {(nb, n)} or (n,), got "
                                 f"{np.shape(weights)}", field="weights")
    if not np.isfinite(min_angle_rad) or not 0 <= min_angle_rad < np.pi:
        raise SpecError(f"min_angle_rad must be in [0, pi), got {min_angle_rad}",
                        field="min_angle_rad")
    return b, r, a, single


def _prepare(b, r, a, *, unit_tol, normalize, min_angle_rad):
    """Validate one chunk (arrays from :func:`_shapes`); return sanitised arrays and the
    per-problem flags.

    Every problem with a flag is replaced, in the returned arrays, by a harmless well-posed
    dummy (two orthogonal unit vectors, unit weights), so the solver cores never see a defect
    and cannot raise on one (its answer is discarded: NaN quaternion, ``valid = False``).
    Weights are returned divided by their per-problem maximum (the attitude depends only on
    their ratios; this keeps sums finite for weights up to the float maximum) together with
    that maximum, for the loss in the caller's units."""
    nb, n = b.shape[:2]
    if n < 2:  # no vector or one: pad with absent slots (TOO_FEW is flagged below)
        pad = 2 - n
        b = np.concatenate([b, np.zeros((nb, pad, 3))], 1)
        r = np.concatenate([r, np.zeros((nb, pad, 3))], 1)
        a = np.concatenate([a, np.zeros((nb, pad))], 1)
        n = 2
    flags = np.zeros(nb, dtype=np.int64)
    a_ok = np.isfinite(a)
    used = a_ok & (a > 0)
    all_used = bool(used.all())
    if not a_ok.all():
        flags |= np.where(np.any(~a_ok, axis=1), int(WahbaFlag.NONFINITE), 0)
    if (a < 0).any():
        flags |= np.where(np.any(a < 0, axis=1), int(WahbaFlag.BAD_WEIGHT), 0)
    if not all_used:
        # absent vectors are never read: replace them by a harmless unit vector
        a = np.where(used, a, 0.0)
        b = np.where(used[..., None], b, _FILL)
        r = np.where(used[..., None], r, _FILL)
    if not (np.isfinite(b).all() and np.isfinite(r).all()):
        finite = np.isfinite(b).all(-1) & np.isfinite(r).all(-1)
        flags |= np.where(np.any(~finite, axis=1), int(WahbaFlag.NONFINITE), 0)
        b = np.where(finite[..., None], b, _FILL)
        r = np.where(finite[..., None], r, _FILL)
    if normalize:
        # scale by the largest component first: no overflow or underflow of |v|^2
        mb, mr = np.abs(b).max(-1), np.abs(r).max(-1)
        zb, zr = mb == 0, mr == 0
        if zb.any() or zr.any():
            flags |= np.where(np.any((zb | zr) & used, axis=1), int(WahbaFlag.ZERO_VECTOR), 0)
            b = np.where(zb[..., None], _FILL, b)
            r = np.where(zr[..., None], _FILL, r)
            mb, mr = np.where(zb, 1.0, mb), np.where(zr, 1.0, mr)
        b = b / mb[..., None]
        r = r / mr[..., None]
        b = b / np.sqrt(_dot(b, b))[..., None]
        r = r / np.sqrt(_dot(r, r))[..., None]
    else:
        nb2, nr2 = _dot(b, b), _dot(r, r)
        # |v|^2 - 1 ~ 2 (|v| - 1): compare squared norms to avoid two square roots
        bad = (np.abs(nb2 - 1) > 2 * unit_tol) | (np.abs(nr2 - 1) > 2 * unit_tol)
        if bad.any():
            flags |= np.where(np.any(bad & used, axis=1), int(WahbaFlag.NOT_UNIT), 0)
            zero = (nb2 == 0) | (nr2 == 0)
            flags |= np.where(np.any(zero & used, axis=1), int(WahbaFlag.ZERO_VECTOR), 0)
            nb2 = np.where(bad, 1.0, nb2)
            nr2 = np.where(bad, 1.0, nr2)
        if np.abs(nb2 - 1).max(initial=0) > 1e-15 or np.abs(nr2 - 1).max(initial=0) > 1e-15:
            b = b / np.sqrt(nb2)[..., None]
            r = r / np.sqrt(nr2)[..., None]
    count = np.full(nb, n) if all_used else _rowsum(used.astype(np.int64))
    if not all_used:
        flags |= np.where(count < 2, int(WahbaFlag.TOO_FEW), 0)
    if n == 2 and all_used:  # two vectors: the spread is sin(theta/2) (theta <= 90)
        obs = np.sqrt(0.5 * np.maximum(0.0, 1.0 - np.abs(_dot(b[:, 0], b[:, 1]))))
        obs = np.minimum(obs, np.sqrt(0.5 * np.maximum(0.0, 1.0 - np.abs(
            _dot(r[:, 0], r[:, 1])))))
    else:
        u = used / np.maximum(count, 1)[:, None]
        obs = np.minimum(_spread(b, u), _spread(r, u))
    flags |= np.where((count >= 2) & (obs <= np.sin(min_angle_rad / 2)),
                      int(WahbaFlag.UNOBSERVABLE), 0)
    bad = flags != 0
    a = np.array(a, dtype=float)  # own copy (may be a broadcast view)
    if bad.any():
        b, r = b.copy(), r.copy()
        b[bad] = _DUMMY_V[:n]
        r[bad] = _DUMMY_V[:n]
        a[bad] = _DUMMY_W[:n]
    amax = _rowmax(a)
    a /= amax[:, None]
    return b, r, a, amax, flags, obs


_FILL = np.array([1.0, 0.0, 0.0])
_DUMMY_V = np.vstack([np.eye(3)[:2], np.tile(_FILL, (1000, 1))])
_DUMMY_W = np.r_[1.0, 1.0, np.zeros(1000)]


def _rowsum(p):
    """``p.sum(1)`` for (nb, n) arrays; explicit column adds for short rows (numpy's reduction
    over a short inner axis is several times slower)."""
    n = p.shape[1]
    if n > 6:
        return p.sum(1)
    out = p[:, 0] + p[:, 1] if n >= 2 else p[:, 0].copy()
    for i in range(2, n):
        out += p[:, i]
    return out


def _rowmax(p):
    """``p.max(1)`` for (nb, n) arrays (see :func:`_rowsum`)."""
    n = p.shape[1]
    if n > 6:
        return p.max(1)
    out = p[:, 0].copy()
    for i in range(1, n):
        np.maximum(out, p[:, i], out=out)
    return out


def _dot(u, v):
    """Dot product over the last axis (length 3), component-wise (faster than einsum)."""
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def _spread(v, u):
    """``sqrt(1 - lambda_max(sum_i u_i v_i v_i^T))`` for unit ``v`` and weights summing to 1."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    ux, uy = u * x, u * y
    m = (_rowsum(ux * x), _rowsum(uy * y), _rowsum(u * z * z),
         _rowsum(ux * y), _rowsum(ux * z), _rowsum(uy * z))
    return np.sqrt(np.clip(1.0 - _sym3_max_eig(*m), 0.0, None))


def _sym3_max_eig(m00, m11, m22, m01, m02, m12):
    """Largest eigenvalue of symmetric 3x3 matrices from their six entries (closed-form
    trigonometric solution)."""
    q = (m00 + m11 + m22) / 3
    p1 = m01 ** 2 + m02 ** 2 + m12 ** 2
    d0, d1, d2 = m00 - q, m11 - q, m22 - q
    p = np.sqrt((d0 ** 2 + d1 ** 2 + d2 ** 2 + 2 * p1) / 6)
    ps = np.where(p > 0, p, 1.0)
    det = d0 * (d1 * d2 - m12 ** 2) - m01 * (m01 * d2 - m12 * m02) + m02 * (m01 * m12 - d1 * m02)
    rr = np.clip(det / (2 * ps ** 3), -1.0, 1.0)
    return q + 2 * p * np.cos(np.arccos(rr) / 3)


def _finish(q, flags, obs, loss, single, method, on_invalid):
    valid = flags == 0
    if on_invalid == "raise" and not np.all(valid):
        k = int(np.flatnonzero(~valid)[0])
        raise SpecError(f"Wahba problem {k} ({method}): {WahbaFlag(int(flags[k])).describe()}"
                        f" ({int(np.sum(~valid))} of {valid.size} problems invalid; pass "
                        "on_invalid='flag' to get per-problem flags)", field="b_B")
    if not valid.all():
        q = np.where(valid[:, None], q, np.nan)
        loss = np.where(valid, loss, np.nan)
    if single:
        return WahbaSolution(q[0], valid[0], flags[0], obs[0], loss[0], method)
    return WahbaSolution(q, valid, flags, obs, loss, method)


#: problems per chunk: the temporaries of a chunk stay in the CPU cache (measured ~1.5x faster
#: than whole-batch arrays at 100,000 problems)
CHUNK = 8192


def _dcm_parts(q):
    """The nine entries of ``A_BN(q)`` (row-major), component arrays."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    xx, yy, zz, ww = x * x, y * y, z * z, w * w
    xy, xz, yz, xw, yw, zw = x * y, x * z, y * z, x * w, y * w, z * w
    return (ww + xx - yy - zz, 2 * (xy + zw), 2 * (xz - yw),
            2 * (xy - zw), ww - xx + yy - zz, 2 * (yz + xw),
            2 * (xz + yw), 2 * (yz - xw), ww - xx - yy + zz)


def _loss(q, b, r, a):
    """``sum_i a_i (1 - b_i . A r_i) = 1/2 sum_i a_i |b_i - A r_i|^2`` (unit vectors; the
    second form has no cancellation for small residuals)."""
    A = _dcm_parts(q)
    out = np.zeros(len(q))
    for i in range(b.shape[1]):
        rx, ry, rz = r[:, i, 0], r[:, i, 1], r[:, i, 2]
        ex = b[:, i, 0] - (A[0] * rx + A[1] * ry + A[2] * rz)
        ey = b[:, i, 1] - (A[3] * rx + A[4] * ry + A[5] * rz)
        ez = b[:, i, 2] - (A[6] * rx + A[7] * ry + A[8] * rz)
        out += a[:, i] * (ex * ex + ey * ey + ez * ez)
    return 0.5 * out


# ----------------------------------------------------------------------------- building blocks

@checked(nonneg=("weights",))
def attitude_profile_matrix(b_B, r_N, weights):
    """``B = sum_i a_i b_i r_i^T``; shapes (batch, n, 3), (batch, n, 3), (batch, n) -> (batch, 3, 3)
    (or (n, 3), (n, 3), (n,) -> (3, 3)); body-frame ``b``, inertial ``r``, units of the
    weights (``a >= 0``).

    Arguments are checked (finite, ``weights >= 0``, shapes: :class:`DimensionError` naming the
    argument); unit norms and observability are not (:func:`solve_wahba` does that).
    """
    b_B = np.asarray(b_B, float)
    r, a = np.shape(r_N), np.shape(weights)
    if b_B.ndim < 2 or b_B.shape[-1] != 3:
        raise DimensionError(f"b_B must have shape (batch, n, 3) or (n, 3), got {b_B.shape}",
                             field="b_B")
    if r != b_B.shape:
        raise DimensionError(f"r_N must have the shape of b_B {b_B.shape}, got {r}", field="r_N")
    if a != b_B.shape[:-1]:
        raise DimensionError(f"weights must have shape {b_B.shape[:-1]}, got {a}",
                             field="weights")
    return np.matmul(np.swapaxes(b_B * np.asarray(weights, float)[..., None], -1, -2),
                     np.asarray(r_N, float))


@checked
def davenport_matrix(B):
    """Davenport's ``K`` (batch, 4, 4) for scalar-last quaternions: ``q^T K q = tr(A B^T)``.

    ``K = [[S - sigma I, z], [z^T, sigma]]`` with ``S = B + B^T``, ``sigma = tr B`` and
    ``z = [B23 - B32, B31 - B13, B12 - B21]`` (course notes, statistical methods). ``B``:
    attitude profile matrix (batch, 3, 3) or (3, 3) (body x inertial, units of the weights),
    finite (checked); a wrong shape is a :class:`DimensionError` naming ``B``.
    """
    B = np.asarray(B, float)
    if B.ndim < 2 or B.shape[-2:] != (3, 3):
        raise DimensionError(f"B must have shape (batch, 3, 3) or (3, 3), got {B.shape}",
                             field="B")
    S = B + np.swapaxes(B, -1, -2)
    sig = np.trace(B, axis1=-2, axis2=-1)
    z = _axial(B)
    K = np.empty(B.shape[:-2] + (4, 4))
    K[..., :3, :3] = S - sig[..., None, None] * np.eye(3)
    K[..., :3, 3] = z
    K[..., 3, :3] = z
    K[..., 3, 3] = sig
    return K


def _axial(B):
    return np.stack([B[..., 1, 2] - B[..., 2, 1], B[..., 2, 0] - B[..., 0, 2],
                     B[..., 0, 1] - B[..., 1, 0]], -1)


def _nearest_rotation(M):
    """Nearest proper rotation (Frobenius) to each 3x3 ``M``: ``U diag(1, 1, det U V) V^T``."""
    U, _, Vt = np.linalg.svd(M)
    d = np.linalg.det(U) * np.linalg.det(Vt)
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


# ----------------------------------------------------------------------------- solvers (core)

def _svd_core(b, r, a):
    B = attitude_profile_matrix(b, r, a)
    return dcm_to_quat(_nearest_rotation(B)), np.zeros(len(B), dtype=np.int64)


def _qmethod_core(b, r, a):
    s = a.sum(1)
    B = attitude_profile_matrix(b, r, a / np.where(s > 0, s, 1)[:, None])
    _, vec = np.linalg.eigh(davenport_matrix(B))
    return vec[..., :, -1], np.zeros(len(B), dtype=np.int64)


def _profile_parts(b, r, a):
    """The nine entries of ``B = sum_i a_i b_i r_i^T`` (row-major), component arrays (nb,)."""
    out = []
    for i in range(3):
        ab = a * b[:, :, i]
        for j in range(3):
            p = ab * r[:, :, j]
            out.append(_rowsum(p))
    return out


def _two_vector_optimal(b, r, a):
    """Exact Wahba optimum for two observations in closed form (Markley, "Attitude
    determination using two vector measurements", 1999): with ``b3 = b1 x b2 / |b1 x b2|``,
    ``r3`` alike and ``lambda = sqrt(a1^2 + a2^2 + 2 a1 a2 [(b1.b2)(r1.r2) + |b1 x b2||r1 x
    r2|])``, ``A = b3 r3^T + a1/lambda [b1 r1^T + (b1 x b3)(r1 x r3)^T] + a2/lambda [b2 r2^T +
    (b2 x b3)(r2 x r3)^T]``. Every term is well conditioned for any weight ratio and any
    separation the observability check accepts (no eigenvalue iteration). Uses the first two
    used vectors of each problem; returns ``q_BN`` (nb, 4)."""
    if b.shape[1] == 2:
        b1, b2, r1, r2, a1, a2 = b[:, 0], b[:, 1], r[:, 0], r[:, 1], a[:, 0], a[:, 1]
    else:
        b1, b2, r1, r2, a1, a2 = _first_two(b, r, a)
    b3, r3 = np.cross(b1, b2), np.cross(r1, r2)
    nb3, nr3 = np.sqrt(_dot(b3, b3)), np.sqrt(_dot(r3, r3))
    b3, r3 = b3 / nb3[:, None], r3 / nr3[:, None]
    lam = np.sqrt(a1 * a1 + a2 * a2 + 2 * a1 * a2 * (_dot(b1, b2) * _dot(r1, r2) + nb3 * nr3))
    c1, c2 = (a1 / lam)[:, None, None], (a2 / lam)[:, None, None]

    def outer(u, v):
        return u[:, :, None] * v[:, None, :]

    A = (outer(b3, r3) + c1 * (outer(b1, r1) + outer(np.cross(b1, b3), np.cross(r1, r3)))
         + c2 * (outer(b2, r2) + outer(np.cross(b2, b3), np.cross(r2, r3))))
    return dcm_to_quat(A)


def _first_two(b, r, a):
    order = np.argsort(a <= 0, axis=1, kind="stable")[:, :2]
    idx = np.arange(len(b))[:, None]
    b2, r2, a2 = b[idx, order], r[idx, order], a[idx, order]
    return b2[:, 0], b2[:, 1], r2[:, 0], r2[:, 1], a2[:, 0], a2[:, 1]


def _adj4_best_column(h00, h01, h02, h03, h11, h12, h13, h22, h23, h33):
    """For symmetric 4x4 ``H`` (upper entries), the column of ``adj(H)`` with the largest
    diagonal entry. At an eigenvalue, ``adj(lambda I - K) = prod_{j != 1}(lambda - lambda_j)
    q q^T``, so every column is proportional to ``q`` and the one with the largest ``|q_j|``
    is the best conditioned: the generalisation of Shuster's method of sequential rotations
    (QUEST's Rodrigues formula is column 4). Laplace expansion in 2x2 minors."""
    s0 = h00 * h11 - h01 * h01
    s1 = h00 * h12 - h01 * h02
    s2 = h00 * h13 - h01 * h03
    s3 = h01 * h12 - h11 * h02
    s4 = h01 * h13 - h11 * h03
    s5 = h02 * h13 - h12 * h03
    c5 = h22 * h33 - h23 * h23
    c4 = h12 * h33 - h13 * h23
    c3 = h12 * h23 - h13 * h22
    c2 = h02 * h33 - h03 * h23
    c1 = h02 * h23 - h03 * h22
    c0 = h02 * h13 - h03 * h12
    d0 = h11 * c5 - h12 * c4 + h13 * c3
    d1 = h00 * c5 - h02 * c2 + h03 * c1
    d2 = h03 * s4 - h13 * s2 + h33 * s0
    d3 = h02 * s3 - h12 * s1 + h22 * s0
    col = [  # adj columns j = 0..3 (symmetric: row j of adj)
        (d0, -h01 * c5 + h02 * c4 - h03 * c3, h13 * s5 - h23 * s4 + h33 * s3,
         -h12 * s5 + h22 * s4 - h23 * s3),
        (-h01 * c5 + h12 * c2 - h13 * c1, d1, -h03 * s5 + h23 * s2 - h33 * s1,
         h02 * s5 - h22 * s2 + h23 * s1),
        (h01 * c4 - h11 * c2 + h13 * c0, -h00 * c4 + h01 * c2 - h03 * c0, d2,
         -h02 * s4 + h12 * s2 - h23 * s0),
        (-h01 * c3 + h11 * c1 - h12 * c0, h00 * c3 - h01 * c1 + h02 * c0,
         -h03 * s3 + h13 * s1 - h23 * s0, d3),
    ]
    j = np.argmax(np.abs(np.stack([d0, d1, d2, d3])), axis=0)
    q = np.empty((len(j), 4))
    for k in range(4):
        q[:, k] = np.choose(j, [col[0][k], col[1][k], col[2][k], col[3][k]])
    return q


def _quest_core(b, r, a, *, newton=True, max_iter=30, tol=1e-13, gap_min=1e-3):
    """QUEST for a batch (weights normalised to sum 1 inside).

    * two observations: the exact closed form :func:`_two_vector_optimal`;
    * otherwise ``lambda_max`` by Newton on the characteristic polynomial from 1 (with
      ``newton=False`` the notes' approximation ``lambda_max = 1``), then ``q`` from the best
      column of ``adj(lambda I - K)`` (:func:`_adj4_best_column`);
    * where the eigenvalue gap is small the Newton root is not accurate enough (a near-double
      root): the characteristic polynomial's slope bounds the gap from below,
      ``lambda_1 - lambda_2 >= f'(lambda_1) / 4`` (all ``|lambda_j| <= sum a = 1``), and where
      that bound is below ``gap_min`` the problem is solved by the q-method (symmetric eigen
      decomposition) instead.
    """
    nb, n = a.shape
    an = a / _rowsum(a)[:, None]
    q = np.empty((nb, 4))
    flags = np.zeros(nb, dtype=np.int64)
    rest = np.ones(nb, dtype=bool)
    if newton:
        two = _rowsum(an > 0) == 2
        if two.all():
            return _two_vector_optimal(b, r, an), flags
        if two.any():
            q[two] = _two_vector_optimal(b[two], r[two], an[two])
            rest = ~two
    bb, rr, aa = (b, r, an) if rest.all() else (b[rest], r[rest], an[rest])
    B00, B01, B02, B10, B11, B12, B20, B21, B22 = _profile_parts(bb, rr, aa)
    sig = B00 + B11 + B22
    S00, S11, S22 = 2 * B00, 2 * B11, 2 * B22
    S01, S02, S12 = B01 + B10, B02 + B20, B12 + B21
    z0, z1, z2 = B12 - B21, B20 - B02, B01 - B10
    if newton:
        kappa = S00 * S11 - S01 * S01 + S00 * S22 - S02 * S02 + S11 * S22 - S12 * S12
        delta = (S00 * (S11 * S22 - S12 * S12) - S01 * (S01 * S22 - S12 * S02)
                 + S02 * (S01 * S12 - S11 * S02))
        Sz0 = S00 * z0 + S01 * z1 + S02 * z2
        Sz1 = S01 * z0 + S11 * z1 + S12 * z2
        Sz2 = S02 * z0 + S12 * z1 + S22 * z2
        ca = sig * sig - kappa
        cb = sig * sig + z0 * z0 + z1 * z1 + z2 * z2
        cc = delta + z0 * Sz0 + z1 * Sz1 + z2 * Sz2
        cd = Sz0 * Sz0 + Sz1 * Sz1 + Sz2 * Sz2
        ck = ca * cb + cc * sig - cd
        cab = ca + cb
        lam = np.ones(len(sig))
        eps = np.finfo(float).eps
        active = np.ones(len(sig), dtype=bool)
        for _ in range(max_iter):
            l2 = lam * lam
            f = l2 * l2 - cab * l2 - cc * lam + ck
            fp = 4 * l2 * lam - 2 * cab * lam - cc
            step = np.where(active, f / np.where(fp != 0, fp, 1.0), 0.0)
            fscale = l2 * l2 + np.abs(cab) * l2 + np.abs(cc * lam) + np.abs(ck)
            active &= (np.abs(step) > tol) & (np.abs(f) > 16 * eps * fscale)
            lam = lam - step
            if not active.any():
                break
        fp = 4 * lam ** 3 - 2 * cab * lam - cc
        ill = ~(fp >= 4 * gap_min)   # includes NaN
        nonconv = active | ~np.isfinite(lam)
    else:
        lam = np.ones(len(sig))
        ill = nonconv = np.zeros(len(sig), dtype=bool)
    rho = lam + sig
    qr = _adj4_best_column(rho - S00, -S01, -S02, -z0, rho - S11, -S12, -z1, rho - S22, -z2,
                           lam - sig)
    if ill.any():  # near-double root: the q-method on those problems
        bi, ri, ai = bb[ill], rr[ill], aa[ill]
        qr[ill] = _qmethod_core(bi, ri, ai)[0]
        nonconv &= ~ill
    if rest.all():
        q = qr
    else:
        q[rest] = qr
    flags[rest] = np.where(nonconv, int(WahbaFlag.NO_CONVERGENCE), 0)
    return q, flags


def _triad_frames(v1, v2):
    t2 = np.cross(v1, v2)
    n = np.linalg.norm(t2, axis=-1, keepdims=True)
    t2 = t2 / np.where(n > 0, n, 1)
    t3 = np.cross(v1, t2)
    return np.stack([v1, t2, t3], -1)  # columns


def _two(b, r, a, symmetric):
    """Pick the first two used vectors of each problem, in order."""
    used = a > 0
    if b.shape[1] < 2:  # a single slot: TOO_FEW is flagged; duplicate it to keep shapes
        b, r, used = (np.concatenate([x, x], 1) for x in (b, r, used))
    order = np.argsort(~used, axis=1, kind="stable")[:, :2]
    idx = np.arange(len(b))[:, None]
    b2, r2 = b[idx, order], r[idx, order]
    p, q = b2[:, 0], b2[:, 1]
    pa, qa = r2[:, 0], r2[:, 1]
    if symmetric:
        p, q = _unit(p + q), _unit(p - q)
        pa, qa = _unit(pa + qa), _unit(pa - qa)
    return p, q, pa, qa


def _unit(v):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1)


def _triad_core(b, r, a, symmetric=False):
    p, q, pa, qa = _two(b, r, a, symmetric)
    A = _triad_frames(p, q) @ np.swapaxes(_triad_frames(pa, qa), -1, -2)
    return dcm_to_quat(A), np.zeros(len(b), dtype=np.int64)


def _algebraic_core(b, r, a, cond_max=1e8):
    # A = S W V^T (V W V^T)^-1 with S = [b_i], V = [r_i] as columns, W = diag(a)
    s = a.sum(1)
    an = a / np.where(s > 0, s, 1)[:, None]
    SWVt = attitude_profile_matrix(b, r, an)
    VWVt = attitude_profile_matrix(r, r, an)
    ev = np.linalg.eigvalsh(VWVt)
    coplanar = ev[:, 0] <= ev[:, -1] / cond_max
    M = np.where(coplanar[:, None, None], np.eye(3), VWVt)
    A_raw = SWVt @ np.linalg.inv(M)
    A_raw = np.where(coplanar[:, None, None], np.eye(3), A_raw)
    q = dcm_to_quat(_nearest_rotation(A_raw))
    return q, np.where(coplanar, int(WahbaFlag.COPLANAR), 0).astype(np.int64)


_CORES = {
    "svd": _svd_core,
    "q_method": _qmethod_core,
    "quest": _quest_core,
    "quest_gibbs": lambda b, r, a: _quest_core(b, r, a, newton=False),
    "triad": _triad_core,
    "triad_symmetric": lambda b, r, a: _triad_core(b, r, a, symmetric=True),
    "algebraic": _algebraic_core,
}
METHODS = tuple(_CORES)


# ----------------------------------------------------------------------------- public API

#: the contract of the batch entry points: scalar options checked, the arrays left to the
#: per-problem validity policy (flagged, not refused, with on_invalid="flag"); a NaN quaternion
#: is documented for flagged problems
_BATCH = checked(skip=("b_B", "r_N", "weights"), nonneg=("unit_tol",),
                 within={"min_angle_rad": (0.0, np.pi)}, nonfinite_out=True)


@_BATCH
def solve_wahba(b_B, r_N, weights=None, *, method: str = "quest", on_invalid: str = "raise",
                unit_tol: float = 1e-6, normalize: bool = False,
                min_angle_rad: float = 1e-3) -> WahbaSolution:
    """Solve a batch of Wahba problems with the chosen method.

    Parameters
    ----------
    b_B : array_like, shape (batch, n, 3) or (n, 3)
        Measured unit vectors, body-frame components.
    r_N : array_like, same shape as ``b_B``
        Reference unit vectors, inertial-frame components.
    weights : array_like, shape (batch, n) or (n,), optional
        Non-negative weights ``a_i`` (typically ``1/sigma_i^2`` with ``sigma_i`` in rad); a zero
        weight marks an absent vector (padding). Default: all 1. Only their ratios matter for the
        attitude. ``triad``/``triad_symmetric`` use the first two present vectors and ignore the
        weights otherwise (TRIAD keeps the first one exactly).
    method : {"quest", "q_method", "svd", "quest_gibbs", "triad", "triad_symmetric", "algebraic"}
    on_invalid : {"raise", "flag"}
        See the module docstring's validity policy.
    unit_tol : float
        Accepted deviation of ``|v|`` from 1 for used vectors (they are then normalised).
    normalize : bool
        Normalise every used vector instead of refusing non-unit ones.
    min_angle_rad : float
        Vectors closer than this (rad; two-vector equivalent spread) are declared unobservable.

    Returns
    -------
    WahbaSolution
        ``q_BN`` of shape (batch, 4) (scalar last, ``q4 >= 0``), or (4,) for a single problem.

    Raises
    ------
    DimensionError
        Shapes cannot be interpreted.
    SpecError
        ``on_invalid="raise"`` and at least one problem is invalid, or an unknown method.
    """
    if method not in _CORES:
        import difflib
        hint = difflib.get_close_matches(str(method), METHODS, n=1)
        raise SpecError(f"unknown Wahba method {method!r}"
                        + (f"; did you mean {hint[0]!r}?" if hint else "")
                        + f" (choose from {', '.join(METHODS)})", field="method")
    if on_invalid not in ("raise", "flag"):
        raise SpecError(f"on_invalid must be 'raise' or 'flag', got {on_invalid!r}",
                        field="on_invalid")
    b_all, r_all, a_all, single = _shapes(b_B, r_N, weights, min_angle_rad)
    nb = len(b_all)
    q = np.empty((nb, 4))
    flags = np.empty(nb, dtype=np.int64)
    obs = np.empty(nb)
    loss = np.empty(nb)
    core = _CORES[method]
    for s0 in range(0, nb, CHUNK):
        sl = slice(s0, s0 + CHUNK)
        b, r, a, amax, fl, ob = _prepare(b_all[sl], r_all[sl], a_all[sl], unit_tol=unit_tol,
                                         normalize=normalize, min_angle_rad=min_angle_rad)
        if method in ("triad", "triad_symmetric"):
            fl |= _triad_unobservable(b, r, a, method == "triad_symmetric", min_angle_rad)
        qc, extra = core(b, r, a)
        with np.errstate(invalid="ignore", divide="ignore"):
            qc = quat_positive(qc / np.sqrt(np.sum(qc * qc, -1))[:, None])
        nf = ~np.isfinite(qc).all(1)
        if nf.any():  # never a NaN attitude marked valid
            extra = extra | np.where(nf, int(WahbaFlag.NO_CONVERGENCE), 0)
        q[sl], flags[sl], obs[sl] = qc, fl | extra, ob
        loss[sl] = _loss(qc, b, r, a) * amax
    return _finish(q, flags, obs, loss, single, method, on_invalid)


def _triad_unobservable(b, r, a, symmetric, min_angle_rad):
    """TRIAD's own observability: its two vectors (not the whole set) must be apart."""
    p, q, pa, qa = _two(b, r, a, symmetric)
    sep = np.minimum(np.linalg.norm(np.cross(p, q), axis=-1),
                     np.linalg.norm(np.cross(pa, qa), axis=-1))
    return np.where(sep <= np.sin(min_angle_rad), int(WahbaFlag.UNOBSERVABLE), 0)


def _method_doc(name, text):
    def f(b_B, r_N, weights=None, **kw):
        return solve_wahba(b_B, r_N, weights, method=name, **kw)
    f.__name__ = f.__qualname__ = {"svd": "wahba_svd"}.get(name, name)
    f.__doc__ = (f"{text}\n\nSame as ``solve_wahba(b_B, r_N, weights, method={name!r}, **kw)``;"
                 " see :func:`solve_wahba` for parameters (shapes (batch, n, 3), weights "
                 "(batch, n)), the validity policy and the returned :class:`WahbaSolution`.")
    return _BATCH(f)


wahba_svd = _method_doc("svd", "SVD solution of Wahba's problem (Markley).")
q_method = _method_doc("q_method", "Davenport's q-method: largest eigenvector of ``K``.")
quest = _method_doc("quest", "QUEST: closed-form optimum for two vectors; Newton on the "
                             "characteristic polynomial and the best adjugate column otherwise "
                             "(q-method where the eigenvalue gap is small).")
quest_gibbs = _method_doc("quest_gibbs", "Gibbs-vector approximation with lambda_max = sum a_i "
                                         "(course notes).")
triad = _method_doc("triad", "TRIAD with the first present vector as anchor.")
triad_symmetric = _method_doc("triad_symmetric", "TRIAD on p* = (p+q)/2, q* = (p-q)/2.")
algebraic = _method_doc("algebraic", "Weighted pseudo-inverse S W V^T (V W V^T)^-1, then the "
                                     "nearest rotation.")


@checked(skip=("b_B", "r_N"), nonneg=("weights",), nonzero=("q_BN",))
def wahba_loss(q_BN, b_B, r_N, weights=None):
    """Wahba loss ``sum a_i (1 - b_i . A(q) r_i)`` for given attitudes; shapes as in
    :func:`solve_wahba`, ``q_BN`` (batch, 4) or (4,) (scalar last, ``A = A_BN``, normalised
    here). Returns (batch,) (units of the weights).

    Vectors of zero weight are ignored (not read), as in :func:`solve_wahba`; every other
    argument must be finite, the weights ``>= 0`` and ``q_BN`` non-zero (``SpecError`` /
    ``NonFiniteError`` naming it), the shapes consistent (``DimensionError``)."""
    b, r, a, single = _shapes(b_B, r_N, weights, 0.0)
    q = np.asarray(q_BN, float)
    if q.shape != ((4,) if single else (len(b), 4)):
        raise DimensionError(f"q_BN must have shape {(4,) if single else (len(b), 4)}, got "
                             f"{q.shape}", field="q_BN")
    if single:
        q = q[None]
    used = a > 0
    for name, v in (("b_B", b), ("r_N", r)):
        if not np.isfinite(v[used]).all():
            raise NonFiniteArgument("wahba_loss: a vector of positive weight is not finite",
                                    field=name)
    a = np.where(used, a, 0.0)
    b = np.where(used[..., None], b, 0.0)
    r = np.where(used[..., None], r, 0.0)
    mq = np.abs(q).max(-1, keepdims=True)   # scale first: no overflow of |q|^2
    q = q / mq
    q = q / np.sqrt(np.sum(q * q, -1))[:, None]
    out = _loss(q, b, r, a)
    return out[0] if single else out


@checked(skip=("b_B", "weights"), nonfinite_out=True)
def wahba_covariance(b_B, weights, *, on_invalid: str = "raise"):
    """Attitude-error covariance of the Wahba solution (rad^2, body frame), shape (batch, 3, 3).

    Shuster's QUEST measurement model: ``P = [sum_i a_i (I - b_i b_i^T)]^-1`` with
    ``a_i = 1/sigma_i^2`` (rad^-2). The error is the small rotation ``dtheta`` with
    ``A_true = (I - [dtheta x]) A_est``. Absent vectors (zero weight) are ignored (not read); an
    unobservable geometry gives ``inf`` entries rather than a misleading finite matrix. A
    negative or non-finite weight, or a non-finite used vector, raises :class:`SpecError`
    (``on_invalid="raise"``) or gives an all-NaN matrix for that problem (``"flag"``); so does
    (as :class:`NonFiniteError`) a covariance beyond the float range (subnormal weights). Any
    finite weights otherwise: they are scaled by their per-problem maximum first.
    """
    if on_invalid not in ("raise", "flag"):
        raise SpecError(f"on_invalid must be 'raise' or 'flag', got {on_invalid!r}",
                        field="on_invalid")
    b = np.asarray(b_B, float)
    a = np.asarray(weights, float)
    single = b.ndim == 2
    if single:
        b, a = b[None], a[None]
    if b.ndim != 3 or b.shape[-1] != 3:
        raise DimensionError(f"b_B must have shape (n, 3) or (batch, n, 3), got "
                             f"{np.shape(b_B)}", field="b_B")
    try:
        a = np.broadcast_to(a, b.shape[:-1])
    except ValueError:
        raise DimensionError(f"weights shape {np.shape(weights)} does not match b_B "
                             f"{np.shape(b_B)}", field="weights") from None
    bad_w = ~np.isfinite(a) | (a < 0)
    used = ~bad_w & (a > 0)
    bad = np.any(bad_w, 1) | np.any(used & ~np.all(np.isfinite(b), -1), 1)
    if np.any(bad) and on_invalid == "raise":
        k = int(np.flatnonzero(bad)[0])
        raise SpecError(f"problem {k}: a weight is negative or not finite, or a used vector "
                        "is not finite", field="weights" if np.any(bad_w[k]) else "b_B")
    a = np.where(used & ~bad[:, None], a, 0.0)
    b = np.where((a > 0)[..., None], b, 0.0)
    # weights divided by their per-problem maximum (no overflow of the sum for weights up to the
    # float maximum, none of 1/F for subnormal ones); P = inv(F / amax) / amax
    amax = a.max(1)
    amax = np.where(amax > 0, amax, 1.0)
    a = a / amax[:, None]
    F = a.sum(1)[:, None, None] * np.eye(3) - np.einsum("kn,kni,knj->kij", a, b, b)
    ev = np.linalg.eigvalsh(F)
    sing = ev[:, 0] <= 1e-12 * np.maximum(ev[:, -1], 1e-300)
    P = np.linalg.inv(np.where(sing[:, None, None], np.eye(3), F)) / amax[:, None, None]
    over = ~sing & ~np.isfinite(P).all((1, 2))  # the covariance itself beyond the float range
    if on_invalid == "raise" and over.any():
        raise NonFiniteError(f"wahba_covariance: problem {int(np.flatnonzero(over)[0])}: the "
                             "covariance exceeds the float range (weights too small)")
    P = np.where(sing[:, None, None], np.inf, P)
    P = np.where((bad | over)[:, None, None], np.nan, P)
    return P[0] if single else P

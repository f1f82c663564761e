"""Multiplicative extended Kalman filter (MEKF) for attitude and gyro bias.

State and error state
---------------------
The filter keeps the unit quaternion estimate ``q_BN`` (scalar last, :mod:`attopt.dynamics`
conventions), the gyro-bias estimate ``bias_B`` (rad/s, body) and the 6x6 covariance ``P`` of the
error state ``x = [dtheta, dbeta]``, where the true attitude is ``q_true = q_est (x) dq(dtheta)``
(Hamilton), i.e. ``A_true = (I - [dtheta x]) A_est``: ``dtheta`` is a small rotation in body axes
(rad), and ``dbeta = beta_true - beta_est`` (rad/s). (Lefferts, Markley & Shuster 1982; Markley &
Crassidis 2014, ch. 6.)

Gyro model and propagation
--------------------------
``omega_m = omega_true + beta + eta_v`` with angle random walk ``sigma_v`` (rad/s^1/2) and
``beta_dot = eta_u`` with rate random walk ``sigma_u`` (rad/s^3/2). Each gyro sample ``omega_m``
(rad/s, body) held over ``dt`` propagates the quaternion exactly for the constant rate
``omega_m - bias``, and the covariance with the closed-form transition matrix and the discrete
process noise consistent with Farrenkopf's analysis (:mod:`attopt.estimation.analytic`)::

    Q = [[(sigma_v^2 dt + sigma_u^2 dt^3 / 3) I, -(sigma_u^2 dt^2 / 2) I],
         [-(sigma_u^2 dt^2 / 2) I,               (sigma_u^2 dt) I]].

Updates (each sensor at its own rate; call them whenever a measurement arrives)
------------------------------------------------------------------------------
``update_vector(b_B, r_N, sigma_rad)``
    a unit vector measured in ``B`` of a known inertial direction ``r_N`` (Sun, magnetic
    field, star), noise ``sigma_rad`` (rad, 1-sigma per axis across the direction). The
    innovation is the 2-component projection of ``b_B`` on a pair of axes perpendicular to the
    predicted ``A r_N`` (the component along it is second order and carries no information),
    ``R = sigma^2 I_2``, gated with 2 degrees of freedom;
``update_quaternion(q_meas_BN, sigma_rad | R_B)``
    an attitude measurement (star tracker) ``q_meas = q_true (x) dq(v)`` with ``v ~ N(0, R_B)``
    (rad^2, body axes; give a per-axis sigma (3,), a scalar, or the 3x3 matrix, e.g. one larger
    about the boresight).

Large initial errors
--------------------
A quaternion update uses the exact rotation-vector innovation. Vector updates are linearised,
and with a precise sensor (single stars, ~1e-5 rad) a plain EKF updated from tens of degrees
collapses its covariance at the first vector, before the attitude is right, and then gates the
others out. The filter therefore applies Lear's measurement underweighting (``underweighting``,
``underweighting_ratio`` in :class:`MEKFConfig`) while ``H P H^T`` dominates ``R``; it is off in
steady state, where the filter is the optimal (Farrenkopf) one. Tested: 20 stars of 4e-5 rad from
60 deg converge within one frame with no rejection (without it: stuck at ~10 deg, all gated).

Robustness
----------
* Missing measurements: pass ``None`` or any NaN and the update is skipped and counted
  (``status = UpdateStatus.MISSING``). A non-finite gyro sample is replaced by the last good one (counted
  as ``gyro_missing``).
* Innovation gating: an update whose normalised innovation squared ``NIS = y^T S^-1 y`` exceeds
  the chi-square quantile ``gate_probability`` (dof = measurement dimension) is rejected and
  counted. After ``reset_after_rejections`` consecutive rejections of the same sensor the filter
  assumes that *it* is lost rather than the sensor: it re-opens its attitude covariance to
  ``max(sigma0_att_rad, |innovation|)`` per axis and takes the next measurement ungated
  (``status = UpdateStatus.RESET``).
* No NaN leaves the filter unannounced: an update or propagation that would make the state or
  covariance non-finite raises :class:`NonFiniteError` and leaves the state unchanged.

Performance
-----------
The hot path works on plain floats and small preallocated numpy arrays (a step costs a few tens
of microseconds); its scalar quaternion arithmetic is the same as :mod:`attopt.dynamics.quaternion`
(Hamilton, scalar last) and is tested against it.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from attopt.dynamics.quaternion import check_unit_quaternion
from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.validate import checked

__all__ = ["MEKFConfig", "MEKF", "UpdateResult", "UpdateStatus", "SensorStats", "rotation_vector"]


@dataclass(frozen=True, slots=True)
class MEKFConfig:
    """Tuning of the MEKF (frozen; change with ``dataclasses.replace``).

    Attributes
    ----------
    sigma_arw_rad_sqrt_s : float
        Gyro angle random walk ``sigma_v`` (rad/s^1/2), >= 0.
    sigma_rrw_rad_s_sqrt_s : float
        Gyro rate random walk ``sigma_u`` (rad/s^3/2), >= 0.
    sigma0_att_rad : float
        Initial attitude 1-sigma per axis (rad), > 0; also the value a reset re-opens to.
    sigma0_bias_rad_s : float
        Initial gyro-bias 1-sigma per axis (rad/s), > 0.
    gating : bool
        Reject updates whose NIS exceeds the gate.
    gate_probability : float
        Probability that a consistent measurement passes the gate, in (0, 1).
    reset_after_rejections : int
        Consecutive rejections of one sensor after which the filter resets its attitude
        covariance and accepts the next measurement of that sensor; 0 disables.
    underweighting : float
        Lear's measurement underweighting factor ``p >= 0``: while ``tr(H P H^T)`` exceeds
        ``underweighting_ratio * tr(R)`` the gain uses ``(1 + p) H P H^T + R``, so a nonlinear
        update from a large error cannot collapse the covariance (0 disables; 0.5 to 1 typical).
        Off in steady state, where the filter stays optimal.
    underweighting_ratio : float
        Threshold of ``tr(H P H^T) / tr(R)`` above which underweighting acts, > 0.
    """

    sigma_arw_rad_sqrt_s: float
    sigma_rrw_rad_s_sqrt_s: float
    sigma0_att_rad: float = 0.1
    sigma0_bias_rad_s: float = 1e-4
    gating: bool = True
    gate_probability: float = 0.9999
    reset_after_rejections: int = 10
    underweighting: float = 0.5
    underweighting_ratio: float = 100.0

    def __post_init__(self):
        for name in ("sigma_arw_rad_sqrt_s", "sigma_rrw_rad_s_sqrt_s"):
            v = getattr(self, name)
            if (not isinstance(v, (int, float, np.floating, np.integer)) or isinstance(v, bool)
                    or not math.isfinite(v) or v < 0):
                raise SpecError(f"must be a finite number >= 0, got {v!r}", field=name)
        for name in ("sigma0_att_rad", "sigma0_bias_rad_s"):
            v = getattr(self, name)
            if (not isinstance(v, (int, float, np.floating, np.integer)) or isinstance(v, bool)
                    or not math.isfinite(v) or v <= 0):
                raise SpecError(f"must be a finite number > 0, got {v!r}", field=name)
        if (not isinstance(self.gate_probability, (int, float, np.floating))
                or isinstance(self.gate_probability, bool)
                or not 0 < self.gate_probability < 1):
            raise SpecError(f"must be in (0, 1), got {self.gate_probability!r}",
                            field="gate_probability")
        if (not isinstance(self.reset_after_rejections, int) or isinstance(
                self.reset_after_rejections, bool) or self.reset_after_rejections < 0):
            raise SpecError("must be an integer >= 0", field="reset_after_rejections")
        if not isinstance(self.gating, bool):
            raise SpecError("must be true or false", field="gating")
        for name in ("underweighting", "underweighting_ratio"):
            v = getattr(self, name)
            if (not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v)
                    or v < 0 or (name == "underweighting_ratio" and v == 0)):
                raise SpecError(f"must be a finite number {'> 0' if v == 0 else '>= 0'}, got "
                                f"{v!r}", field=name)


class UpdateStatus(enum.StrEnum):
    """Outcome of one measurement update (:attr:`UpdateResult.detail` says why).

    A ``StrEnum``: each member is its former status string (``"accepted"``, ...) for
    comparison, hashing, ``str()``, numpy conversion and JSON, so ``res.status == "rejected"``,
    ``np.array(statuses) == "rejected"`` and tables keyed by those strings keep working; test
    the member with ``is`` or ``.name``.
    """

    ACCEPTED = "accepted"   # gated in and applied
    REJECTED = "rejected"   # gated out (NIS above the chi-square quantile), not applied
    MISSING = "missing"     # no data (None or NaN), not applied
    RESET = "reset"         # accepted ungated after a filter reset (repeated rejections)


@dataclass(frozen=True, slots=True)
class UpdateResult:
    """Outcome of one measurement update.

    Attributes
    ----------
    status : UpdateStatus
        ``ACCEPTED``, ``REJECTED`` (gated out), ``MISSING`` (no data) or ``RESET``
        (accepted ungated after a filter reset).
    nis : float
        Normalised innovation squared (NaN when missing).
    innovation : ndarray, shape (m,)
        Measurement residual (rad): 2 tangent-plane components for a vector update, the 3
        rotation-vector components for a quaternion update (NaN when missing).
    detail : str
        Why, in words (e.g. the NIS against the gate, what was missing).
    """

    status: UpdateStatus
    nis: float
    innovation: np.ndarray
    detail: str = ""

    @property
    def accepted(self) -> bool:
        """True when the measurement was applied (``ACCEPTED`` or ``RESET``)."""
        return self.status is UpdateStatus.ACCEPTED or self.status is UpdateStatus.RESET


@dataclass(slots=True)
class SensorStats:
    """Counters of one sensor's updates (``MEKF.stats[name]``)."""

    accepted: int = 0
    rejected: int = 0
    missing: int = 0
    resets: int = 0
    consecutive_rejected: int = 0


def _three(v, field):
    """Three floats from a length-3 sequence, else DimensionError / SpecError naming ``field``
    (free on the hot path: only the failure costs)."""
    try:
        x, y, z = v
    except (TypeError, ValueError):
        raise DimensionError(f"{field} must have 3 components, got {v!r}", field=field) from None
    try:
        return float(x), float(y), float(z)
    except (TypeError, ValueError):
        raise SpecError(f"{field} must be numbers, got {v!r}", field=field) from None


def _covariance(P, n: int, field: str) -> np.ndarray:
    """A finite, symmetric, positive semi-definite ``n x n`` covariance, else a named error."""
    try:
        P = np.array(P, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"{field} must be a numeric matrix", field=field) from None
    if P.shape != (n, n):
        raise DimensionError(f"{field} must be {n} x {n}, got shape {P.shape}", field=field)
    if not np.all(np.isfinite(P)):
        raise SpecError(f"{field} must be finite", field=field)
    scale = max(float(np.max(np.abs(P))), 1e-300)
    if np.max(np.abs(P - P.T)) > 1e-9 * scale:
        raise SpecError(f"{field} must be symmetric", field=field)
    P = 0.5 * (P + P.T)
    if np.min(np.linalg.eigvalsh(P)) < -1e-12 * scale:
        raise SpecError(f"{field} must be positive semi-definite", field=field)
    return P


@checked(nonzero=("q",))
def rotation_vector(q):
    """Rotation vector (rad, shape (3,)) of a unit quaternion, the short way (``|.| <= pi``)."""
    x, y, z, w = (float(v) for v in q)
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        f = 2.0 / w if w > 0 else 2.0
    else:
        f = 2.0 * math.atan2(s, w) / s
    return np.array([f * x, f * y, f * z])


_rotvec = rotation_vector.__wrapped__  # hot path: the filter's own finite unit quaternions


def _qmul(p, q):
    """Hamilton product of two float 4-tuples (scalar last)."""
    px, py, pz, pw = p
    qx, qy, qz, qw = q
    return (pw * qx + qw * px + py * qz - pz * qy,
            pw * qy + qw * py + pz * qx - px * qz,
            pw * qz + qw * pz + px * qy - py * qx,
            pw * qw - px * qx - py * qy - pz * qz)


def _qexp(vx, vy, vz):
    """Quaternion of the rotation vector ``v`` (rad)."""
    a = math.sqrt(vx * vx + vy * vy + vz * vz)
    if not math.isfinite(a):
        return (math.nan, math.nan, math.nan, math.nan)   # caught by the callers' checks
    if a < 1e-8:
        s = 0.5 - a * a / 48.0
        c = 1.0 - a * a / 8.0
    else:
        s = math.sin(a / 2) / a
        c = math.cos(a / 2)
    return (s * vx, s * vy, s * vz, c)


def _normalised(q):
    n = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _dcm(q):
    """``A_BN`` as a nested tuple from a float 4-tuple."""
    x, y, z, w = q
    xx, yy, zz, ww = x * x, y * y, z * z, w * w
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    return ((ww + xx - yy - zz, 2 * (xy + wz), 2 * (xz - wy)),
            (2 * (xy - wz), ww - xx + yy - zz, 2 * (yz + wx)),
            (2 * (xz + wy), 2 * (yz - wx), ww - xx - yy + zz))




def _trace(M):
    """Trace of a small square array without numpy's per-call overhead."""
    return float(M[0, 0] + M[1, 1]) + (float(M[2, 2]) if M.shape[0] == 3 else 0.0)


def _inv_sym(S):
    """Inverse of a symmetric positive-definite 2x2 or 3x3 array (closed form), or None."""
    if S.shape[0] == 2:
        (a, b), (_, d) = S.tolist()
        det = a * d - b * b
        if not det > 0 or not math.isfinite(det):
            return None
        return np.array([[d, -b], [-b, a]]) * (1.0 / det)
    return _inv3_sym(S)


def _inv3_sym(S):
    """Inverse of a symmetric positive-definite 3x3 array (closed form), or None."""
    (a, b, c), (_, d, e), (_, _, f) = S.tolist()
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    if not det > 0 or not math.isfinite(det):
        return None
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    inv = 1.0 / det
    return np.array([[c00, c01, c02], [c01, c11, c12], [c02, c12, c22]]) * inv


class MEKF:
    """Multiplicative EKF with gyro-bias estimation (see the module docstring).

    Parameters
    ----------
    config : MEKFConfig
    q0_BN : array_like, shape (4,)
        Initial attitude estimate (scalar last, unit within 1e-6).
    bias0_B : array_like, shape (3,), optional
        Initial gyro-bias estimate (rad/s, body); default zero.
    P0 : array_like, shape (6, 6), optional
        Initial covariance (rad^2, rad^2/s, rad^2/s^2); default
        ``diag(sigma0_att^2 I, sigma0_bias^2 I)``.

    Attributes
    ----------
    stats : dict[str, SensorStats]
        Update counters per sensor name; ``gyro_missing`` counts replaced gyro samples.
    t_s : float
        Time propagated since construction (s).
    """

    def __init__(self, config: MEKFConfig, q0_BN, bias0_B=None, P0=None):
        if not isinstance(config, MEKFConfig):
            raise SpecError("config must be an MEKFConfig", field="config")
        self.config = config
        q0 = check_unit_quaternion(np.asarray(q0_BN, float), field="q0_BN")
        if q0.shape != (4,):
            raise DimensionError(f"q0_BN must have shape (4,), got {q0.shape}", field="q0_BN")
        self._q = tuple(float(v) for v in q0)
        b0 = np.zeros(3) if bias0_B is None else np.asarray(bias0_B, float)
        if b0.shape != (3,) or not np.all(np.isfinite(b0)):
            raise SpecError("bias0_B must be a finite 3-vector (rad/s)", field="bias0_B")
        self._bias = b0.copy()
        if P0 is None:
            P = np.diag([config.sigma0_att_rad ** 2] * 3 + [config.sigma0_bias_rad_s ** 2] * 3)
        else:
            P = np.array(P0, float)
            if P.shape != (6, 6):
                raise DimensionError(f"P0 must be 6x6, got {P.shape}", field="P0")
            if not np.all(np.isfinite(P)) or not np.allclose(P, P.T, rtol=1e-9, atol=0):
                raise SpecError("P0 must be finite and symmetric", field="P0")
            if np.linalg.eigvalsh(P)[0] <= 0:
                raise SpecError("P0 must be positive definite", field="P0")
        self._P = P
        self._R_cache: dict = {}
        self._Q_cache: dict = {}
        self._last_gyro = None
        self.t_s = 0.0
        self.stats: dict[str, SensorStats] = {}
        self.gyro_missing = 0
        from scipy.stats import chi2
        self._gate = {d: float(chi2.ppf(config.gate_probability, d)) for d in (1, 2, 3)}

    # ------------------------------------------------------------------ read-only state
    @property
    def q_BN(self) -> np.ndarray:
        """Attitude estimate, shape (4,), scalar last."""
        return np.array(self._q)

    @property
    def bias_B(self) -> np.ndarray:
        """Gyro-bias estimate (rad/s, body), shape (3,)."""
        return self._bias.copy()

    @property
    def P(self) -> np.ndarray:
        """Error-state covariance, shape (6, 6) (copy)."""
        return self._P.copy()

    @property
    def sigma_att_rad(self) -> np.ndarray:
        """1-sigma attitude uncertainty per body axis (rad), shape (3,)."""
        return np.sqrt(np.diag(self._P)[:3])

    @property
    def sigma_bias_rad_s(self) -> np.ndarray:
        """1-sigma gyro-bias uncertainty per body axis (rad/s), shape (3,)."""
        return np.sqrt(np.diag(self._P)[3:])

    def _stat(self, sensor) -> SensorStats:
        s = self.stats.get(sensor)
        if s is None:
            s = self.stats[sensor] = SensorStats()
        return s

    # ------------------------------------------------------------------ propagation
    def _Q(self, dt):
        Q = self._Q_cache.get(dt)
        if Q is None:
            sv2 = self.config.sigma_arw_rad_sqrt_s ** 2
            su2 = self.config.sigma_rrw_rad_s_sqrt_s ** 2
            Q = np.zeros((6, 6))
            i = np.arange(3)
            Q[i, i] = sv2 * dt + su2 * dt ** 3 / 3
            Q[i, i + 3] = Q[i + 3, i] = -su2 * dt ** 2 / 2
            Q[i + 3, i + 3] = su2 * dt
            if len(self._Q_cache) > 64:
                self._Q_cache.clear()
            self._Q_cache[dt] = Q
        return Q

    def propagate(self, omega_meas_B, dt_s: float) -> None:
        """Propagate over ``dt_s`` (s, > 0) with one gyro sample ``omega_meas_B`` (rad/s, body).

        A ``None``/non-finite sample is replaced by the last good one (counted in
        ``gyro_missing``); before any good sample the bias-corrected rate is taken as zero.
        """
        dt = float(dt_s)
        if not dt > 0 or not math.isfinite(dt):
            raise SpecError(f"dt_s must be finite and > 0, got {dt_s!r}", field="dt_s")
        w = None
        if omega_meas_B is not None:
            wx, wy, wz = _three(omega_meas_B, "omega_meas_B")
            if math.isfinite(wx) and math.isfinite(wy) and math.isfinite(wz):
                w = (float(wx), float(wy), float(wz))
                self._last_gyro = w
        if w is None:
            self.gyro_missing += 1
            w = self._last_gyro
            if w is None:
                b = self._bias
                w = (float(b[0]), float(b[1]), float(b[2]))
        b0, b1, b2 = self._bias.tolist()
        wx, wy, wz = w[0] - b0, w[1] - b1, w[2] - b2
        q = _normalised(_qmul(self._q, _qexp(wx * dt, wy * dt, wz * dt)))
        # transition matrix of [dtheta, dbeta]: Phi = [[F, G], [0, I]] with W = [w x],
        # F = I - c1 W + c2 W^2, G = c2 W - c3 W^2 - dt I, W^2 = w w^T - |w|^2 I; built from
        # floats in one go (numpy's per-call overhead dominates 3x3 arithmetic)
        n2 = wx * wx + wy * wy + wz * wz
        if not math.isfinite(n2 * dt):
            raise NonFiniteError(f"MEKF propagation: rate {w!r} rad/s over {dt} s is not "
                                 "finite; state left unchanged")
        th = math.sqrt(n2) * dt
        if th < 1e-5:
            c1 = dt - (th * th) * dt / 6.0                 # sin(th)/|w|
            c2 = dt * dt * (0.5 - th * th / 24.0)         # (1 - cos th)/|w|^2
            c3 = dt ** 3 * (1.0 / 6.0 - th * th / 120.0)  # (th - sin th)/|w|^3
        else:
            wn = math.sqrt(n2)
            sn, cs = math.sin(th), math.cos(th)
            c1 = sn / wn
            c2 = (1.0 - cs) / n2
            c3 = (th - sn) / (n2 * wn)
        xx, yy, zz = wx * wx - n2, wy * wy - n2, wz * wz - n2      # diagonal of W^2
        xy, xz, yz = wx * wy, wx * wz, wy * wz                     # off-diagonal of W^2
        Phi = np.array((
            (1 + c2 * xx, c1 * wz + c2 * xy, -c1 * wy + c2 * xz,
             -c3 * xx - dt, -c2 * wz - c3 * xy, c2 * wy - c3 * xz),
            (-c1 * wz + c2 * xy, 1 + c2 * yy, c1 * wx + c2 * yz,
             c2 * wz - c3 * xy, -c3 * yy - dt, -c2 * wx - c3 * yz),
            (c1 * wy + c2 * xz, -c1 * wx + c2 * yz, 1 + c2 * zz,
             -c2 * wy - c3 * xz, c2 * wx - c3 * yz, -c3 * zz - dt),
            (0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
            (0.0, 0.0, 0.0, 0.0, 1.0, 0.0),
            (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)))
        P = Phi @ self._P @ Phi.T
        P += self._Q(dt)
        P += P.T
        P *= 0.5
        if not math.isfinite(q[0] + q[1] + q[2] + q[3] + float(P.sum())):
            raise NonFiniteError("MEKF propagation produced a non-finite state (gyro sample "
                                 f"{omega_meas_B!r}, dt {dt}); state left unchanged")
        self._q = q
        self._P = P
        self.t_s += dt

    # ------------------------------------------------------------------ updates
    def _project(self, Hx):
        P = self._P
        if Hx is None:
            return P[:, :3], P[:3, :3]
        PHt = P[:, :3] @ Hx.T
        return PHt, Hx @ PHt[:3]

    def _missing(self, sensor, why):
        self._stat(sensor).missing += 1
        return UpdateResult(UpdateStatus.MISSING, math.nan, np.full(3, math.nan),
                            f"missing: {why}")

    def _gate_and_apply(self, sensor, y, Hx, R, dim):
        """Common update: innovation y (m,), attitude Jacobian Hx (m x 3) or None for the
        identity (H = [Hx, 0]), noise R (m x m)."""
        st = self._stat(sensor)
        PHt, HPH = self._project(Hx)
        Sinv = _inv_sym(HPH + R)
        if Sinv is None:
            raise NonFiniteError(f"{sensor}: innovation covariance is not positive definite")
        nis = float(y @ Sinv @ y)
        status = UpdateStatus.ACCEPTED
        if self.config.gating and not nis <= self._gate[dim]:
            st.consecutive_rejected += 1
            limit = self.config.reset_after_rejections
            if not (limit and st.consecutive_rejected > limit):
                st.rejected += 1
                return UpdateResult(UpdateStatus.REJECTED, nis, y,
                                    f"gated out: NIS {nis:.4g} > {self._gate[dim]:.4g}")
            # the filter, not the sensor, is lost: re-open the attitude covariance to at least
            # the size of the innovation, so the next update is taken (ungated)
            s0 = max(self.config.sigma0_att_rad ** 2, float(y @ y))
            P = self._P.copy()
            P[:3, :] = 0.0
            P[:, :3] = 0.0
            P[0, 0] = P[1, 1] = P[2, 2] = s0
            self._P = P
            st.resets += 1
            status = UpdateStatus.RESET
            PHt, HPH = self._project(Hx)
            Sinv = _inv_sym(HPH + R)
            if Sinv is None:
                raise NonFiniteError(f"{sensor}: innovation covariance is not positive definite")
        # measurement underweighting (Lear): while the prior dominates the measurement noise,
        # take only part of the step so that a nonlinear (large-error) update cannot collapse the
        # covariance before the attitude is right
        u = self.config.underweighting
        if u > 0 and _trace(HPH) > self.config.underweighting_ratio * _trace(R):
            Kinv = _inv_sym((1.0 + u) * HPH + R)
            if Kinv is not None:
                Sinv = Kinv
        return self._apply(sensor, y, Hx, R, PHt, Sinv, nis, status, st)

    def _apply(self, sensor, y, Hx, R, PHt, Sinv, nis, status, st):
        K = PHt @ Sinv                          # (6, m); any gain: the Joseph form holds
        dx = K @ y
        # Joseph form (I - KH) P (I - KH)^T + K R K^T, evaluated as A - (A H^T - K R) K^T with
        # A = (I - KH) P = P - K (P H^T)^T and A H^T = A[:, :3] Hx^T (H = [Hx, 0])
        A = self._P - K @ PHt.T
        AHt = A[:, :3] if Hx is None else A[:, :3] @ Hx.T
        P = A - (AHt - K @ R) @ K.T
        P += P.T
        P *= 0.5
        d0, d1, d2, e0, e1, e2 = dx.tolist()
        q = _normalised(_qmul(self._q, _qexp(d0, d1, d2)))
        bias = self._bias + (e0, e1, e2)
        if not math.isfinite(float(P.sum()) + e0 + e1 + e2 + q[0] + q[1] + q[2] + q[3]):
            raise NonFiniteError(f"{sensor}: update produced a non-finite state; state left "
                                 "unchanged")
        self._P, self._q, self._bias = P, q, bias
        if status is UpdateStatus.ACCEPTED:
            st.accepted += 1
            detail = f"accepted: NIS {nis:.4g}"
        else:
            detail = (f"reset: filter re-opened after {self.config.reset_after_rejections} "
                      f"rejections, taken ungated (NIS {nis:.4g})")
        st.consecutive_rejected = 0
        return UpdateResult(status, nis, y, detail)

    def update_vector(self, b_B, r_N, sigma_rad: float, *, sensor: str = "vector",
                      normalize: bool = True) -> UpdateResult:
        """Update with one measured direction.

        Parameters
        ----------
        b_B : array_like, shape (3,) or None
            Measured direction, body components (normalised here if ``normalize``); ``None`` or
            NaN means no measurement.
        r_N : array_like, shape (3,)
            The same direction in inertial components (normalised here; NaN counts as no
            measurement, the zero vector is an error).
        sigma_rad : float
            1-sigma angular noise per axis (rad), > 0.
        sensor : str
            Name under which the update is counted and gated.
        """
        if b_B is None or r_N is None:
            return self._missing(sensor, "no vector (None)")
        bx, by, bz = _three(b_B, "b_B")
        rx, ry, rz = _three(r_N, "r_N")
        try:
            sig = float(sigma_rad)
        except (TypeError, ValueError):
            raise SpecError(f"sigma_rad must be a number, got {sigma_rad!r}",
                            field="sigma_rad") from None
        if not all(math.isfinite(v) for v in (bx, by, bz, rx, ry, rz, sig)):
            return self._missing(sensor, "NaN or Inf in b_B, r_N or sigma_rad")
        if not sig > 0:
            raise SpecError(f"sigma_rad must be > 0, got {sigma_rad!r}", field="sigma_rad")
        nb = math.sqrt(bx * bx + by * by + bz * bz)
        nr = math.sqrt(rx * rx + ry * ry + rz * rz)
        if nr == 0:
            raise SpecError("the reference direction r_N is the zero vector", field="r_N")
        if nb == 0:
            return self._missing(sensor, "b_B is the zero vector")
        if not normalize and abs(nb - 1) > 1e-6:
            raise SpecError("b_B is not a unit vector (pass normalize=True)", field="b_B")
        bx, by, bz = bx / nb, by / nb, bz / nb
        rx, ry, rz = rx / nr, ry / nr, rz / nr
        A = _dcm(self._q)
        hx = A[0][0] * rx + A[0][1] * ry + A[0][2] * rz
        hy = A[1][0] * rx + A[1][1] * ry + A[1][2] * rz
        hz = A[2][0] * rx + A[2][1] * ry + A[2][2] * rz
        # tangent-plane innovation: components of b across the predicted direction h in an
        # orthonormal pair e1, e2 _|_ h (the component along h is second order and carries no
        # information); b = A_true r = h + [h x] dtheta gives H = [e2 x ... ] rows -e2^T, e1^T
        ax, ay, az = abs(hx), abs(hy), abs(hz)
        if ax <= ay and ax <= az:        # e1 = h x (least aligned axis), normalised
            e1 = (0.0, hz, -hy)
        elif ay <= az:
            e1 = (-hz, 0.0, hx)
        else:
            e1 = (hy, -hx, 0.0)
        n1 = math.sqrt(e1[0] ** 2 + e1[1] ** 2 + e1[2] ** 2)
        e1 = (e1[0] / n1, e1[1] / n1, e1[2] / n1)
        e2 = (hy * e1[2] - hz * e1[1], hz * e1[0] - hx * e1[2], hx * e1[1] - hy * e1[0])
        y = np.array([e1[0] * bx + e1[1] * by + e1[2] * bz,
                      e2[0] * bx + e2[1] * by + e2[2] * bz])
        Hx = np.array([[-e2[0], -e2[1], -e2[2]], [e1[0], e1[1], e1[2]]])
        R = self._R_cache.get(("v", sig))
        if R is None:
            R = np.eye(2) * (sig * sig)
            if len(self._R_cache) < 64:
                self._R_cache[("v", sig)] = R
        return self._gate_and_apply(sensor, y, Hx, R, 2)

    def update_quaternion(self, q_meas_BN, sigma_rad=None, *, R_B=None,
                          sensor: str = "star_tracker") -> UpdateResult:
        """Update with an attitude measurement (e.g. a star tracker quaternion).

        Parameters
        ----------
        q_meas_BN : array_like, shape (4,) or None
            Measured attitude, scalar last (unit within 1e-6); ``None``/NaN: no measurement.
        sigma_rad : float or array_like (3,), optional
            1-sigma error per body axis (rad).
        R_B : array_like (3, 3), optional
            Full error covariance in body axes (rad^2), instead of ``sigma_rad``.
        sensor : str
            Name under which the update is counted and gated.
        """
        if q_meas_BN is None:
            return self._missing(sensor, "no quaternion (None)")
        qm = (tuple(q_meas_BN.tolist()) if isinstance(q_meas_BN, np.ndarray)
              else tuple(float(v) for v in q_meas_BN))
        if len(qm) != 4:
            raise DimensionError("q_meas_BN must have 4 components", field="q_meas_BN")
        if not all(math.isfinite(v) for v in qm):
            return self._missing(sensor, "NaN or Inf in q_meas_BN")
        n = math.sqrt(qm[0] * qm[0] + qm[1] * qm[1] + qm[2] * qm[2] + qm[3] * qm[3])
        if abs(n - 1) > 1e-6:
            raise SpecError(f"q_meas_BN norm {n:.9g} is not 1 (scalar-last unit quaternion "
                            "expected)", field="q_meas_BN")
        if R_B is not None:
            R = np.asarray(R_B, float)
            if R.shape != (3, 3):
                raise DimensionError("R_B must be 3x3", field="R_B")
        elif sigma_rad is not None:
            key = ("q", sigma_rad) if isinstance(sigma_rad, float) else None
            R = self._R_cache.get(key) if key is not None else None
            if R is None:
                try:
                    s = np.broadcast_to(np.asarray(sigma_rad, float), (3,))
                except ValueError:
                    raise DimensionError(f"sigma_rad must be a scalar or have 3 components, "
                                         f"got {sigma_rad!r}", field="sigma_rad") from None
                if not np.all(s > 0):
                    raise SpecError("sigma_rad must be > 0", field="sigma_rad")
                R = np.diag(s * s)
                if key is not None and len(self._R_cache) < 64:
                    self._R_cache[key] = R
        else:
            raise SpecError("give sigma_rad or R_B", field="sigma_rad")
        x, y_, z, w = self._q
        dq = _qmul((-x, -y_, -z, w), (qm[0] / n, qm[1] / n, qm[2] / n, qm[3] / n))
        y = _rotvec(dq)
        return self._gate_and_apply(sensor, y, None, R, 3)

    def reset_covariance(self, P=None) -> None:
        """Replace the covariance (e.g. after re-initialising the attitude from a Wahba fix)."""
        c = self.config
        if P is None:
            self._P = np.diag([c.sigma0_att_rad ** 2] * 3 + [c.sigma0_bias_rad_s ** 2] * 3)
            return
        self._P = _covariance(P, 6, "P")

    def reset_attitude(self, q_BN, sigma_att_rad: float | None = None) -> None:
        """Set the attitude estimate (e.g. from a Wahba solution) and re-open its covariance."""
        q = check_unit_quaternion(np.asarray(q_BN, float), field="q_BN")
        self._q = tuple(float(v) for v in q)
        s0 = (sigma_att_rad or self.config.sigma0_att_rad) ** 2
        P = self._P.copy()
        P[:3, :] = 0.0
        P[:, :3] = 0.0
        P[0, 0] = P[1, 1] = P[2, 2] = s0
        self._P = P

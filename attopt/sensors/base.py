"""Shared sensor machinery: measurements, mounting, noise, quantisation, validation.

Every sensor model in :mod:`attopt.sensors` uses these pieces (one implementation each):

* :class:`Measurement` -- what ``measure`` returns: value, validity flag, and, for vector sensors,
  the measured unit vector in ``B``, the reference vector in ``N`` and the 1-sigma error, so an
  estimator can use it directly.
* :class:`Mounting` -- the nominal mounting DCM ``A_SB`` (maps ``B`` components to sensor-frame
  ``S`` components) and a misalignment rotation vector (the unknown error of the true mounting).
* :func:`perturb_direction`, :func:`quantise`, :func:`saturate`, :func:`small_rotation_quat` --
  noise, LSB quantisation, range limits.
* :func:`prepare_inputs` -- broadcast and validate ``(t, q_BN, omega_B, env)`` for batches.

Frames and units follow :mod:`attopt.dynamics` (scalar-last ``q_BN``, ``A_BN`` maps ``N`` to ``B``
components; SI units, radians).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import ClassVar, Mapping, Protocol, runtime_checkable

import numpy as np

from attopt.arrays import FrozenMap, readonly

from attopt.dynamics.quaternion import check_unit_quaternion, quat_to_dcm
from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.validate import checked

MAX_SAMPLES = 100_000_000
"""Most sample instants :func:`sample_times` returns (a bound on memory)."""

__all__ = [
    "MeasurementKind", "Measurement", "Mounting", "Sensor", "perturb_direction", "quantise",
    "saturate", "small_rotation_quat", "rotvec_from_quat", "rotvec_to_dcm", "prepare_inputs",
    "sample_times",
    "check_nonneg", "check_positive", "check_finite", "check_scale_and_coupling", "check_dcm",
    "check_vector", "readonly",
    "vector_observations",
]


# ----------------------------------------------------------------------------------- validation

def check_scale_and_coupling(spec) -> None:
    """Validate and freeze a sensor's ``scale_factor`` (3 errors, each |e| < 0.5) and
    ``cross_coupling`` (3 x 3) fields in place (frozen dataclass)."""
    sf = check_vector(spec.scale_factor, 3, "scale_factor")
    if np.any(np.abs(sf) >= 0.5):
        raise SpecError("scale-factor errors must be below 0.5", field="scale_factor")
    object.__setattr__(spec, "scale_factor", readonly(sf))
    cc = check_finite(spec.cross_coupling, "cross_coupling")
    if cc.shape != (3, 3):
        raise SpecError("must be a 3x3 matrix", field="cross_coupling")
    object.__setattr__(spec, "cross_coupling", readonly(cc))


def check_finite(value, field: str) -> np.ndarray:
    """``value`` as a float array, or :class:`SpecError` naming ``field`` if it is not numeric
    (a string, ``None``, a ragged list, a mapping) or not finite."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"must be a number or an array of numbers, got {value!r}",
                        field=field) from None
    if not np.all(np.isfinite(a)):
        raise SpecError(f"must be finite, got {value!r}", field=field)
    return a


def check_nonneg(value, field: str) -> np.ndarray:
    """``value`` (finite, >= 0 elementwise) as a float array, else :class:`SpecError`."""
    a = check_finite(value, field)
    if np.any(a < 0):
        raise SpecError(f"must be non-negative, got {value!r}", field=field)
    return a


def check_positive(value, field: str) -> np.ndarray:
    """``value`` (finite, > 0 elementwise) as a float array, else :class:`SpecError`."""
    a = check_finite(value, field)
    if np.any(a <= 0):
        raise SpecError(f"must be positive, got {value!r}", field=field)
    return a


def check_vector(value, n: int, field: str) -> np.ndarray:
    """Finite float array of shape ``(n,)`` (a scalar is broadcast), else :class:`SpecError`."""
    a = check_finite(value, field)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise SpecError(f"must have shape ({n},), got {a.shape}", field=field)
    return a


def check_dcm(A, field: str, tol: float = 1e-9) -> np.ndarray:
    """A proper orthonormal 3x3 matrix (``A A^T = I`` within ``tol``, ``det A = +1``)."""
    A = check_finite(A, field)
    if A.shape != (3, 3):
        raise SpecError(f"must be a 3x3 matrix, got shape {A.shape}", field=field)
    if np.max(np.abs(A @ A.T - np.eye(3))) > tol:
        raise SpecError("must be orthonormal (A A^T = I)", field=field)
    if np.linalg.det(A) < 0:
        raise SpecError("must be a proper rotation (det = +1), got a reflection", field=field)
    return A


def _unit(v, field):
    v = check_finite(v, field)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise SpecError("must be a non-zero vector", field=field)
    return v / n


# ------------------------------------------------------------------------------ small rotations

@checked
def small_rotation_quat(phi) -> np.ndarray:
    """Quaternion (scalar last) of rotation vector(s) ``phi`` (rad, (..., 3)), exact for any size.

    With ``q_err = q_ref^-1 (x) q`` (attopt's error convention), ``q = q_ref (x)
    small_rotation_quat(phi_B)`` has attitude error ``phi_B`` in ``B``.
    """
    phi = np.asarray(phi, dtype=float)
    a = np.linalg.norm(phi, axis=-1, keepdims=True)
    return np.concatenate([0.5 * np.sinc(a / (2 * np.pi)) * phi, np.cos(a / 2)], -1)


@checked(nonzero=('q',))
def rotvec_from_quat(q) -> np.ndarray:
    """Rotation vector(s) (rad, (..., 3), ``|phi| <= pi``, the short way) of unit quaternion(s)
    ``q`` (scalar last); exact inverse of :func:`small_rotation_quat`."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., 3:] < 0, -q, q)
    s = np.linalg.norm(q[..., :3], axis=-1, keepdims=True)
    ang = 2 * np.arctan2(s, q[..., 3:])
    # ang / s -> 2 / q4 as s -> 0 (q4 -> 1): no 0/0
    f = np.where(s > 1e-12, ang / np.where(s > 1e-12, s, 1.0), 2.0)
    return f * q[..., :3]


@checked
def rotvec_to_dcm(phi) -> np.ndarray:
    """Attitude matrix (..., 3, 3) of the frame rotated by rotation vector ``phi`` (rad) from
    the reference frame; ``I - [phi x]`` to first order."""
    return quat_to_dcm(small_rotation_quat(phi))


# ------------------------------------------------------------------------------------- mounting

@dataclass(frozen=True, slots=True, eq=False)
class Mounting:
    """Orientation of a sensor frame ``S`` in the body frame ``B``.

    Attributes
    ----------
    A_SB : array (3, 3)
        Nominal mounting DCM: ``v_S = A_SB v_B`` (what the flight software believes).
    misalignment_rad : array (3,)
        Rotation vector (rad, in ``S``) from the nominal to the true sensor frame:
        ``A_SB_true = rotvec_to_dcm(misalignment_rad) @ A_SB``. Unknown to the flight software,
        so it shows up as a bias of the measurement in ``B``.
    """

    A_SB: np.ndarray = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    misalignment_rad: np.ndarray = (0.0, 0.0, 0.0)

    def __post_init__(self):
        object.__setattr__(self, "A_SB", readonly(check_dcm(self.A_SB, "A_SB")))
        m = check_vector(self.misalignment_rad, 3, "misalignment_rad")
        if np.linalg.norm(m) > np.pi:
            raise SpecError("misalignment rotation must be below pi rad",
                            field="misalignment_rad")
        object.__setattr__(self, "misalignment_rad", readonly(m))

    @classmethod
    @checked(nonzero=("boresight_B", "axis_S", "reference_B"))
    def from_boresight(cls, boresight_B, axis_S=(0.0, 0.0, 1.0), reference_B=None,
                       misalignment_rad=(0.0, 0.0, 0.0)) -> "Mounting":
        """Mounting that puts sensor axis ``axis_S`` along ``boresight_B``.

        The roll about the boresight is fixed by ``reference_B`` (its component orthogonal to the
        boresight becomes the image of the first sensor axis orthogonal to ``axis_S``, taken in
        the order x, y, z); by default the body axis least aligned with the boresight.
        """
        b = _unit(boresight_B, "boresight_B")
        a = _unit(axis_S, "axis_S")

        def triad(e, ref):
            r = ref - np.dot(ref, e) * e
            if np.linalg.norm(r) < 1e-9:
                raise SpecError("reference is parallel to the boresight", field="reference_B")
            e1 = r / np.linalg.norm(r)
            return np.column_stack([e, e1, np.cross(e, e1)])

        eye = np.eye(3)
        ref_B = (eye[np.argmin(np.abs(b))] if reference_B is None
                 else _unit(reference_B, "reference_B"))
        ref_S = eye[np.argmin(np.abs(a))]
        E = triad(b, ref_B)
        F = triad(a, ref_S)
        return cls(A_SB=F @ E.T, misalignment_rad=misalignment_rad)

    @property
    def A_SB_true(self) -> np.ndarray:
        """True mounting DCM (with misalignment)."""
        return rotvec_to_dcm(self.misalignment_rad) @ self.A_SB

    @checked
    def true_sensor_from_inertial(self, q_BN) -> np.ndarray:
        """True ``A_SN = A_SB_true A_BN`` (..., 3, 3) for attitude(s) ``q_BN``."""
        return self.A_SB_true @ quat_to_dcm(q_BN)

    @checked
    def to_body(self, v_S) -> np.ndarray:
        """Body components ``A_SB^T v_S`` of sensor-frame vectors, with the nominal mounting."""
        return np.einsum("ji,...j->...i", self.A_SB, np.asarray(v_S, dtype=float))

    @checked(nonzero=('axis_S',))
    def axis_B(self, axis_S) -> np.ndarray:
        """Nominal body components of a sensor axis (e.g. the boresight)."""
        return self.A_SB.T @ np.asarray(axis_S, dtype=float)


# ------------------------------------------------------------------------ noise and quantisation

@checked(nonzero=('u',), nonneg=('sigma_rad',))
def perturb_direction(u, sigma_rad, rng: np.random.Generator) -> np.ndarray:
    """Unit vectors ``u`` (..., 3) rotated by a random small rotation perpendicular to ``u``.

    The error angle about each of the two axes orthogonal to ``u`` is Gaussian with standard
    deviation ``sigma_rad`` (rad, scalar or (...)): the QUEST measurement model of Shuster.
    ``sigma_rad = 0`` returns ``u`` unchanged (and draws no numbers).
    """
    u = np.asarray(u, dtype=float)
    sigma = np.asarray(sigma_rad, dtype=float)
    if np.all(sigma == 0):
        return u.copy()
    e = rng.standard_normal(u.shape) * sigma[..., None]
    e = e - np.sum(e * u, -1, keepdims=True) * u
    a = np.linalg.norm(e, axis=-1, keepdims=True)
    return np.cos(a) * u + np.sinc(a / np.pi) * e


@checked(nonneg=('lsb',))
def quantise(x, lsb):
    """Round ``x`` to the nearest multiple of ``lsb`` (no-op where ``lsb == 0``)."""
    x = np.asarray(x, dtype=float)
    lsb = np.asarray(lsb, dtype=float)
    safe = np.where(lsb > 0, lsb, 1.0)
    return np.where(lsb > 0, np.round(x / safe) * safe, x)


@checked(nonneg=('limit',), allow_inf=('limit',))
def saturate(x, limit):
    """Clip ``x`` to ``[-limit, limit]`` (``inf`` = no limit); returns (clipped, saturated)."""
    x = np.asarray(x, dtype=float)
    limit = np.asarray(limit, dtype=float)
    return np.clip(x, -limit, limit), np.abs(x) > limit


@checked(positive=('rate_hz',))
def sample_times(rate_hz: float, t0_s: float, tf_s: float, phase_s: float = 0.0) -> np.ndarray:
    """Sample instants (s) of a sensor at ``rate_hz`` in ``[t0_s, tf_s]``, offset by ``phase_s``."""
    check_positive(rate_hz, "rate_hz")
    if tf_s < t0_s:
        raise SpecError(f"the interval ends ({tf_s:g} s) before it starts ({t0_s:g} s)",
                        field="tf_s")
    dt = 1.0 / rate_hz
    k0 = np.ceil((t0_s - phase_s) / dt - 1e-9)
    k1 = np.floor((tf_s - phase_s) / dt + 1e-9)
    if k1 - k0 > MAX_SAMPLES:
        raise SpecError(f"more than {MAX_SAMPLES} samples; shorten the interval or lower the rate",
                        field="rate_hz")
    return phase_s + dt * np.arange(k0, k1 + 1)


# ----------------------------------------------------------------------------------- measurement

class MeasurementKind(str, Enum):
    """What ``Measurement.value`` holds."""

    UNIT_VECTOR = "unit_vector"   # value: unit vector in B, shape (..., 3)
    FIELD = "field"               # value: field vector in B (T), shape (..., 3)
    QUATERNION = "quaternion"     # value: q_BN estimate, shape (..., 4)
    RATE = "rate"                 # value: angular rate in B (rad/s), shape (..., 3)
    ANGLES = "angles"             # value: sensor angles (rad), shape (..., k)
    SCALAR = "scalar"             # value: raw scalar output (A, V, rad), shape (...,)
    BINARY = "binary"             # value: 0.0 / 1.0, shape (...,)
    CODE = "code"                 # value: decoded angle (rad); raw code word in aux["code"]


@dataclass(frozen=True, slots=True, eq=False)
class Measurement:
    """One measurement (or a batch of them along the leading axes).

    Attributes
    ----------
    t : array (...)
        Time stamp (s).
    value : array (..., *value_shape)
        The output, see ``kind``. **All-NaN exactly where ``valid`` is False**; where valid it is
        finite (checked here, a non-finite valid value raises :class:`NonFiniteError`).
    valid : bool array (...)
        Validity flag (e.g. Sun in the field of view and not eclipsed, tracker out of the
        exclusion cones, gyro not saturated).
    kind : MeasurementKind
    u_B : array (..., 3) or None
        For direction sensors: measured unit vector in ``B`` (with the nominal mounting), NaN
        where invalid.
    ref_N : array (..., 3) or None
        The matching reference unit vector in ``N`` (from the environment model); always finite.
    sigma_rad : array (...) or None
        1-sigma error (rad) per axis perpendicular to ``u_B`` (direction sensors).
    cov_B : array (..., 3, 3) or None
        Attitude-error covariance (rad^2) in ``B`` for quaternion outputs, with
        ``q_err = q_true^-1 (x) q_meas``.
    aux : mapping of str to read-only arrays
        Sensor-specific extras (raw outputs, code words, the true gyro bias, ...).
    """

    _attopt_nonfinite_ok: ClassVar[bool] = True  # NaN marks invalid samples (the contract)

    t: np.ndarray
    value: np.ndarray
    valid: np.ndarray
    kind: MeasurementKind
    u_B: np.ndarray | None = None
    ref_N: np.ndarray | None = None
    sigma_rad: np.ndarray | None = None
    cov_B: np.ndarray | None = None
    aux: Mapping | None = None

    def __post_init__(self):
        t = readonly(self.t)
        lead = t.shape
        valid = np.broadcast_to(np.asarray(self.valid, dtype=bool), lead)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "valid", readonly(valid, bool))
        object.__setattr__(self, "kind", MeasurementKind(self.kind))
        for name in ("value", "u_B"):
            a = getattr(self, name)
            if a is None:
                continue
            a = np.array(a, dtype=float)
            if a.shape[:len(lead)] != lead:
                raise DimensionError(f"{name} shape {a.shape} does not start with {lead}")
            mask = valid.reshape(lead + (1,) * (a.ndim - len(lead)))
            if not np.all(np.isfinite(np.where(mask, a, 0.0))):
                raise NonFiniteError(f"measurement {name} is not finite where flagged valid")
            object.__setattr__(self, name, readonly(np.where(mask, a, np.nan)))
        for name in ("ref_N", "sigma_rad", "cov_B"):
            a = getattr(self, name)
            if a is not None:
                object.__setattr__(self, name, readonly(a))
        object.__setattr__(self, "aux", FrozenMap(
            {k: readonly(v, None) for k, v in dict(self.aux or {}).items()}))

    @property
    def shape(self) -> tuple:
        """Batch shape (``()`` for a single measurement)."""
        return self.t.shape

    def __getitem__(self, idx) -> "Measurement":
        """The measurement(s) at batch index ``idx``."""
        if self.t.ndim == 0:
            raise DimensionError("a single measurement cannot be indexed")

        def pick(a):
            return None if a is None else a[idx]

        sig = self.sigma_rad
        if sig is not None and sig.shape[:1] == self.t.shape[:1]:
            sig = sig[idx]
        return Measurement(t=self.t[idx], value=self.value[idx], valid=self.valid[idx],
                           kind=self.kind, u_B=pick(self.u_B), ref_N=pick(self.ref_N),
                           sigma_rad=sig, cov_B=pick(self.cov_B),
                           aux={k: v[idx] if v.shape[:1] == self.t.shape[:1] else v
                                for k, v in self.aux.items()})


@runtime_checkable
class Sensor(Protocol):
    """What every sensor model provides (see :mod:`attopt.sensors`)."""

    rate_hz: float

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Measurement(s) at time(s) ``t_s`` (s) for true attitude ``q_BN``, body rate
        ``omega_B`` (rad/s, ``B``) and environment snapshot ``env``; see :mod:`attopt.sensors`."""


# ------------------------------------------------------------------------------------- inputs

def prepare_inputs(t_s, q_BN, omega_B=None, env=None, *, need_env: bool = True):
    """Broadcast and validate sensor inputs over a common leading (batch) shape.

    Parameters
    ----------
    t_s : float or array (n,)
        Time(s) (s).
    q_BN : array (4,) or (n, 4)
        Attitude(s), scalar last; normalised if within 1e-6 of unit norm, else refused.
    omega_B : array (3,) or (n, 3), optional
        Body rate(s) (rad/s, ``B``); zeros if None.
    env : EnvironmentSnapshot, optional
        Its batch shape must equal that of ``t_s`` (a single-time snapshot is allowed for a
        single time only).
    need_env : bool
        If True (sensors that look at the Sun, Earth, stars or field), ``env`` is required.

    Returns
    -------
    t (lead), q (lead, 4), omega (lead, 3)
    """
    t = np.asarray(t_s, dtype=float)
    if t.ndim > 1:
        raise DimensionError(f"t_s must be a scalar or 1-D, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise NonFiniteError("t_s must be finite")
    lead = t.shape
    q = np.asarray(q_BN, dtype=float)
    try:
        q = np.broadcast_to(q, lead + (4,))
    except ValueError:
        raise DimensionError(f"q_BN of shape {q.shape} does not match t of shape {lead}") from None
    q = check_unit_quaternion(q, field="q_BN")
    w = np.zeros(lead + (3,)) if omega_B is None else np.asarray(omega_B, dtype=float)
    try:
        w = np.broadcast_to(w, lead + (3,))
    except ValueError:
        raise DimensionError(f"omega_B of shape {w.shape} does not match t of shape {lead}") \
            from None
    if not np.all(np.isfinite(w)):
        raise NonFiniteError("omega_B must be finite")
    if env is None and need_env:
        raise SpecError("this sensor needs an environment snapshot (Environment(orbit).at(t))",
                        field="env")
    if env is not None and not hasattr(env, "shape"):
        raise SpecError("env must be an EnvironmentSnapshot", field="env")
    if env is not None and tuple(env.shape) != lead:
        raise DimensionError(f"environment batch shape {env.shape} does not match t {lead}")
    return t, q, w


def vector_observations(*measurements: Measurement):
    """Collect the valid direction observations of several measurements for a Wahba solver.

    Parameters
    ----------
    *measurements : Measurement
        Measurements with ``u_B``, ``ref_N`` and ``sigma_rad`` (any batch shape; e.g. a Sun
        sensor sample, a magnetometer sample, the stars of ``StarTracker.observe_stars``).

    Returns
    -------
    b_B : array (k, 3)
        Measured unit vectors in ``B`` (valid ones only).
    r_N : array (k, 3)
        Reference unit vectors in ``N``.
    sigma_rad : array (k,)
        1-sigma per axis (rad); the QUEST weight is ``1 / sigma_rad**2``.
    """
    bs, rs, ss = [], [], []
    for m in measurements:
        if not isinstance(m, Measurement):
            raise SpecError("expected Measurement objects", field="measurements")
        if m.u_B is None or m.ref_N is None or m.sigma_rad is None:
            raise SpecError(f"a {m.kind.value} measurement carries no direction observation "
                            "(u_B, ref_N, sigma_rad)", field="measurements")
        v = m.valid.reshape(-1)
        bs.append(m.u_B.reshape(-1, 3)[v])
        rs.append(np.broadcast_to(m.ref_N, m.u_B.shape).reshape(-1, 3)[v])
        ss.append(np.broadcast_to(m.sigma_rad, m.valid.shape).reshape(-1)[v])
    if not bs:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    return np.concatenate(bs), np.concatenate(rs), np.concatenate(ss)

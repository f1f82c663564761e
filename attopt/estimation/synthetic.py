"""Seeded synthetic truth and measurements consistent with the MEKF's noise model.

These generators exist so that the estimators can be tested and benchmarked against data whose
statistics are known exactly (the sensor *models* with mounting, FOV, quantisation and validity
live in :mod:`attopt.sensors`). All frames and conventions are those of :mod:`attopt.dynamics`.

The gyro sample over ``[t_k, t_k + dt]`` is the discrete equivalent of the continuous model
``omega_m = omega + beta + eta_v``, ``beta_dot = eta_u`` (Crassidis & Junkins' simulation form):

    beta_{k+1} = beta_k + sigma_u sqrt(dt) N_u,
    omega_m,k = omega_k + (beta_k + beta_{k+1})/2 + sqrt(sigma_v^2/dt + sigma_u^2 dt/12) N_v.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from attopt.dynamics.quaternion import quat_mul, quat_normalize, quat_to_dcm
from attopt.errors import SpecError
from attopt.validate import checked
from attopt.sensors.base import small_rotation_quat   # re-exported: one implementation

__all__ = ["GyroRun", "constant_rate_run", "star_tracker_quaternions", "vector_measurements",
           "small_rotation_quat"]


@dataclass(frozen=True, eq=False)
class GyroRun:
    """A truth trajectory with gyro samples.

    Attributes
    ----------
    t_s : ndarray (K + 1,)
        Epochs (s); sample ``k`` covers ``[t_k, t_{k+1}]``.
    q_BN : ndarray (K + 1, 4)
        True attitude at the epochs.
    omega_B : ndarray (K, 3)
        True body rate over each interval (rad/s).
    omega_meas_B : ndarray (K, 3)
        Gyro samples (rad/s).
    bias_B : ndarray (K + 1, 3)
        True gyro bias at the epochs (rad/s).
    """

    t_s: np.ndarray
    q_BN: np.ndarray
    omega_B: np.ndarray
    omega_meas_B: np.ndarray
    bias_B: np.ndarray


@checked(positive=('duration_s', 'dt_s'), nonneg=('sigma_arw', 'sigma_rrw'))
def constant_rate_run(duration_s: float, dt_s: float, omega_B, sigma_arw: float,
                      sigma_rrw: float, rng: np.random.Generator, *, q0_BN=(0, 0, 0, 1.0),
                      bias0_B=(0.0, 0.0, 0.0)) -> GyroRun:
    """Constant body-rate truth (exact quaternion steps) with gyro samples every ``dt_s``.

    Parameters
    ----------
    duration_s, dt_s : float
        Length of the run and gyro sample interval (s).
    omega_B : array_like (3,)
        True body rate (rad/s), constant in body axes.
    sigma_arw : float
        Angle random walk ``sigma_v`` (rad/s^1/2).
    sigma_rrw : float
        Rate random walk ``sigma_u`` (rad/s^3/2).
    rng : numpy.random.Generator
        Source of all randomness (explicit seed).
    """
    if not dt_s > 0 or not duration_s >= dt_s:
        raise SpecError("need 0 < dt_s <= duration_s", field="dt_s")
    if duration_s / dt_s > 1e8:
        raise SpecError("more than 1e8 samples; lengthen dt_s or shorten the run", field="dt_s")
    K = int(round(duration_s / dt_s))
    t = np.arange(K + 1) * dt_s
    w = np.broadcast_to(np.asarray(omega_B, float), (K, 3))
    step = small_rotation_quat(w[0] * dt_s)
    q = np.empty((K + 1, 4))
    q[0] = quat_normalize(np.asarray(q0_BN, float))
    # exact for constant body rate: q_{k+1} = q_k (x) exp(omega dt); renormalise sparsely
    qk = q[0]
    for k in range(K):
        qk = quat_mul(qk, step)
        if k % 100 == 0:
            qk = qk / np.linalg.norm(qk)
        q[k + 1] = qk
    bias = np.empty((K + 1, 3))
    bias[0] = bias0_B
    bias[1:] = bias[0] + np.cumsum(sigma_rrw * np.sqrt(dt_s) * rng.normal(size=(K, 3)), 0)
    s_meas = np.sqrt(sigma_arw ** 2 / dt_s + sigma_rrw ** 2 * dt_s / 12)
    omega_meas = w + 0.5 * (bias[:-1] + bias[1:]) + s_meas * rng.normal(size=(K, 3))
    return GyroRun(t, q, np.array(w), omega_meas, bias)


@checked(nonneg=('sigma_rad',))
def star_tracker_quaternions(q_true_BN, sigma_rad, rng: np.random.Generator):
    """Measured attitudes ``q_true (x) dq(v)``, ``v ~ N(0, diag(sigma^2))`` in body axes.

    ``sigma_rad`` is a scalar or per-axis (3,) 1-sigma (rad). Shapes (..., 4) -> (..., 4).
    """
    q = np.asarray(q_true_BN, float)
    v = np.broadcast_to(np.asarray(sigma_rad, float), (3,)) * rng.normal(size=q.shape[:-1] + (3,))
    return quat_mul(q, small_rotation_quat(v))


@checked(nonzero=('r_N',), nonneg=('sigma_rad',))
def vector_measurements(q_true_BN, r_N, sigma_rad: float, rng: np.random.Generator):
    """Body-frame unit vectors ``A r_N`` with isotropic perpendicular noise ``sigma_rad`` (rad).

    Shapes: ``q_true_BN`` (..., 4), ``r_N`` (..., 3) -> (..., 3).
    """
    r = np.asarray(r_N, float)
    r = r / np.linalg.norm(r, axis=-1, keepdims=True)
    b = np.einsum("...ij,...j->...i", quat_to_dcm(q_true_BN), r)
    n = sigma_rad * rng.normal(size=b.shape)
    n -= np.sum(n * b, -1, keepdims=True) * b
    b = b + n
    return b / np.linalg.norm(b, axis=-1, keepdims=True)

"""Run sensors along a truth trajectory at their own sample rates (for scenario runners).

:func:`sample_sensor` takes a truth history (times, ``q_BN``, ``omega_B``), picks the sensor's
sample instants with :func:`attopt.sensors.base.sample_times`, interpolates the attitude by
spherical linear interpolation (``scipy.spatial.transform.Slerp``; representation-independent,
so the scalar-last ``q_BN`` convention carries over) and the rate linearly, evaluates the
environment at all instants at once and calls ``sensor.measure`` once with the whole batch.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from attopt.dynamics.quaternion import check_unit_quaternion
from attopt.errors import DimensionError, SpecError
from attopt.validate import checked
from attopt.sensors.base import Measurement, sample_times

__all__ = ["interpolate_truth", "sample_sensor"]


@checked
def interpolate_truth(t_truth_s, q_BN, omega_B, t_s):
    """Attitude (slerp) and body rate (linear) of a truth history at times ``t_s``.

    Parameters
    ----------
    t_truth_s : array (n,)
        Strictly increasing truth times (s).
    q_BN : array (n, 4)
        Truth attitudes (scalar last).
    omega_B : array (n, 3)
        Truth body rates (rad/s, ``B``).
    t_s : array (m,)
        Query times inside ``[t_truth_s[0], t_truth_s[-1]]``.

    Returns
    -------
    q (m, 4), omega (m, 3)
    """
    tt = np.asarray(t_truth_s, dtype=float)
    q = check_unit_quaternion(np.asarray(q_BN, dtype=float), field="q_BN")
    w = np.asarray(omega_B, dtype=float)
    t = np.asarray(t_s, dtype=float)
    if tt.ndim != 1 or q.shape != tt.shape + (4,) or w.shape != tt.shape + (3,):
        raise DimensionError("truth arrays must have shapes (n,), (n, 4), (n, 3)")
    if tt.size < 2 or np.any(np.diff(tt) <= 0):
        raise SpecError("truth times must be strictly increasing (at least two)",
                        field="t_truth_s")
    if t.size and (t.min() < tt[0] - 1e-9 or t.max() > tt[-1] + 1e-9):
        raise SpecError("query times outside the truth history", field="t_s")
    t = np.clip(t, tt[0], tt[-1])
    qi = Slerp(tt, Rotation.from_quat(q))(t).as_quat()
    # keep the hemisphere of the truth (q and -q are the same attitude)
    k = np.clip(np.searchsorted(tt, t), 0, tt.size - 1)
    qi = np.where(np.sum(qi * q[k], -1, keepdims=True) < 0, -qi, qi)
    wi = np.stack([np.interp(t, tt, w[:, j]) for j in range(3)], -1)
    return qi, wi


@checked(nonfinite_out=True)
def sample_sensor(sensor, environment, t_truth_s, q_BN, omega_B, rng: np.random.Generator,
                  phase_s: float = 0.0) -> Measurement:
    """Measurements of ``sensor`` at its own rate over a truth history (one batched call).

    Parameters
    ----------
    sensor : object with ``rate_hz`` and ``measure(t, q, omega, env, rng)``
        Any sensor of :mod:`attopt.sensors` (a stateful :class:`~attopt.sensors.gyro.Gyro`
        continues its bias random walk).
    environment : attopt.environment.snapshot.Environment
        Evaluated at the sample times.
    t_truth_s, q_BN, omega_B : arrays (n,), (n, 4), (n, 3)
        Truth history (s, scalar-last quaternion, rad/s in ``B``).
    rng : numpy.random.Generator
    phase_s : float
        Offset of the sample instants (s).

    Returns
    -------
    Measurement
        Batch over the sample instants in ``[t_truth_s[0], t_truth_s[-1]]``.
    """
    rate = getattr(sensor, "rate_hz", None)
    if rate is None or not callable(getattr(sensor, "measure", None)):
        raise SpecError("sensor must have rate_hz and measure()", field="sensor")
    tt = np.asarray(t_truth_s, dtype=float)
    ts = sample_times(rate, float(tt[0]), float(tt[-1]), phase_s)
    if ts.size == 0:
        raise SpecError("no sample instant inside the truth history", field="t_truth_s")
    q, w = interpolate_truth(tt, q_BN, omega_B, ts)
    return sensor.measure(ts, q, w, environment.at(ts), rng)

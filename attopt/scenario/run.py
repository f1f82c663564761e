"""Fly a scenario: truth attitude, sensors (:mod:`attopt.sensors`), MEKF and per-epoch Wahba.

The gyro clock drives everything: truth is sampled at the gyro epochs ``t_k = k / f_gyro``, the
gyro sample at ``t_k`` holds the mean body rate over ``(t_{k-1}, t_k]`` and propagates the filter
to ``t_k``; then every other sensor sampled at ``t_k`` (its rate divides the gyro rate) updates
it. Invalid sensor samples (Sun outside the field of view or eclipsed, star tracker blinded,
...) reach the filter as missing measurements. Everything is deterministic given the seed.

A star tracker with ``output: star_vectors`` is modelled down to its stars
(``StarTracker.observe_stars``: catalogue, focal plane, centroid noise); its attitude solution
per frame is QUEST on those vectors with Shuster's covariance, which the MEKF takes as a
quaternion measurement (robust at any initial error, unlike sequential linearised star-vector
updates, which a 60 deg initial error defeats).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from attopt.dynamics.quaternion import dcm_to_quat, quat_conj, quat_error, quat_mul
from attopt.estimation.analytic import farrenkopf_steady_state
from attopt.estimation.mekf import MEKF
from attopt.estimation.wahba import solve_wahba, wahba_covariance
from attopt.scenario.loader import Scenario
from attopt.sensors.base import rotvec_from_quat, small_rotation_quat
from attopt.sensors.gyro import simulate_gyro

__all__ = ["EstimationRun", "run_scenario", "truth_attitude"]

_log = logging.getLogger(__name__)  # progress (stages) at INFO

STATUS_CODES = {"missing": 0, "accepted": 1, "rejected": 2, "reset": 3}


@dataclass(frozen=True, eq=False)
class EstimationRun:
    """Time histories of one scenario run (SI units, body axes for errors).

    Attributes
    ----------
    scenario : Scenario
    t_s : ndarray (m,)
        Record epochs (after the updates at those epochs).
    q_true_BN, q_est_BN : ndarray (m, 4)
    err_B_rad : ndarray (m, 3)
        Estimation error rotation vector, ``q_true = q_est (x) dq(err)`` (rad, body axes).
    sigma_B_rad : ndarray (m, 3)
        Filter 1-sigma attitude per axis (rad).
    bias_true_B, bias_est_B, bias_sigma_B : ndarray (m, 3)
        Gyro bias (rad/s, body): truth, estimate, filter 1-sigma.
    sensors : dict[str, dict]
        Per sensor: ``t_s`` (n,), ``valid`` (n,) bool, ``status`` (n,) int
        (:data:`STATUS_CODES`), ``nis`` (n,) and the filter's counters.
    wahba : dict or None
        ``t_s``, ``q_BN`` (NaN where invalid), ``valid``, ``err_rad`` (angle, rad), ``method``.
    gyro_valid : ndarray (K,) bool
    analytic : dict
        Farrenkopf steady state for gyro + star tracker (if a star tracker is flown).
    """

    scenario: Scenario
    t_s: np.ndarray
    q_true_BN: np.ndarray
    q_est_BN: np.ndarray
    err_B_rad: np.ndarray
    sigma_B_rad: np.ndarray
    bias_true_B: np.ndarray
    bias_est_B: np.ndarray
    bias_sigma_B: np.ndarray
    sensors: dict
    wahba: dict | None
    gyro_valid: np.ndarray
    analytic: dict = field(default_factory=dict)

    def save(self, out_dir, *, plots: bool = True, force: bool = False) -> dict:
        """Write the run into ``out_dir`` all or nothing; returns the summary dict
        (:func:`attopt.scenario.output.write_outputs`)."""
        from attopt.scenario.output import write_outputs
        return write_outputs(self, out_dir, plots=plots, force=force)


def truth_attitude(sc: Scenario, t_s):
    """True ``q_BN`` at times ``t_s`` (s), shape (n, 4)."""
    t = np.asarray(t_s, float)
    if sc.profile == "constant_rate":
        return quat_mul(sc.q0_BN, small_rotation_quat(t[:, None] * sc.rate_B_rad_s))
    # nadir pointing: B = O (LVLH): z to nadir, y to minus orbit normal, x completing
    r, v = sc.environment.orbit.state(t)
    z = -r / np.linalg.norm(r, axis=-1, keepdims=True)
    y = -np.cross(r, v)
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    x = np.cross(y, z)
    q = dcm_to_quat(np.stack([x, y, z], -2))      # rows: O axes in N -> A_BN
    # continuous sign (dcm_to_quat returns q4 >= 0)
    flip = np.cumsum(np.r_[0, (np.sum(q[1:] * q[:-1], -1) < 0)]) % 2 == 1
    return np.where(flip[:, None], -q, q)


def run_scenario(sc: Scenario) -> EstimationRun:
    """Fly ``sc`` and run the MEKF (and the per-epoch Wahba solver if configured)."""
    rng = np.random.default_rng(sc.seed)
    fg = sc.gyro.rate_hz
    dt = 1.0 / fg
    K = int(round(sc.duration_s * fg))
    t = np.arange(K + 1) * dt
    q_true = truth_attitude(sc, t)
    # mean body rate over each gyro interval
    omega = rotvec_from_quat(quat_mul(quat_conj(q_true[:-1]), q_true[1:])) / dt
    gyro = simulate_gyro(sc.gyro, t[1:], omega, rng, bias0_S=sc.gyro.bias0_rad_s, t_prev_s=0.0)
    w_meas = np.where(gyro.valid[:, None], gyro.value, np.nan)
    bias_true = np.vstack([sc.gyro.bias0_rad_s, np.asarray(gyro.aux["bias_B"])])

    # sensors, measured in one vectorised call each over their sample epochs (star vectors:
    # one call per frame, as the star tracker's star extraction takes a single time)
    samples = {}
    stars = None
    for name, s in sc.sensors.items():
        every = int(round(fg / s.rate_hz))
        idx = np.arange(every, K + 1, every)
        env = sc.environment.at(t[idx])
        if name == "star_tracker" and sc.star_tracker_output == "star_vectors":
            stars = [s.observe_stars(float(t[k]), q_true[k], omega[k - 1], env[j], rng)
                     for j, k in enumerate(idx)]
            samples[name] = (idx, _frames_to_quaternions(stars))
        elif getattr(s, "single_time", False) or type(s).__name__ == "GpsAttitudeSensor":
            # sensors whose measure takes one time (GPS attitude): one call per sample
            ms = [s.measure(float(t[k]), q_true[k], omega[k - 1], env[j], rng)
                  for j, k in enumerate(idx)]
            samples[name] = (idx, _stack_measurements(ms))
        else:
            m = s.measure(t[idx], q_true[idx], omega[idx - 1], env, rng)
            samples[name] = (idx, m)
    _log.info("'%s': truth and %d sensor stream(s) sampled; MEKF over %d gyro epochs", sc.name,
              len(samples) + 1, K)
    # filter
    q0 = quat_mul(q_true[0], small_rotation_quat(-sc.initial_error_rad))
    f = MEKF(sc.mekf, q0)
    every_rec = int(round(fg / sc.record_rate_hz))
    rec = np.arange(every_rec, K + 1, every_rec)
    by_epoch = {}
    for name, (idx, m) in samples.items():
        for j, k in enumerate(idx):
            by_epoch.setdefault(int(k), []).append((name, j))
    status = {n: np.zeros(len(idx), dtype=np.int8) for n, (idx, _) in samples.items()}
    nis = {n: np.full(len(idx), np.nan) for n, (idx, _) in samples.items()}
    out_q = np.empty((len(rec), 4))
    out_P = np.empty((len(rec), 6))
    out_b = np.empty((len(rec), 3))
    r_i = 0
    for k in range(1, K + 1):
        wk = w_meas[k - 1]
        f.propagate(None if not np.isfinite(wk).all() else wk, dt)
        for name, j in by_epoch.get(k, ()):
            m = samples[name][1]
            if name == "star_tracker" or getattr(m, "cov_B", None) is not None:
                res = (f.update_quaternion(m.value[j], R_B=m.cov_B[j], sensor=name)
                       if m.valid[j] else f.update_quaternion(None, sensor=name))
            elif all(getattr(m, k, None) is not None for k in ("u_B", "ref_N", "sigma_rad")):
                res = f.update_vector(m.u_B[j] if m.valid[j] else None, m.ref_N[j],
                                      float(np.max(np.atleast_1d(m.sigma_rad[j]))),
                                      sensor=name)
            else:
                continue        # scalar, binary or code output: recorded, not filtered
            status[name][j] = STATUS_CODES[res.status]
            nis[name][j] = res.nis
        if r_i < len(rec) and rec[r_i] == k:
            out_q[r_i] = f.q_BN
            out_P[r_i] = np.diag(f.P)
            out_b[r_i] = f.bias_B
            r_i += 1

    qt = q_true[rec]
    err = rotvec_from_quat(quat_error(out_q, qt))     # exact, also while the error is large
    sensors = {}
    for name, (idx, m) in samples.items():
        st = f.stats.get(name)
        sensors[name] = {"t_s": t[idx], "valid": np.asarray(m.valid), "status": status[name],
                         "nis": nis[name],
                         "accepted": st.accepted if st else 0,
                         "rejected": st.rejected if st else 0,
                         "missing": st.missing if st else 0,
                         "resets": st.resets if st else 0}

    wahba = None
    if sc.wahba_method is not None:
        wahba = _wahba_per_epoch(sc, samples, stars, q_true)
    analytic = {}
    if "star_tracker" in sc.sensors and sc.star_tracker_output == "quaternion":
        st = sc.sensors["star_tracker"]
        ff = farrenkopf_steady_state(st.sigma_cross_rad, sc.gyro.arw_rad_sqrt_s,
                                     sc.gyro.rrw_rad_s_sqrt_s, 1.0 / st.rate_hz)
        fr = farrenkopf_steady_state(st.sigma_roll_rad, sc.gyro.arw_rad_sqrt_s,
                                     sc.gyro.rrw_rad_s_sqrt_s, 1.0 / st.rate_hz)
        analytic = {"farrenkopf_sigma_att_post_cross_rad": ff.sigma_att_post_rad,
                    "farrenkopf_sigma_att_post_roll_rad": fr.sigma_att_post_rad,
                    "farrenkopf_sigma_bias_post_rad_s": ff.sigma_bias_post_rad_s,
                    "note": "single-axis steady state per star-tracker axis (cross-boresight "
                            "and roll noise), valid while the tracker is available"}
    return EstimationRun(sc, t[rec], qt, out_q, err, np.sqrt(out_P[:, :3]), bias_true[rec],
                         out_b, np.sqrt(out_P[:, 3:]), sensors, wahba, np.asarray(gyro.valid),
                         analytic)


def _stack_measurements(ms):
    """One namespace of stacked arrays from single-time measurements (value, valid, u_B,
    ref_N, sigma_rad, cov_B where present)."""
    out = {"value": np.array([np.asarray(m.value, dtype=float) for m in ms]),
           "valid": np.array([bool(np.all(m.valid)) for m in ms])}
    for key in ("u_B", "ref_N", "sigma_rad", "cov_B"):
        vals = [getattr(m, key, None) for m in ms]
        if all(v is not None for v in vals):
            out[key] = np.array([np.asarray(v, dtype=float) for v in vals])
        else:
            out[key] = None
    return SimpleNamespace(**out)


def _star_arrays(frames):
    """Pad the star vectors of each frame into (n, k, 3) arrays with zero weights."""
    width = max(max((fr.u_B.shape[0] for fr in frames), default=0), 1)
    b = np.zeros((len(frames), width, 3))
    r = np.zeros((len(frames), width, 3))
    w = np.zeros((len(frames), width))
    for j, fr in enumerate(frames):
        k = fr.u_B.shape[0]
        if k and bool(fr.aux["frame_valid"]):
            b[j, :k], r[j, :k] = fr.u_B, fr.ref_N
            w[j, :k] = 1 / fr.sigma_rad ** 2
    return b, r, w


def _frames_to_quaternions(frames):
    """The star tracker's own attitude solution per frame: QUEST on its star vectors (one
    vectorised call over all frames) with Shuster's covariance, as a quaternion measurement.
    Frames with too few or degenerate stars are invalid (never a guessed attitude)."""
    b, r, w = _star_arrays(frames)
    sol = solve_wahba(b, r, w, method="quest", on_invalid="flag")
    cov = wahba_covariance(b, w)
    valid = sol.valid & np.all(np.isfinite(cov), axis=(1, 2))
    return SimpleNamespace(value=np.where(valid[:, None], sol.q_BN, np.nan), valid=valid,
                           cov_B=np.where(valid[:, None, None], cov, np.nan))


def _wahba_per_epoch(sc: Scenario, samples, stars, q_true):
    """One Wahba problem per epoch from the configured vector sensors (ragged: zero weights)."""
    names = sc.wahba_sensors
    idx = samples[names[0]][0]
    cols_b, cols_r, cols_w = [], [], []
    for n in names:
        if n == "star_tracker":
            b, r, w = _star_arrays(stars)
        else:
            m = samples[n][1]
            b = np.nan_to_num(m.u_B)[:, None]
            r = np.asarray(m.ref_N)[:, None]
            w = np.where(m.valid, 1 / m.sigma_rad ** 2, 0.0)[:, None]
        cols_b.append(b)
        cols_r.append(r)
        cols_w.append(w)
    b, r, w = (np.concatenate(c, 1) for c in (cols_b, cols_r, cols_w))
    sol = solve_wahba(b, r, w, method=sc.wahba_method, on_invalid="flag")
    e_w = np.full(len(idx), np.nan)
    v = sol.valid
    dq = quat_error(sol.q_BN[v], q_true[idx][v])
    e_w[v] = 2 * np.arctan2(np.linalg.norm(dq[:, :3], axis=-1), np.abs(dq[:, 3]))
    return {"t_s": samples[names[0]][0] / sc.gyro.rate_hz, "q_BN": sol.q_BN, "valid": v,
            "flags": sol.flags, "err_rad": e_w, "method": sc.wahba_method,
            "sensors": list(names)}

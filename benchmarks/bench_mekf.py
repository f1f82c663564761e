"""B5 -- MEKF step (docs/benchmarks.md).

Gyro at 10 Hz (ARW 1e-5 rad/s^1/2, RRW 1e-8 rad/s^3/2), star tracker at 1 Hz (1e-5 rad per axis),
one hour of a 0.1 deg/s slew, fixed seed. Prints microseconds per propagate and per update
(median, p99, max), the steady-state 1-sigma attitude error per axis beside Farrenkopf's analytic
value for the same noise, the filter's own sigma, NEES and the bias estimate.

Side by side: the `ahrs` package's quaternion EKF (ahrs.filters.EKF; gyro + two vector
observations at every step, no gyro-bias state) against attopt's MEKF fed the *same* gyro and
two-vector streams (Sun 1e-3 rad, magnetometer 5e-3 rad, every 0.1 s) over the first --side-s
seconds. ahrs' measurement model h(q) is A_BN(q) r with a scalar-first [w, x, y, z] quaternion
(its documented h matches attopt's A_BN row by row), so [x, y, z, w] is attopt's q_BN; its
accelerometer reference `a_ref` and `m_ref` are set to the two inertial directions.

Run:  python benchmarks/bench_mekf.py [--hours 1] [--seed 5] [--side-s 600]
Timing: time.perf_counter around each call; medians, 99th percentiles and maxima over all calls.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from attopt.dynamics.quaternion import quat_error, quat_mul
from attopt.estimation.analytic import farrenkopf_steady_state
from attopt.estimation.mekf import MEKF, MEKFConfig
from attopt.estimation.synthetic import (constant_rate_run, small_rotation_quat,
                                         star_tracker_quaternions, vector_measurements)

SV, SU, SST = 1e-5, 1e-8, 1e-5
DT, EVERY = 0.1, 10
RATE = np.deg2rad(0.1) * np.array([0.6, 0.0, 0.8])     # 0.1 deg/s slew about a fixed body axis
BIAS0 = np.array([2e-5, -1e-5, 3e-5])                    # rad/s (4 to 6 deg/h)


def att_err(q_est, q_true):
    dq = quat_error(q_est, q_true)
    return 2 * dq[..., :3] * np.sign(dq[..., 3:])


def stats_us(ts):
    ts = np.asarray(ts) * 1e6
    return f"median {np.median(ts):7.1f}  p99 {np.percentile(ts, 99):7.1f}  max {ts.max():8.1f}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--settle-s", type=float, default=600.0)
    ap.add_argument("--side-s", type=float, default=600.0)
    a = ap.parse_args(argv)
    print("B5 MEKF step")
    print(f"machine: nproc={len(os.sched_getaffinity(0))} ({platform.machine()}), python "
          f"{platform.python_version()}, numpy {np.__version__}")
    print("timing: time.perf_counter around every call; median / p99 / max over all calls")
    rng = np.random.default_rng(a.seed)
    T = 3600.0 * a.hours
    run = constant_rate_run(T, DT, RATE, SV, SU, rng, bias0_B=BIAS0)
    q_st = star_tracker_quaternions(run.q_BN[EVERY::EVERY], SST, rng)
    print(f"run: {T:.0f} s, gyro {1 / DT:.0f} Hz (ARW {SV:g} rad/s^0.5, RRW {SU:g} rad/s^1.5), "
          f"star tracker {1 / (DT * EVERY):.0f} Hz ({SST:g} rad/axis), slew 0.1 deg/s, true "
          f"initial bias {BIAS0.tolist()} rad/s, seed {a.seed}")

    cfg = MEKFConfig(SV, SU, sigma0_att_rad=1e-2, sigma0_bias_rad_s=1e-4)
    q0 = quat_mul(run.q_BN[0], small_rotation_quat(np.deg2rad([0.3, -0.2, 0.1])))
    f = MEKF(cfg, q0)
    tp, tu, e_post, e_pre, sig, nees6, nees3 = [], [], [], [], [], [], []
    K = len(run.omega_meas_B)
    for k in range(K):
        t0 = time.perf_counter()
        f.propagate(run.omega_meas_B[k], DT)
        tp.append(time.perf_counter() - t0)
        if (k + 1) % EVERY == 0:
            j = (k + 1) // EVERY - 1
            e_pre.append(att_err(f.q_BN, run.q_BN[k + 1]))
            t0 = time.perf_counter()
            f.update_quaternion(q_st[j], SST)
            tu.append(time.perf_counter() - t0)
            e = att_err(f.q_BN, run.q_BN[k + 1])
            x = np.r_[e, run.bias_B[k + 1] - f.bias_B]
            P = f.P
            e_post.append(e)
            sig.append(np.sqrt(np.diag(P)[:3]))
            nees6.append(x @ np.linalg.solve(P, x))
            nees3.append(e @ np.linalg.solve(P[:3, :3], e))
    tp, tu = np.array(tp), np.array(tu)
    print(f"\nper call (us): propagate {stats_us(tp)}")
    print(f"               update    {stats_us(tu)}")
    print(f"               full step (10 propagates + 1 update per second): "
          f"{(tp.sum() + tu.sum()) / len(tu) * 1e6 / (EVERY + 1):.1f} us per call on average")

    s = int(a.settle_s / (DT * EVERY))
    ep, em, sg = np.array(e_post)[s:], np.array(e_pre)[s:], np.array(sig)[s:]
    ff = farrenkopf_steady_state(SST, SV, SU, DT * EVERY)
    print(f"\nsteady state (after {a.settle_s:.0f} s, {len(ep)} star-tracker epochs), 1-sigma (urad):")
    print(f"  {'':28} {'x':>8} {'y':>8} {'z':>8}   Farrenkopf")
    rms = np.sqrt(np.mean(ep**2, 0)) * 1e6
    rms_pre = np.sqrt(np.mean(em**2, 0)) * 1e6
    print(f"  {'RMS error after update':28} {rms[0]:8.3f} {rms[1]:8.3f} {rms[2]:8.3f}   "
          f"{ff.sigma_att_post_rad * 1e6:.3f}")
    print(f"  {'RMS error before update':28} {rms_pre[0]:8.3f} {rms_pre[1]:8.3f} "
          f"{rms_pre[2]:8.3f}   {ff.sigma_att_pre_rad * 1e6:.3f}")
    ms = sg.mean(0) * 1e6
    print(f"  {'filter sigma after update':28} {ms[0]:8.3f} {ms[1]:8.3f} {ms[2]:8.3f}")
    print(f"  ratio RMS/Farrenkopf: {np.round(rms / (ff.sigma_att_post_rad * 1e6), 3).tolist()}")
    n6, n3 = np.array(nees6)[s:], np.array(nees3)[s:]
    print(f"\nNEES (time mean over steady state): 6-state {n6.mean():.2f} (expect 6), "
          f"attitude {n3.mean():.2f} (expect 3); fraction of epochs with attitude NEES above the "
          f"chi2(3) 99% point {np.mean(n3 > 11.345):.2%} (expect ~1%)")
    print("  (the bias error decorrelates over ~(sigma_bias/sigma_u)^2 ~ 1000 s, so one run holds "
          "only a few independent bias samples; tests/test_estimation_mekf.py checks NEES over "
          "Monte Carlo runs)")
    eb = run.bias_B[-1] - f.bias_B
    print(f"bias: true {np.round(run.bias_B[-1] * 1e6, 3).tolist()} urad/s, error "
          f"{np.round(eb * 1e6, 4).tolist()} urad/s, filter sigma "
          f"{np.round(f.sigma_bias_rad_s * 1e6, 4).tolist()} urad/s (Farrenkopf "
          f"{ff.sigma_bias_post_rad_s * 1e6:.4f})")
    st = f.stats["star_tracker"]
    print(f"star tracker updates: accepted {st.accepted}, rejected by the gate {st.rejected}, "
          f"resets {st.resets}")

    side(a, run, rng)
    return 0


def side(a, run, rng):
    try:
        import ahrs
        from ahrs.filters import EKF
    except ImportError:
        print("\nahrs not installed (pip install ahrs, or the project's 'bench' extra): skipped")
        return
    n = min(int(a.side_s / DT), len(run.omega_meas_B))
    sun_N = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    mag_N = np.array([0.9, 0.4, -0.1]) / np.linalg.norm([0.9, 0.4, -0.1])
    ss, sm = 1e-3, 5e-3
    q = run.q_BN[1:n + 1]
    b_sun = vector_measurements(q, sun_N, ss, rng)
    b_mag = vector_measurements(q, mag_N, sm, rng)
    gyr = run.omega_meas_B[:n]
    print(f"\nside by side, first {a.side_s:.0f} s, gyro + Sun ({ss:g} rad) + magnetometer "
          f"({sm:g} rad) at 10 Hz, same streams (ahrs {ahrs.__version__}):")
    # attopt MEKF
    f = MEKF(MEKFConfig(SV, SU, sigma0_att_rad=1e-2, sigma0_bias_rad_s=1e-4), run.q_BN[0])
    ts, ea = [], []
    for k in range(n):
        t0 = time.perf_counter()
        f.propagate(gyr[k], DT)
        f.update_vector(b_sun[k], sun_N, ss, sensor="sun")
        f.update_vector(b_mag[k], mag_N, sm, sensor="mag")
        ts.append(time.perf_counter() - t0)
        ea.append(att_err(f.q_BN, q[k]))
    # ahrs EKF, on the same streams and (its best case) on the gyro with the true bias removed
    def ahrs_run(g):
        ekf = EKF(frequency=1 / DT, magnetic_ref=mag_N, noises=[SV**2 / DT, ss**2, sm**2])
        ekf.a_ref = sun_N.copy()
        ekf.mag = b_mag          # ahrs decides between 3- and 6-row models on this attribute
        q0 = run.q_BN[0]
        qa = np.array([q0[3], q0[0], q0[1], q0[2]])
        ts_, es_ = [], []
        for k in range(n):
            t0 = time.perf_counter()
            qa = ekf.update(qa, g[k], b_sun[k], b_mag[k], dt=DT)
            ts_.append(time.perf_counter() - t0)
            es_.append(att_err(np.array([qa[1], qa[2], qa[3], qa[0]]), q[k]))
        return ts_, es_
    ta, eh = ahrs_run(gyr)
    tb, eb = ahrs_run(gyr - 0.5 * (run.bias_B[:n] + run.bias_B[1:n + 1]))
    half = n // 2
    for name, t_, e_ in (("attopt MEKF (+ bias state)", ts, ea), ("ahrs EKF (no bias state)", ta, eh),
                         ("ahrs EKF, true bias removed", tb, eb)):
        e_ = np.array(e_)[half:]
        rms = np.sqrt(np.mean(e_**2, 0)) * 1e6
        print(f"  {name:<28} step {stats_us(t_)} us;  RMS error last half (urad) "
              f"{np.round(rms, 1).tolist()}")
    print("  (one step = propagate + Sun update + magnetometer update; the true gyro bias of "
          f"{np.linalg.norm(BIAS0) * 1e6:.0f} urad/s is uncorrected in ahrs' EKF)")


if __name__ == "__main__":
    raise SystemExit(main())

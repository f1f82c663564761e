"""B4 -- Wahba batch (docs/benchmarks.md).

100,000 problems, each 2 to 10 unit-vector pairs, true attitudes uniformly random, noise 1e-3 rad,
weights 1/sigma^2, fixed seed. Prints, per solver: total time (median over repeats) and
microseconds per problem, RMS and max error against the truth, max disagreement between the
solvers; before that the default path side by side with a plain vectorised numpy.linalg.eigh
q-method on uniform two- and three-vector batches (issue 11 item 7: >= 2x); then the `ahrs` package (QUEST, Davenport q-method, TRIAD; the project's `bench` extra)
on the two-vector problems of the same batch, side by side with attopt on the same inputs.

Run:  python benchmarks/bench_wahba.py [--n 100000] [--repeats 5] [--subset 2000] [--seed 4]

Timing: time.perf_counter around each batch call (validation included), median of --repeats
runs; single-problem loops are timed as a whole and divided by their length.

ahrs conventions (checked in this script against the truth, not assumed): ahrs' QUEST and
Davenport build the same B = sum w b r^T and K as attopt but return a scalar-FIRST quaternion
[w, x, y, z]; reordered to [x, y, z, w] it is attopt's q_BN. ahrs.TRIAD's rotation matrix is
attopt's A_BN (b = A r), while its 'quaternion' output is the conjugate of q_BN, so the matrix is
used. ahrs' QUEST and Davenport are hard-wired to two observations (accelerometer + magnetometer
against fixed references); the per-problem references are set on the objects (`g_q`, `m_q`, `w`).
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
from scipy.spatial.transform import Rotation

from attopt.dynamics.quaternion import dcm_to_quat, quat_angle, quat_error, quat_to_dcm
from attopt.estimation.wahba import solve_wahba

SOLVERS = ("svd", "q_method", "quest", "quest_gibbs", "triad")


def make_batch(n, seed, sigma=1e-3, n_min=2, n_max=10):
    """Seeded batch: truth q (n, 4), b (n, n_max, 3), r (n, n_max, 3), weights (n, n_max)."""
    rng = np.random.default_rng(seed)
    q = Rotation.random(n, random_state=seed).as_quat()
    count = rng.integers(n_min, n_max + 1, size=n)
    r = rng.normal(size=(n, n_max, 3))
    r /= np.linalg.norm(r, axis=-1, keepdims=True)
    b = np.einsum("kij,knj->kni", quat_to_dcm(q), r)
    noise = sigma * rng.normal(size=b.shape)
    noise -= np.sum(noise * b, -1, keepdims=True) * b          # perpendicular, sigma per axis
    b = b + noise
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    w = np.where(np.arange(n_max)[None] < count[:, None], 1.0 / sigma**2, 0.0)
    return q, b, r, w, count


def eigh_q_method(b, r, w):
    """The plain vectorised q-method (the issue-11 yardstick): K from B, numpy.linalg.eigh."""
    B = np.einsum("kn,kni,knj->kij", w, b, r)
    S = B + np.swapaxes(B, 1, 2)
    sig = np.trace(B, axis1=1, axis2=2)
    z = np.stack([B[:, 1, 2] - B[:, 2, 1], B[:, 2, 0] - B[:, 0, 2], B[:, 0, 1] - B[:, 1, 0]], -1)
    K = np.empty((len(B), 4, 4))
    K[:, :3, :3] = S - sig[:, None, None] * np.eye(3)
    K[:, :3, 3] = K[:, 3, :3] = z
    K[:, 3, 3] = sig
    q = np.linalg.eigh(K)[1][:, :, -1]
    return q * np.sign(q[:, 3:])


def versus_eigh(n, seed, repeats):
    """Default solve_wahba (validation included) against the plain eigh q-method on uniform
    two- and three-vector batches; interleaved runs, median and min of ``repeats``."""
    print(f"default path (solve_wahba(b, r, w, on_invalid='flag'): method 'quest', input "
          f"validation and loss included) vs a plain vectorised numpy.linalg.eigh q-method "
          f"(no validation), {n} problems, {repeats} interleaved runs each:")
    print(f"{'vectors':>7} {'eigh med s':>11} {'eigh min s':>11} {'attopt med s':>13} "
          f"{'attopt min s':>13} {'speed-up med':>13} {'min':>6} {'max |diff| rad':>15} "
          f"{'target 2x':>9}")
    out = {}
    for nv in (2, 3):
        q, b, r, w, _ = make_batch(n, seed + nv, n_min=nv, n_max=nv)
        te, ta = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            qe = eigh_q_method(b, r, w)
            te.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            sol = solve_wahba(b, r, w, on_invalid="flag")
            ta.append(time.perf_counter() - t0)
        me, ma = float(np.median(te)), float(np.median(ta))
        d = err(qe, sol.q_BN)
        print(f"{nv:7d} {me:11.3f} {min(te):11.3f} {ma:13.3f} {min(ta):13.3f} {me / ma:13.2f} "
              f"{min(te) / min(ta):6.2f} {np.nanmax(d):15.2e} "
              f"{'met' if me / ma >= 2 else 'NOT met':>9}")
        out[nv] = me / ma
    print()
    return out


def err(q_ref, q):
    return quat_angle(quat_error(q_ref, q))


def timed(fn, repeats):
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return out, float(np.median(ts)), float(np.min(ts))


def ahrs_solve(kind, b, r, w):
    """Solve two-vector problems one by one with ahrs; returns q_BN scalar-last (m, 4)."""
    from ahrs.filters import QUEST, TRIAD, Davenport
    m = len(b)
    out = np.empty((m, 4))
    if kind == "TRIAD":
        est = TRIAD(v1=r[0, 0], v2=r[0, 1])
        for k in range(m):
            est.v1, est.v2 = r[k, 0], r[k, 1]
            out[k] = dcm_to_quat(est.estimate(b[k, 0], b[k, 1]))   # its matrix is A_BN
        return out
    est = QUEST() if kind == "QUEST" else Davenport()
    for k in range(m):
        est.g_q, est.m_q, est.w = r[k, 0], r[k, 1], w[k, :2] / w[k, :2].sum()
        qa = np.real(est.estimate(b[k, 0], b[k, 1]))   # scalar first [w, x, y, z]
        out[k] = [qa[1], qa[2], qa[3], qa[0]]
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--subset", type=int, default=2000, help="two-vector problems for ahrs")
    ap.add_argument("--seed", type=int, default=4)
    a = ap.parse_args(argv)

    print("B4 Wahba batch")
    print(f"machine: nproc={len(os.sched_getaffinity(0))} ({platform.processor() or platform.machine()}),"
          f" python {platform.python_version()}, numpy {np.__version__}")
    print(f"timing: time.perf_counter, median of {a.repeats} runs of the whole batch "
          "(input validation included)")
    versus_eigh(a.n, a.seed, a.repeats)
    q, b, r, w, count = make_batch(a.n, a.seed)
    print(f"problems: {a.n}, vectors per problem 2..10 (mean {count.mean():.2f}), noise 1e-3 rad,"
          f" weights 1/sigma^2, seed {a.seed}\n")

    sols = {}
    print(f"{'solver':<12} {'total s':>9} {'min s':>8} {'us/problem':>11} {'RMS err rad':>12} "
          f"{'max err rad':>12} {'valid':>7}")
    for m in SOLVERS:
        sol, med, mn = timed(lambda: solve_wahba(b, r, w, method=m, on_invalid="flag"),
                             a.repeats)
        sols[m] = sol
        e = err(q, sol.q_BN)
        print(f"{m:<12} {med:9.3f} {mn:8.3f} {med / a.n * 1e6:11.2f} "
              f"{np.sqrt(np.nanmean(e**2)):12.3e} {np.nanmax(e):12.3e} {sol.valid.mean():7.2%}")

    well = sols["svd"].observability > 0.05
    print(f"\nmax disagreement between solvers (rad); all problems | the {well.mean():.1%} with "
          "observability > 0.05 (vectors > ~6 deg apart):")
    names = ("svd", "q_method", "quest", "quest_gibbs")
    for i, m1 in enumerate(names):
        for m2 in names[i + 1:]:
            d = err(sols[m1].q_BN, sols[m2].q_BN)
            print(f"  {m1:>11} vs {m2:<11} {np.nanmax(d):.3e} | {np.nanmax(d[well]):.3e}")
    # consistency of the optimal solution with Shuster's covariance (weights are 1/sigma^2)
    from attopt.dynamics.quaternion import quat_error as qe
    from attopt.estimation.wahba import wahba_covariance
    dq = qe(sols["quest"].q_BN, q)
    e = 2 * dq[:, :3] * np.sign(dq[:, 3:])
    P = wahba_covariance(b, w)
    nees = np.einsum("ki,kij,kj->k", e, np.linalg.inv(P), e)
    print(f"QUEST error vs its covariance [sum a (I - b b^T)]^-1: mean NEES {nees.mean():.3f} "
          f"(expect 3), median error {np.median(np.linalg.norm(e, axis=1)):.3e} rad")

    # ---- ahrs side by side on the two-vector problems of the same batch
    try:
        import ahrs
    except ImportError:
        print("\nahrs not installed (pip install ahrs, or the project's 'bench' extra): skipped")
        return 0
    idx = np.flatnonzero(count == 2)[: a.subset]
    bs, rs, ws, qs = b[idx, :2], r[idx, :2], w[idx, :2], q[idx]
    m = len(idx)
    print(f"\nahrs {ahrs.__version__} vs attopt on the first {m} two-vector problems of the batch"
          " (identical inputs)")
    print(f"{'implementation':<28} {'us/problem':>11} {'RMS err rad':>12} {'max err rad':>12} "
          f"{'max |diff| to attopt':>21}")
    ours = {}
    for meth in ("quest", "q_method", "triad"):
        sol, med, _ = timed(lambda: solve_wahba(bs, rs, ws, method=meth), a.repeats)
        ours[meth] = sol.q_BN
        e = err(qs, sol.q_BN)
        print(f"{'attopt ' + meth + ' (batch)':<28} {med / m * 1e6:11.2f} "
              f"{np.sqrt(np.mean(e**2)):12.3e} {e.max():12.3e} {'-':>21}")
        n1 = min(m, 300)
        _, med1, _ = timed(lambda: [solve_wahba(bs[k], rs[k], ws[k], method=meth)
                                    for k in range(n1)], 1)
        print(f"{'attopt ' + meth + ' (1 per call)':<28} {med1 / n1 * 1e6:11.2f}")
    print("  (attopt is built for batches: one problem per call pays ~1 ms of numpy call overhead "
          "for validation, flags and the 180-deg guard; batch the epochs instead)")
    for kind, mine in (("QUEST", "quest"), ("Davenport", "q_method"), ("TRIAD", "triad")):
        qa, med, _ = timed(lambda: ahrs_solve(kind, bs, rs, ws), 1)
        e = err(qs, qa)
        print(f"{'ahrs ' + kind + ' (1 per call)':<28} {med / m * 1e6:11.2f} "
              f"{np.sqrt(np.mean(e**2)):12.3e} {e.max():12.3e} "
              f"{err(ours[mine], qa).max():21.3e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

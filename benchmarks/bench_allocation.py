"""B3 (docs/benchmarks.md): four-wheel pyramid allocation with limits.

A as in B2 (a = 1/sqrt(3)), |u_i| <= 0.1 N m, 10,000 commanded body torques drawn with a fixed
seed uniformly in |T_j| <= 0.25 N m. attopt's convention: the wheels' body torque is ``-A u``
(u = motor torque on the wheels); the box and the limits are symmetric, so every figure equals
the one for ``A u`` with ``u -> -u``.

Figures, one row each for the clipped pseudo-inverse, the default allocator (closed forms where
they verifiably solve the QP, else the default backend DAQP) and the same QP with every command
sent through each available backend (``daqp`` direct, every ``qpsolvers:<name>``; the
qpsolvers rows on the first --n-slow commands, as qpsolvers' OSQP is set up on every call):
median / p99 / max us per allocation (whole ``allocate()`` call including attopt's Python
wrapper and result object), max |(-A) u - T| over the feasible commands, max limit violation,
for the infeasible ones the angle between the achieved and the commanded torque, and the
largest difference to the default allocator's commands. Timing: ``time.perf_counter``
around each call, after 200 warm-up calls, single process.

Run: ``python benchmarks/bench_allocation.py [--n 10000] [--seed 3] [--n-slow 1000]``
"""
from __future__ import annotations

import argparse
import importlib.metadata
import os
import platform
import time

import numpy as np

from attopt.actuators.wheels import WheelArraySpec
from attopt.mpc.allocation import WheelAllocator, available_backends


def _stats_us(t):
    t = np.asarray(t) * 1e6
    return f"median {np.median(t):7.1f}  p99 {np.percentile(t, 99):7.1f}  max {t.max():8.1f}"


def _ver(mod):
    try:
        return importlib.metadata.version(mod)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _run(alloc, Ts, warm=200, clock=time.perf_counter):
    """Time ``alloc.allocate`` on each command after ``warm`` warm-up calls."""
    for T in np.random.default_rng(99).uniform(-0.25, 0.25, (warm, 3)):
        alloc.allocate(T)
    t, res = [], []
    for T in Ts:
        t0 = clock()
        r = alloc.allocate(T)
        t.append(clock() - t0)
        res.append(r)
    return t, res


def main(n: int = 10_000, seed: int = 3, n_slow: int = 1000) -> dict:
    a = 1 / np.sqrt(3)
    A = np.array([[-a, a, a, -a], [-a, -a, a, a], [a, a, a, a]])
    spec = WheelArraySpec(axes_B=A, spin_inertia_kg_m2=0.01, max_torque_Nm=0.1,
                          max_momentum_Nms=2.0)
    assert np.allclose(spec.axes_B, A)
    alloc = WheelAllocator(spec)
    M = -A
    rng = np.random.default_rng(seed)
    Ts = rng.uniform(-0.25, 0.25, (n, 3))

    t_qp, res = _run(alloc, Ts)
    P = spec.pinv()
    t_pi, u_pi = [], []
    for T in Ts:
        t0 = time.perf_counter()
        u = np.clip(-P @ T, -0.1, 0.1)
        t_pi.append(time.perf_counter() - t0)
        u_pi.append(u)
    u_pi = np.array(u_pi)
    U = np.array([r.u for r in res])
    feas = np.array([r.feasible for r in res])
    statuses = {}
    for r in res:
        key = r.detail.split(", scaled by")[0]
        statuses[key] = statuses.get(key, 0) + 1

    print("B3 four-wheel pyramid allocation")
    print(f"machine: nproc={os.cpu_count()}  {platform.processor() or platform.machine()}  "
          f"python {platform.python_version()}  numpy {np.__version__}  daqp "
          f"{_ver('daqp')}  qpsolvers {_ver('qpsolvers')}  osqp {_ver('osqp')}")
    print("timing: time.perf_counter around each whole allocate() call (input checks, closed "
          "form or QP backend solve, result object), 200 warm-up calls, single process; the "
          "machine is shared, so p99/max are pessimistic")
    print(f"commands: {n} (seed {seed}), feasible {feas.sum()}, infeasible {(~feas).sum()}")
    print(f"paths of the default allocator: {statuses}")
    rows = [("pinv + clip (baseline)", t_pi, u_pi, None)]
    rows.append((f"QPAllocator default (shortcuts, {alloc.qp.backend.name})", t_qp, U, res))
    for name in available_backends():
        slow = WheelAllocator(spec, shortcuts=False, backend=name)
        m = n if name == "daqp" else min(n, n_slow)
        t, rr = _run(slow, Ts[:m], warm=50)
        rows.append((f"QP on every call, {name}", t, np.array([r.u for r in rr]), rr))
    print(f"\n{'method':<44} {'median us':>9} {'p99 us':>8} {'max us':>9} {'n':>6} "
          f"{'max|Au-T| feas':>14} {'max viol':>9} {'infeas max angle':>16} {'max|u-u_def|':>12}")
    for name, t, Uk, rr in rows:
        m = len(t)
        err = np.linalg.norm(Uk @ M.T - Ts[:m], axis=1)
        viol = max(0.0, float(np.max(np.abs(Uk)) - 0.1))
        Ta = Uk @ M.T
        ang = np.degrees(np.arctan2(np.linalg.norm(np.cross(Ta, Ts[:m]), axis=1),
                                    np.sum(Ta * Ts[:m], 1)))
        f = feas[:m]
        if rr is not None:
            same = np.array([r.feasible for r in rr])
            assert np.all(same == f), name
        t = np.asarray(t) * 1e6
        print(f"{name:<44} {np.median(t):9.1f} {np.percentile(t, 99):8.1f} {t.max():9.1f} "
              f"{m:6d} {err[f].max():14.2e} {viol:9.1e} {ang[~f].max():13.2e} deg "
              f"{np.abs(Uk - U[:m]).max():12.1e}")
    med, p99 = np.median(t_qp) * 1e6, np.percentile(t_qp, 99) * 1e6
    print(f"\nB3 target (median <= 25 us, p99 <= 60 us per allocation, default path): median "
          f"{med:.1f} us ({'met' if med <= 25 else 'NOT met'}), p99 {p99:.1f} us "
          f"({'met' if p99 <= 60 else 'NOT met'})")
    t_cpu, _ = _run(alloc, Ts, warm=0, clock=time.process_time)
    cm, cp = np.median(t_cpu) * 1e6, np.percentile(t_cpu, 99) * 1e6
    print(f"   same default path timed with time.process_time (CPU time of this process; "
          f"excludes waiting for a core on this shared machine): median {cm:.1f} us, p99 "
          f"{cp:.1f} us ({'met' if cm <= 25 and cp <= 60 else 'NOT met'})")
    passes = [t_qp] + [_run(alloc, Ts, warm=0)[0] for _ in range(2)]
    best = np.min(np.array(passes), axis=0) * 1e6
    bm, bp = np.median(best), np.percentile(best, 99)
    print(f"   per-command best of 3 wall-clock passes (removes random preemption, keeps every "
          f"slow path): median {bm:.1f} us, p99 {bp:.1f} us "
          f"({'met' if bm <= 25 and bp <= 60 else 'NOT met'})")
    big = alloc.allocate([1e200, 0.0, 0.0])
    print(f"huge command [1e200, 0, 0] N m: {big.status.name}, scale {big.scale:.4g}, achieved "
          f"{big.achieved[0]:.4f} N m along it, angle {big.angle_rad:.1e} rad")
    _others(seed)
    return dict(median_us=float(med), p99_us=float(p99), cpu_median_us=float(cm),
                cpu_p99_us=float(cp), best3_median_us=float(bm), best3_p99_us=float(bp))


def _others(seed: int, n: int = 2000) -> None:
    """Not part of B3: the other allocators on random commands, for scale."""
    from attopt.actuators import CMGArraySpec, MagnetorquerArraySpec, ThrusterArraySpec
    from attopt.mpc.allocation import CMGAllocator, MagneticAllocator, ThrusterAllocator

    rng = np.random.default_rng(seed + 1)
    cmg = CMGAllocator(CMGArraySpec.pyramid4(rotor_momentum_Nms=2.0, max_gimbal_rate_rad_s=0.5))
    wheels = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.01, max_torque_Nm=0.01,
                                     max_momentum_Nms=1.0)
    mag = MagneticAllocator(MagnetorquerArraySpec(5.0), wheels)
    thr = ThrusterAllocator(ThrusterArraySpec.couples12(0.5, 1.0, isp_s=70.0))
    cases = [
        ("CMG pyramid, new B(delta) each call", lambda: cmg.allocate(
            rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 4))),
        ("3 MTQ + 4 wheels, new B_B each call", lambda: mag.allocate(
            rng.uniform(-0.01, 0.01, 3), rng.normal(size=3) * 3e-5)),
        ("12 thrusters, min propellant", lambda: thr.allocate(rng.uniform(-0.6, 0.6, 3))),
    ]
    print("other allocators (not B3), random commands:")
    for name, f in cases:
        for _ in range(100):
            f()
        t = [f().solve_time_s for _ in range(n)]
        print(f"   {name:38s} us/alloc: {_stats_us(t)}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--n-slow", type=int, default=1000)
    args = ap.parse_args()
    main(args.n, args.seed, args.n_slow)

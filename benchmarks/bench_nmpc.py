"""Benchmark B2 (docs/benchmarks.md, RW4-NMPC): closed-loop NMPC with four reaction wheels.

Every solver option of ``attopt.mpc.nmpc`` (RTI on each QP backend, Gauss-Newton SQP, sqpmethod
with the exact and with the Gauss-Newton Hessian, IPOPT) and do-mpc on the identical problem, in the same run: same model
(the B2 plant's RK4 step, one step per 0.5 s interval, built from the same ``Plant``), horizon,
weights, bounds and closed loop (plant: the same model integrated by RK4 with 10 substeps per
interval, zero-order hold, 120 steps from rest at identity to 60 deg about [1, 1, 1]/sqrt(3)).
The default QP backend (``auto``: the generated C engine where a C compiler is found, else DAQP)
is run beside each explicit one, and the full generated-C controller step; any engine registered
by another package with :func:`attopt.mpc.nmpc.register_backend` is run too.

Figures per option: per-step wall time of ``step`` (median / p99 / max / min, us; on a shared
machine the minimum is the closest to an idle machine's typical step) and process CPU time
(median / p99 / min: not counting the time the process waits for a core), RTI
feedback (latency) and preparation medians, iterations per step, final attitude error (deg),
time after which the error stays below 0.1 deg (s, on the plant's 0.05 s grid), sum |u|^2 dt
(N^2 m^2 s), max |h_w| (N m s), fallbacks; speed-up against do-mpc.

Run: ``python benchmarks/bench_nmpc.py [--repeat 3] [--skip-dompc] [--quick]``.
"""
from __future__ import annotations

import argparse
import os
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # small matrices: no BLAS threads

import numpy as np  # noqa: E402

from attopt.dynamics.integrators import rk4_step_function  # noqa: E402
from attopt.dynamics.quaternion import quat_angle, quat_error  # noqa: E402
from attopt.mpc.nmpc import AttitudeReference, NMPC, NMPCSolver, QPBackend  # noqa: E402
from attopt.mpc.nmpc.b2 import (B2_PLANT_SUBSTEPS, B2_STEPS, b2_plant, b2_spec,  # noqa: E402
                                b2_target)
from attopt.mpc.nmpc.qp import BACKENDS  # noqa: E402

DT = 0.5


class _Attopt:
    def __init__(self, solver, backend=None, qp=QPBackend.AUTO):
        self.plant = b2_plant()
        self.ctl = NMPC(self.plant, b2_spec(solver=solver, qp_backend=qp),
                        AttitudeReference(b2_target()), backend=backend)
        used = self.ctl.qp_backend
        self.engine = getattr(used, "value", used)  # what AUTO resolved to (None: no QP)

    def reset(self):
        self.ctl.reset()

    def step(self, t, x):
        r = self.ctl.step(t, x)
        return r.u, r.iterations, r.time_feedback_s, r.time_preparation_s

    @property
    def fallbacks(self):
        return self.ctl.n_fallbacks

    @property
    def solver_calls(self):
        """(QPs, QPs that reached the QP solver) of the last run, where the engine counts."""
        e = self.ctl.backend
        return (e.n_qps, e.n_solver_calls) if hasattr(e, "n_solver_calls") else None


class _FullC:
    """The generated C controller step (``attopt.codegen.nmpc_backend.CController``)."""

    def __init__(self):
        from attopt.codegen.nmpc_backend import CController
        self.plant = b2_plant()
        self._c = CController(NMPC(self.plant, b2_spec(), AttitudeReference(b2_target())))
        self.fallbacks = 0

    def reset(self):
        self._c.reset()

    def step(self, t, x):
        u, info = self._c.step(t, x)
        if str(info.get("fallback", "none")).lower() not in ("none", "0"):
            self.fallbacks += 1
        return u, 1, np.nan, np.nan


class _DoMPC:
    """do-mpc on the same discrete model (the B2 plant's RK4 step), cost, bounds and horizon."""

    def __init__(self):
        import casadi as ca
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc
        self.plant = plant = b2_plant()
        F = rk4_step_function(plant.ode, 1)
        model = do_mpc.model.Model("discrete", "SX")
        x = model.set_variable("_x", "x", shape=(plant.n_x, 1))
        u = model.set_variable("_u", "u", shape=(plant.n_u, 1))
        model.set_rhs("x", F(x, u, 0.0, DT))
        model.setup()
        q_ref = ca.DM(b2_target())
        from attopt.dynamics.symbolic import quat_error_expr
        qe = quat_error_expr(q_ref, x[0:4])
        stage = 100 * ca.sumsqr(qe[0:3]) + 10 * ca.sumsqr(x[4:7]) + ca.sumsqr(u)
        term = 1000 * ca.sumsqr(qe[0:3]) + 100 * ca.sumsqr(x[4:7])
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = 20
        mpc.settings.t_step = DT
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": False,
                                    "ipopt.sb": "yes", "ipopt.tol": 1e-8}
        try:
            mpc.settings.supress_ipopt_output()
        except AttributeError:
            pass
        mpc.set_objective(mterm=term, lterm=stage)
        lo, up = plant.x_layout.lower.copy(), plant.x_layout.upper.copy()
        lo[:7], up[:7] = -np.inf, np.inf
        mpc.bounds["lower", "_x", "x"] = lo
        mpc.bounds["upper", "_x", "x"] = up
        mpc.bounds["lower", "_u", "u"] = plant.u_layout.lower
        mpc.bounds["upper", "_u", "u"] = plant.u_layout.upper
        mpc.setup()
        self.mpc = mpc
        self.fallbacks = 0

    def reset(self):
        x0 = np.r_[0, 0, 0, 1.0, np.zeros(7)]
        self.mpc.x0 = x0
        self.mpc.set_initial_guess()

    def step(self, t, x):
        u = np.asarray(self.mpc.make_step(np.asarray(x).reshape(-1, 1))).ravel()
        st = self.mpc.solver_stats
        if not st.get("success", True):
            self.fallbacks += 1
        return u, int(st.get("iter_count", 0)), np.nan, np.nan


def closed_loop(ctl, repeat=1):
    """The B2 closed loop; timing samples of all repeats, figures of the last run."""
    plant = ctl.plant
    fine = rk4_step_function(plant.ode, 1)
    h = DT / B2_PLANT_SUBSTEPS
    q_ref = b2_target()
    wall, cpu, fb, prep, its = [], [], [], [], []
    for _ in range(repeat):
        ctl.reset()
        x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
        errs, energy, hmax = [], 0.0, 0.0
        for k in range(B2_STEPS):
            t = k * DT
            c0, w0 = time.process_time_ns(), time.perf_counter_ns()
            u, it, tf, tp = ctl.step(t, x)
            w1, c1 = time.perf_counter_ns(), time.process_time_ns()
            wall.append(1e-9 * (w1 - w0))
            cpu.append(1e-9 * (c1 - c0))
            fb.append(tf)
            prep.append(tp)
            its.append(it)
            energy += float(u @ u) * DT
            for m in range(B2_PLANT_SUBSTEPS):  # RK4, 10 substeps per interval, ZOH
                x = np.asarray(fine(x, u, t + m * h, h)).ravel()
                errs.append(np.degrees(quat_angle(quat_error(q_ref, x[plant.x_layout["q_BN"]]))))
                hmax = max(hmax, float(np.max(np.abs(x[plant.x_layout["h_w"]]))))
    errs = np.array(errs)
    tgrid = h * np.arange(1, errs.size + 1)
    above = np.flatnonzero(errs >= 0.1)
    settle = 0.0 if above.size == 0 else (tgrid[above[-1] + 1] if above[-1] + 1 < tgrid.size
                                          else np.inf)
    us = 1e6 * np.array(wall)
    return {
        "median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
        "max_us": float(np.max(us)), "min_us": float(np.min(us)), "cpu_median_us": float(1e6 * np.median(cpu)),
        "cpu_p99_us": float(1e6 * np.percentile(cpu, 99)), "cpu_min_us": float(1e6 * np.min(cpu)),
        "feedback_median_us": float(1e6 * np.nanmedian(fb)) if np.any(np.isfinite(fb)) else np.nan,
        "prep_median_us": float(1e6 * np.nanmedian(prep)) if np.any(np.isfinite(prep)) else np.nan,
        "iters_mean": float(np.mean(its)), "iters_max": int(np.max(its)),
        "final_err_deg": float(errs[-1]), "settle_s": float(settle), "energy": energy,
        "hmax": hmax, "fallbacks": int(ctl.fallbacks),
        "solver_calls": getattr(ctl, "solver_calls", None),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="closed loops per fast option")
    ap.add_argument("--skip-dompc", action="store_true")
    ap.add_argument("--quick", action="store_true", help="RTI/DAQP, SQP-GN and do-mpc only")
    a = ap.parse_args(argv)
    rti, gn = NMPCSolver.RTI, NMPCSolver.SQP_GAUSS_NEWTON
    options = [("RTI / default", lambda: _Attopt(rti), a.repeat),
               ("RTI / DAQP", lambda: _Attopt(rti, qp=QPBackend.DAQP), a.repeat),
               ("RTI / qpsolvers-DAQP", lambda: _Attopt(rti, qp=QPBackend.QPSOLVERS), a.repeat),
               ("RTI / HPIPM", lambda: _Attopt(rti, qp=QPBackend.HPIPM), 1),
               ("RTI / OSQP", lambda: _Attopt(rti, qp=QPBackend.OSQP), 1),
               ("SQP Gauss-Newton / default", lambda: _Attopt(gn), a.repeat),
               ("SQP Gauss-Newton / DAQP", lambda: _Attopt(gn, qp=QPBackend.DAQP), a.repeat),
               ("SQP Gauss-Newton / HPIPM", lambda: _Attopt(gn, qp=QPBackend.HPIPM), 1),
               ("sqpmethod exact Hessian", lambda: _Attopt(NMPCSolver.SQP_EXACT), 1),
               ("sqpmethod Gauss-Newton",
                lambda: _Attopt(NMPCSolver.SQPMETHOD_GAUSS_NEWTON), 1),
               ("IPOPT", lambda: _Attopt(NMPCSolver.IPOPT), 1)]
    try:  # the generated C controller step (codegen issue), controller logic in C too
        import attopt.codegen.nmpc_backend  # noqa: F401
        options.append(("generated C, full step", _FullC, a.repeat))
    except Exception as err:  # noqa: BLE001 - optional part of the benchmark
        print(f"  (generated C not available: {err})")
    builtin = {b.value for b in QPBackend}
    for name in sorted(set(BACKENDS) - builtin):  # engines registered by other packages
        options.append((f"RTI / {name} (registered)",
                        lambda name=name: _Attopt(rti, backend=name), a.repeat))
    if a.quick:
        options = [options[0], options[1], options[5]]
    if not a.skip_dompc:
        options.append(("do-mpc (IPOPT, same model)", _DoMPC, 1))
    rows = []
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    for name, make, rep in options:
        t0 = time.perf_counter()
        ctl = make()
        build = time.perf_counter() - t0
        if name.endswith("/ default"):
            name = f"{name} = {ctl.engine}"
        r = closed_loop(ctl, rep)
        r["name"], r["build_s"], r["runs"] = name, build, rep
        rows.append(r)
        print(f"  done: {name} ({build:.1f} s build, {rep} x {B2_STEPS} steps)", flush=True)
    ref = next((r for r in rows if r["name"].startswith("do-mpc")), None)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average at the start {load0:.2f}")
    print(f"\nB2 RW4-NMPC, {B2_STEPS} steps of {DT} s, N = 20; load average {load:.2f} on "
          f"{os.cpu_count()} cores (shared machine: wall times are pessimistic)")
    hdr = (f"{'option':32s} {'med us':>9s} {'p99 us':>9s} {'max us':>9s} {'min us':>8s} "
           f"{'cpu med':>8s} {'cpu p99':>8s} {'cpu min':>8s} "
           f"{'fb us':>7s} {'prep us':>8s} {'it/step':>7s} {'err deg':>9s} {'settle s':>8s} "
           f"{'sum u2 dt':>10s} {'max|hw|':>8s} {'fb':>3s} {'x do-mpc':>8s}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        sp = ref["median_us"] / r["median_us"] if ref else float("nan")
        print(f"{r['name']:32s} {r['median_us']:9.0f} {r['p99_us']:9.0f} {r['max_us']:9.0f} "
              f"{r['min_us']:8.0f} {r['cpu_median_us']:8.0f} {r['cpu_p99_us']:8.0f} "
              f"{r['cpu_min_us']:8.0f} {r['feedback_median_us']:7.0f} "
              f"{r['prep_median_us']:8.0f} {r['iters_mean']:7.2f} {r['final_err_deg']:9.2e} "
              f"{r['settle_s']:8.2f} {r['energy']:10.6f} {r['hmax']:8.4f} {r['fallbacks']:3d} "
              f"{sp:8.1f}")
    for r in rows:
        if r.get("solver_calls"):
            n, k = r["solver_calls"]
            print(f"{r['name']}: {n - k} of {n} QPs of the last loop settled by the working-set "
                  f"guess, {k} solved by the QP solver")
    conv = next(r for r in rows if r["name"].startswith("SQP Gauss-Newton / default"))
    rti = rows[0]
    print(f"\nRTI vs converged: settle {rti['settle_s']:.2f} s vs {conv['settle_s']:.2f} s "
          f"(|diff| {abs(rti['settle_s'] - conv['settle_s']):.2f} s, target <= 0.1 s); "
          f"sum|u|^2 dt rel. diff {abs(rti['energy'] / conv['energy'] - 1):.2e} (target <= 1e-3)")
    print(f"Default QP backend (qp_backend: auto): {rows[0]['name'].split('= ')[-1]} "
          "(C where a compiler is found, else DAQP)")
    print("Targets: RTI median <= 400 us and p99 <= 1 ms; converged SQP median <= 1.5 ms; "
          ">= 20x faster than do-mpc (reference: converged settle ~20.15 s, sum|u|^2 dt ~0.578)")
    return rows


if __name__ == "__main__":
    main()

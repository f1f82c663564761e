"""B2 with the generated C code (issue 9): the C RTI step timed in C, the same step through the
Python NMPC (``backend="c"``), the Python NMPC (DAQP) and do-mpc in the same run; the wheel
allocator and the MEKF in C; Cortex-M7 instruction counts per step on QEMU's mps2-an500.

Run:  python benchmarks/bench_codegen.py [--repeat 3] [--skip-dompc] [--no-m7]

Timing: the C step in C with clock_gettime around each ``nmpc_step`` (wall, CLOCK_MONOTONIC)
and the thread's CPU time (CLOCK_THREAD_CPUTIME_ID, which leaves out the time a shared machine
gives other processes), for the flight build (-O2) and a host-tuned build (-O3 -march=native;
same results: -std=c99 keeps FMA contraction off); Python options with time.perf_counter
around ``step`` (benchmarks/bench_nmpc.py's closed loop: RK4 plant, 10 substeps, ZOH).
Figures: median / p99 / max us per step, QP iterations, settle time (error < 0.1 deg for good),
sum |u|^2 dt, against the converged Gauss-Newton SQP (targets: settle +-0.1 s, energy 0.1 %).
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import attopt.codegen.nmpc_backend  # noqa: F401  (registers backend "c")
from attopt.actuators import WheelArraySpec
from attopt.codegen.build import CSRC
from attopt.codegen.emit import (arm_tools, build_cortex_m7, build_host, build_m7_machine, emit,
                                 run_qemu_system)
from attopt.estimation.mekf import MEKFConfig
from attopt.mpc.allocation import WheelAllocator
from attopt.mpc.nmpc import NMPC, AttitudeReference, NMPCSolver, QPBackend
from attopt.mpc.nmpc.b2 import B2_STEPS, b2_plant, b2_spec, b2_target

HERE = Path(__file__).resolve().parent


def _bench_nmpc():
    """benchmarks/bench_nmpc.py as a module (its closed loop and do-mpc set-up)."""
    spec = importlib.util.spec_from_file_location("bench_nmpc", HERE / "bench_nmpc.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _stats(us):
    us = np.asarray(us, float)
    return float(np.median(us)), float(np.percentile(us, 99)), float(np.max(us))


def c_timings(pkg, optimize, extra=()):
    """Per-step wall and CPU us of the C step, allocator and MEKF us, from bench_host.c."""
    shutil.copyfile(CSRC / "bench_host.c", pkg.out_dir / "bench_host.c")
    exe = build_host(pkg, extra_sources=["bench_host.c"], output="bench_" +
                     optimize.strip("-").replace(" ", "_").replace("=", ""),
                     optimize=optimize, extra_flags=extra)
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=900).stdout
    steps = np.array([[float(v) for v in ln.split()[1:]] for ln in out.splitlines()
                      if ln.startswith("step ")])
    alloc = np.array([float(ln.split()[1]) for ln in out.splitlines() if ln.startswith("alloc ")])
    prop = np.array([float(ln.split()[1]) for ln in out.splitlines()
                     if ln.startswith("mekf_propagate ")])
    upd = np.array([float(ln.split()[1]) for ln in out.splitlines()
                    if ln.startswith("mekf_update ")])
    return {"wall": steps[:, 1] / 1e3, "cpu": steps[:, 4] / 1e3, "qp_it": steps[:, 3],
            "status": steps[:, 2], "alloc": alloc / 1e3, "prop": prop / 1e3, "upd": upd / 1e3}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="closed loops per timed option")
    ap.add_argument("--skip-dompc", action="store_true")
    ap.add_argument("--no-m7", action="store_true",
                    help="skip the Cortex-M7 instruction counts (qemu-system-arm mps2-an500)")
    a = ap.parse_args(argv)
    bn = _bench_nmpc()
    load = os.getloadavg()[0]
    print("B2 with the generated C code (bench_codegen)")
    print(f"machine: nproc={len(os.sched_getaffinity(0))} ({platform.machine()}), load average "
          f"{load:.2f} (shared by other jobs: wall times are pessimistic), "
          f"{subprocess.run(['cc', '--version'], capture_output=True, text=True).stdout.splitlines()[0]}")

    plant = b2_plant()
    ctl = NMPC(plant, b2_spec(), AttitudeReference(b2_target()))
    spec = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.01, max_torque_Nm=0.1,
                                   max_momentum_Nms=2.0)
    with tempfile.TemporaryDirectory(prefix="attopt_bench_codegen_") as tmp:
        t0 = time.perf_counter()
        pkg = emit(Path(tmp) / "flight", nmpc=ctl, allocator=WheelAllocator(spec, dt_s=0.5),
                   mekf=MEKFConfig(1e-5, 1e-8))
        print(f"generated {len(pkg.sources)} C files in {time.perf_counter() - t0:.1f} s")
        builds = [("C step in C, flight build -O2", "-O2", ()),
                  ("C step in C, -O3 -march=native", "-O3", ("-march=native",))]
        ctime = {}
        for name, opt, extra in builds:
            ctime[name] = c_timings(pkg, opt, extra)
        icount = None
        if not a.no_m7 and arm_tools()["arm-none-eabi-gcc"] and shutil.which("qemu-system-arm"):
            out = run_qemu_system(build_m7_machine(pkg))
            icount = {
                "nmpc": np.array([int(ln.split()[1]) for ln in out.splitlines()
                                  if ln.startswith("nmpc_count")]),
                "alloc": [int(v) for ln in out.splitlines() if ln.startswith("alloc_count")
                          for v in ln.split()[1:]]}
            m7 = build_cortex_m7(pkg)

    rows = []
    for name, make, rep in [
            ("Python NMPC, backend='c'", lambda: bn._Attopt(NMPCSolver.RTI, backend="c"),
             a.repeat),
            ("Python NMPC, RTI / DAQP", lambda: bn._Attopt(NMPCSolver.RTI, qp=QPBackend.DAQP),
             a.repeat),
            ("Python NMPC, SQP-GN (converged)",
             lambda: bn._Attopt(NMPCSolver.SQP_GAUSS_NEWTON), 1)] + (
            [] if a.skip_dompc else [("do-mpc (IPOPT, same model)", bn._DoMPC, 1)]):
        t0 = time.perf_counter()
        c = make()
        r = bn.closed_loop(c, rep)
        r["name"], r["build_s"] = name, time.perf_counter() - t0
        rows.append(r)
        print(f"  done: {name} ({rep} x {B2_STEPS} steps, {r['build_s']:.1f} s)", flush=True)

    conv = next(r for r in rows if "converged" in r["name"])
    print(f"\nB2 RW4-NMPC, {B2_STEPS} steps of 0.5 s, N = 20 (RTI: one QP per step); us per step")
    hdr = (f"{'option':36s} {'median':>8s} {'p99':>8s} {'max':>8s}   {'cpu med':>7s} "
           f"{'cpu p99':>7s} {'cpu max':>8s}  {'QP it max':>9s}")
    print(hdr)
    print("-" * len(hdr))
    for name, t in ctime.items():
        w, c = _stats(t["wall"]), _stats(t["cpu"])
        print(f"{name:36s} {w[0]:8.1f} {w[1]:8.1f} {w[2]:8.1f}   {c[0]:7.1f} {c[1]:7.1f} "
              f"{c[2]:8.1f}  {int(t['qp_it'].max()):9d}")
    for r in rows:
        print(f"{r['name']:36s} {r['median_us']:8.1f} {r['p99_us']:8.1f} {r['max_us']:8.1f}   "
              f"{r['cpu_median_us']:7.1f} {'':7s} {'':8s}  {r['iters_max']:9d}")
    print(f"\n{'closed loop':36s} {'settle s':>8s} {'sum u2 dt':>10s} {'final deg':>10s} "
          f"{'max|hw|':>8s} {'fallbacks':>9s}")
    for r in rows:
        print(f"{r['name']:36s} {r['settle_s']:8.2f} {r['energy']:10.6f} "
              f"{r['final_err_deg']:10.2e} {r['hmax']:8.4f} {r['fallbacks']:9d}")
    cb = rows[0]
    print(f"C backend vs converged SQP: settle {cb['settle_s'] - conv['settle_s']:+.2f} s "
          f"(target +-0.1 s), sum|u|^2 dt {cb['energy'] / conv['energy'] - 1:+.2e} "
          f"(target 1e-3)")
    ref = next((r for r in rows if r["name"].startswith("do-mpc")), None)
    flight = ctime[builds[0][0]]
    if ref:
        print(f"speed-up over do-mpc (medians): C step in C {ref['median_us'] / _stats(flight['wall'])[0]:.0f}x, "
              f"through Python {ref['median_us'] / cb['median_us']:.0f}x")
    al, pr, up = (_stats(flight[k]) for k in ("alloc", "prop", "upd"))
    print(f"\nallocator in C (B3-like commands, 10,000 calls): median {al[0]:.2f} us, p99 "
          f"{al[1]:.2f} us, max {al[2]:.1f} us (target <= 5 us)")
    print(f"MEKF in C: propagate median {pr[0]:.2f} us (p99 {pr[1]:.2f}), quaternion update "
          f"median {up[0]:.2f} us (p99 {up[1]:.2f})")
    if icount:
        c = icount["nmpc"]
        print(f"\nCortex-M7 (qemu-system-arm -M mps2-an500 -icount shift=0, -O2 flight build): "
              f"instructions per NMPC step over the B2 loop: median {np.median(c):,.0f}, p99 "
              f"{np.percentile(c, 99):,.0f}, max {c.max():,.0f} (cold first step); at 400 MHz "
              f"and 1 instruction per cycle: median {np.median(c) / 400:.0f} us")
        print(f"  allocator: mean {icount['alloc'][0]:,} and max {icount['alloc'][1]:,} "
              f"instructions per call over the driver's 2000 calls")
        print(f"  {m7.summary()}")
    print("\nTargets: C RTI step median <= 150 us, p99 <= 400 us; from Python <= 200 us median; "
          "allocator <= 5 us")
    return {"c": ctime, "rows": rows, "icount": icount}


if __name__ == "__main__":
    main()

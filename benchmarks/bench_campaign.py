"""Campaign throughput: runs per minute on 1 and 2 local workers and on a 2-worker Dask
LocalCluster, and the per-run overhead of the campaign machinery against calling the run
directly in a loop (issue 10; targets: 2 workers >= 1.8x one worker, overhead <= 5 % of a run).

The campaign: problems/campaign_rw_slew_pd.yaml as shipped (closed-loop 60 deg PD slew with a
4-wheel pyramid at 10 Hz over the nominal's 300 s, dispersed inertia, attitude, wheel torque and
wheel failures; about 0.1 s per run), its 200 runs by default; --duration-s changes the simulated
time, --runs the number of runs. ``--kind slew`` uses a single-axis minimum-time slew solved by
IPOPT per run instead.

* direct loop: the drawn documents are prepared first, then the timed loop only validates and
  flies them (``attopt.campaign.runners.evaluate``), with BLAS at one thread as the campaign
  runs them: the cost of the runs themselves;
* ``execute(workers=1)``: the same runs through the campaign machinery (drawing, validation,
  one atomic JSON + NPZ per run, the table and statistics at the end), in-process;
  overhead per run = (campaign - direct) / runs, and, measured inside the same execution,
  (elapsed - sum of the runs' own wall times) / runs;
* ``execute(workers=2)``: two local worker processes (forked from this single-threaded
  process on Linux, else a forkserver with attopt preloaded; the start method is printed);
* ``execute(scheduler=LocalCluster(2 processes, 1 thread each))``: dask.distributed; the
  cluster start-up is timed apart.

Each figure is the median over --repeats repetitions (wall clock, time.perf_counter); the
speed-up needs as many free cores as workers: on a shared machine it is a lower bound.
Run:  python benchmarks/bench_campaign.py [--runs 200] [--repeats 3] [--kind simulate|slew]
      [--duration-s S] [--no-dask]
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import yaml

from attopt.campaign import execute, load_campaign
from attopt.campaign.engine import single_threaded_blas
from attopt.campaign.runners import evaluate, prepare

ROOT = Path(__file__).resolve().parents[1]


def campaign_file(tmp: Path, kind: str, runs: int, duration: float) -> Path:
    if kind == "slew":
        data = {"name": "bench_slew", "nominal": str(ROOT / "problems" /
                                                     "campaign_single_axis_nominal.yaml"),
                "kind": "slew", "seed": 1, "runs": runs,
                "dispersions": {"spacecraft.inertia_kg_m2": {
                    "type": "inertia", "moments_half_width_fraction": [0, 0, 0.2]},
                    "actuators[0].max_torque_Nm[2]": {"type": "normal",
                                                      "sigma_fraction": 0.05}}}
    else:
        data = yaml.safe_load((ROOT / "problems" / "campaign_rw_slew_pd.yaml").read_text())
        data["nominal"] = str(ROOT / "problems" / "sim_rw_slew_pd.yaml")
        data["runs"] = runs
        if duration is not None:
            data["overrides"].update({"duration_s": duration, "output.settle_s": duration / 2})
    data["output"] = {"plots": False, "history_points": 200}
    p = tmp / "bench.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def interleaved(camp, tmp: Path, n: int):
    """Mean ms per run of the direct call (``evaluate`` of a drawn document) and of the
    campaign machinery's path for the same run (draw, ``run_one``, the store's atomic JSON +
    NPZ write), alternated run by run so that machine drift cancels."""
    from attopt.campaign.engine import run_one
    from attopt.campaign.store import RunStore
    store = RunStore.open(tmp / "interleaved", camp)
    direct, machinery = 0.0, 0.0
    with single_threaded_blas():
        for i in range(n):
            d = camp.draw(i)
            t = time.perf_counter()
            evaluate(camp, d)
            direct += time.perf_counter() - t
            t = time.perf_counter()
            store.write(run_one(camp, i))
            machinery += time.perf_counter() - t
    return 1e3 * direct / n, 1e3 * machinery / n


def _spin():
    s = 0
    for i in range(2_000_000):
        s += i * i % 7
    return s


def core_speeds(repeats: int = 5):
    """Median CPU seconds of a fixed pure-Python loop pinned to each core this process may use
    (the shared VM's cores need not be equally fast: the ideal speed-up of 2 workers is
    1 + fastest / slowest time ratio of the two cores, not 2)."""
    if not hasattr(os, "sched_setaffinity"):
        return {}
    mine = os.sched_getaffinity(0)
    out = {}
    try:
        for c in sorted(mine):
            os.sched_setaffinity(0, {c})
            ts = []
            for _ in range(repeats):
                t = time.process_time()
                _spin()
                ts.append(time.process_time() - t)
            out[c] = statistics.median(ts)
    finally:
        os.sched_setaffinity(0, mine)
    return out


def timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--kind", choices=("simulate", "slew"), default="simulate")
    ap.add_argument("--duration-s", type=float, default=None,
                    help="simulated time per run (default: the nominal scenario's)")
    ap.add_argument("--no-dask", action="store_true")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_campaign_"))
    camp = prepare(load_campaign(campaign_file(tmp, a.kind, a.runs, a.duration_s)))
    n = a.runs
    print(f"attopt campaign benchmark: {a.kind}, {n} runs x {a.repeats} repeats; nproc "
          f"{os.cpu_count()}, load average {os.getloadavg()[0]:.2f}, {platform.processor() or ''}"
          f" python {platform.python_version()}")

    speeds0 = core_speeds()
    evaluate(camp, camp.draw(n))       # warm-up (imports, first-call set-up) outside timing
    from attopt.campaign.engine import _context
    print(f"local worker start method: {_context(camp.kind).get_start_method()}")

    def direct():
        draws = [camp.draw(i) for i in range(n)]
        with single_threaded_blas():    # as the campaign runs them (engine docstring)
            t = time.perf_counter()
            for d in draws:
                evaluate(camp, d)
            return time.perf_counter() - t

    k = [0]

    busy, cpu = {}, {}

    def campaign(name, **kw):
        k[0] += 1
        t = time.perf_counter()
        r = execute(camp, tmp / f"out{k[0]}", progress=False, **kw)
        el = time.perf_counter() - t
        busy.setdefault(name, []).append(float(r.table().wall_s.sum()))
        cpu.setdefault(name, []).append(float(r.table().cpu_s.mean()))
        return el

    res = {"direct loop": [], "1 worker": [], "2 workers": []}
    for _ in range(a.repeats):
        res["direct loop"].append(direct())
        res["1 worker"].append(campaign("1 worker", workers=1))
        res["2 workers"].append(campaign("2 workers", workers=2))
    if not a.no_dask:
        try:
            from distributed import LocalCluster
        except ImportError:
            print("dask.distributed not installed: no cluster figures")
        else:
            t0 = time.perf_counter()
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:
                start = time.perf_counter() - t0
                res["dask LocalCluster 2"] = [
                    campaign("dask LocalCluster 2", scheduler=cluster.scheduler_address)
                    for _ in range(a.repeats)]
            print(f"LocalCluster start-up: {start:.2f} s (not in the figures below)")
    med = {k_: statistics.median(v) for k_, v in res.items()}
    print(f"{'':22s} {'median s':>9s} {'runs/min':>9s} {'s/run':>8s} {'busy':>5s} "
          f"{'cpu/run':>8s}   (all repeats, s)")
    occ = {}
    for name, t in med.items():
        occ[name] = statistics.median(b / e for b, e in zip(busy[name], res[name])) \
            if name in busy else 1.0
        c = f"{statistics.median(cpu[name]):8.3f}" if name in cpu else f"{'':8s}"
        print(f"{name:22s} {t:9.2f} {60 * n / t:9.1f} {t / n:8.3f} {occ[name]:5.2f} {c}   "
              + " ".join(f"{x:.2f}" for x in res[name]))
    print("busy = sum of the runs' own wall times / elapsed: runs in flight on average "
          "(2.00 = both workers always busy; the machinery adds no serial wait)")
    over = (med["1 worker"] - med["direct loop"]) / n
    per_run = med["direct loop"] / n
    print(f"campaign overhead per run vs the direct loop (whole loops one after the other, "
          f"drift included): {1e3 * over:.1f} ms = {100 * over / per_run:.1f} % of a run "
          f"({1e3 * per_run:.0f} ms)")
    d_ms, m_ms = interleaved(camp, tmp, n)
    print(f"campaign overhead per run, interleaved run by run (direct evaluate vs the "
          f"machinery's draw + run_one + atomic write of the same run): {m_ms - d_ms:.2f} ms = "
          f"{100 * (m_ms - d_ms) / d_ms:.1f} % of a run ({d_ms:.0f} ms)   [target <= 5 %]")
    inner = statistics.median((e - b) / n for b, e in zip(busy["1 worker"], res["1 worker"]))
    print(f"campaign time outside the runs (1 worker: elapsed - sum of run times, per run): "
          f"{1e3 * inner:.1f} ms = {100 * inner / per_run:.1f} % of a run (measured in the same "
          "execution, immune to load drift)")
    speeds = {c: statistics.median([speeds0[c], v]) for c, v in core_speeds().items()} \
        if speeds0 else {}
    if len(speeds) >= 2:
        fast = min(speeds.values())
        ideal = sum(fast / v for v in sorted(speeds.values())[:2])
        print("core speed (pure-Python loop, CPU s, before and after the campaigns): "
              + ", ".join(f"core {c} {v:.3f}" for c, v in speeds.items())
              + f" -> ideal 2-worker speed-up on this machine now {ideal:.2f}x")
    paired = statistics.median(o / t for o, t in zip(res["1 worker"], res["2 workers"]))
    print(f"speed-up 2 workers / 1 worker: {med['1 worker'] / med['2 workers']:.2f}x of the "
          f"medians, {paired:.2f}x median of the back-to-back pairs   "
          "[target >= 1.8x, needs 2 free cores]")
    c1, c2 = statistics.median(cpu["1 worker"]), statistics.median(cpu["2 workers"])
    print(f"projected on 2 free cores (busy x CPU-per-run ratio, load independent): "
          f"{occ['2 workers'] * c1 / c2:.2f}x local, "
          + (f"{occ['dask LocalCluster 2'] * c1 / statistics.median(cpu['dask LocalCluster 2']):.2f}"
             "x dask" if "dask LocalCluster 2" in cpu else "no dask"))
    if "dask LocalCluster 2" in med:
        print(f"speed-up dask LocalCluster(2) / 1 worker: "
              f"{med['1 worker'] / med['dask LocalCluster 2']:.2f}x")


if __name__ == "__main__":
    main()

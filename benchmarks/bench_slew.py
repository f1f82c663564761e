"""Benchmark B1 (docs/benchmarks.md) and every other shipped slew problem.

For each problem: ``attopt.mpc.slew.solve`` is run ``--repeat`` times from scratch (NLP build,
multi-start, refinement and verification all included; nothing is cached between runs except
CasADi's own process-wide state), timed with ``time.perf_counter`` (wall clock) and
``time.process_time`` (CPU time of this process, which the load of other processes on a shared
machine inflates much less than the wall clock). Printed: median, min and max wall-clock
times, the median CPU time, the final time (7 significant digits), the objective and its
estimated discretisation error (relative), the IPOPT iterations summed over all stages, the
integration defect of the re-integrated solution and the refinement used. Targets (issue 11):
every shipped slew <= 2 s median, B1a and B1b <= 1 s.

The default problem list is every ``problems/*.yaml`` that loads as a slew problem (the
estimation and closed-loop scenario files are skipped).

Run:  python benchmarks/bench_slew.py [--repeat 5] [problems/*.yaml]
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

from attopt.mpc.slew import solve
from attopt.problem.loader import load_problem

ROOT = Path(__file__).resolve().parents[1]

FIRST = ["b1a_symmetric_180", "b1b_asymmetric_150"]


def shipped_slew_problems():
    """``(path, problem)`` of every shipped file that is a slew problem, B1a and B1b first."""
    paths = sorted((ROOT / "problems").glob("*.yaml"),
                   key=lambda f: (FIRST.index(f.stem) if f.stem in FIRST else len(FIRST), f.stem))
    from attopt.cli.check import detect_kind
    from attopt.problem.yaml_io import read_yaml
    # files of the slew-problem kind; one that no longer loads raises (never silently skipped)
    return [(f, load_problem(f)) for f in paths if detect_kind(read_yaml(f), str(f)).name ==
            "problem"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    cases = ([(Path(f), load_problem(f)) for f in args.files] if args.files
             else shipped_slew_problems())
    print(f"machine: nproc={os.cpu_count()}, {platform.processor() or platform.machine()}, "
          f"python {platform.python_version()}, load average "
          f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(f"timing: time.perf_counter (wall) and time.process_time (cpu) around solve(problem), "
          f"{args.repeat} runs")
    print(f"{'problem':24s} {'N':>4s} {'t_f (s)':>12s} {'wall med':>8s} {'min':>6s} "
          f"{'max':>6s} {'cpu med':>7s} {'iter':>5s} {'defect':>8s} {'disc.err':>8s} "
          f"{'refinement':>27s}  objective")
    for f, p in cases:
        times, cpus, sol = [], [], None
        for _ in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            sol = solve(p)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        ref = sol.stats["refinement"]["method"]
        disc = sol.stats.get("discretisation", {}).get("relative_error_estimate")
        print(f"{p.name:24s} {p.solver.intervals:4d} {sol.final_time_s:12.7g} "
              f"{statistics.median(times):8.3f} {min(times):6.2f} {max(times):6.2f} "
              f"{statistics.median(cpus):7.3f} {sol.stats['iterations']:5d} "
              f"{sol.verification.integration_defect:8.1e} "
              f"{'-' if disc is None else f'{disc:.1e}':>8s} {ref:>27s}  "
              f"{sol.objective:.7g} {sol.summary().get('objective_unit', '')}", flush=True)
    print(f"load average at the end {', '.join(f'{x:.1f}' for x in os.getloadavg())} (wall "
          "times on a shared machine are inflated by the load; cpu med is the better proxy)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``attopt campaign FILE --runs N [--out DIR] [--workers K] [--scheduler ADDRESS]``: a Monte Carlo
campaign (schema: ``docs/campaign-schema.md``); ``--run I`` re-creates run I alone.

Exit codes: 0 campaign complete and every requirement of the file met; 1 a requirement not met
(the summary says which, with its confidence bound), or a worker process died (the finished runs
are kept: run the command again to resume); 2 invalid input (campaign file, nominal file,
options, output folder). With ``--run I``: 0 the run succeeded, 1 it failed (its error is in
``result.json``).
"""
from __future__ import annotations

import sys

from attopt.campaign import execute, load_campaign, reproduce
from attopt.campaign.engine import WorkerLost
from attopt.cli.common import add_result_options
from attopt.errors import SpecError
from attopt.io import default_output_dir

_HELP_SCHEDULER = ("address of a Dask scheduler (tcp://host:8786); start one with `dask "
                   "scheduler` and workers with `dask worker tcp://host:8786 --nworkers auto "
                   "--nthreads 1` (needs attopt[cluster] on every machine)")


def _positive_int(name):
    def conv(text):
        try:
            v = int(text)
        except ValueError:
            raise SpecError(f"must be a whole number, got {text!r}", field=name) from None
        if v < (0 if name == "--run" else 1):
            raise SpecError(f"must be >= {0 if name == '--run' else 1}, got {v}", field=name)
        return v
    return conv


def register(sub):
    p = sub.add_parser("campaign", help="Monte Carlo campaign of dispersed slews, estimation or "
                                        "closed-loop scenarios (local cores or a Dask cluster)")
    p.add_argument("file", help="campaign YAML file (see problems/campaign_*.yaml)")
    p.add_argument("--out", help="results folder, resumed if it holds the same campaign "
                                 "(default: results/<sanitised campaign name>; with --run I: "
                                 "results/<name>_run<I>)")
    p.add_argument("--runs", help="number of runs (default: 'runs' of the file)")
    p.add_argument("--workers", help="local worker processes (default: the cores available)")
    p.add_argument("--scheduler", help=_HELP_SCHEDULER)
    p.add_argument("--run", help="re-create run I alone (its drawn input.yaml, result.json, "
                                 "history.npz) into --out")
    p.add_argument("--retry-failed", action="store_true",
                   help="run the failed runs found in --out again (default: keep them)")
    p.add_argument("--force", action="store_true",
                   help="discard a results folder holding another campaign (with --run: "
                        "replace a non-empty folder atomically)")
    add_result_options(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _print_single(args, rec):
    print(f"{args.file}: run {rec.index} (seed {rec.seed}, spawn_key {list(rec.spawn_key)}) "
          f"-> {args.out}")
    if not rec.ok:
        print(f"  failed: {rec.detail}")
        return
    for k, v in rec.figures.items():
        print(f"  {k} = {v:.10g}")


def run(args) -> int:
    runs = _positive_int("--runs")(args.runs) if args.runs is not None else None
    workers = _positive_int("--workers")(args.workers) if args.workers is not None else None
    if args.run is not None:
        if args.runs is not None or args.scheduler is not None or args.workers is not None:
            raise SpecError("--run re-creates one run in this process; it takes no --runs, "
                            "--workers or --scheduler", field="--run")
        index = _positive_int("--run")(args.run)
        campaign = load_campaign(args.file)
        if args.out is None:
            args.out = str(default_output_dir(f"{campaign.name}_run{index}"))
        rec = reproduce(campaign, index, args.out, force=args.force)
        if not getattr(args, "quiet", False) or not rec.ok:
            _print_single(args, rec)
        return 0 if rec.ok else 1
    campaign = load_campaign(args.file)
    if args.out is None:
        args.out = str(default_output_dir(campaign.name))
    quiet = bool(getattr(args, "quiet", False))
    try:
        result = execute(campaign, args.out, runs=runs, workers=workers,
                         scheduler=args.scheduler, progress=not (args.no_progress or quiet),
                         force=args.force, retry_failed=args.retry_failed)
    except WorkerLost as err:
        print(f"attopt campaign: {err}", file=sys.stderr)
        return 1
    s = result.save(args.out, plots=False if args.no_plots else None)
    if quiet:                                   # errors only: the requirements not met
        for q in s["requirements"]:
            if not q["passed"]:
                print(f"attopt campaign: requirement '{q['name']}' not met: {q['detail']}",
                      file=sys.stderr)
        return 0 if s["all_requirements_passed"] else 1
    print(f"{args.file}: '{s['campaign']}' ({s['kind']}), {s['runs']} runs, {s['failed']} "
          f"failed -> {args.out}")
    for name, st in s["figures"].items():
        if st.get("n"):
            pc = st["percentiles"]
            print(f"  {name}: mean {st['mean']:.6g}, std {st['std']:.3g}, p50 {pc['50']:.6g}, "
                  f"p99.73 {pc['99.73']:.6g} [{st['unit']}]")
    for r in s["failures"][:5]:
        print(f"  run {r['run']} failed: {r['detail'][:160]}", file=sys.stderr)
    for q in s["requirements"]:
        print(f"  requirement '{q['name']}': {'PASS' if q['passed'] else 'FAIL'} - {q['detail']}")
    return 0 if s["all_requirements_passed"] else 1

"""``attopt solve FILE [--out DIR] [--force] [--json] [--no-plots] [--animate]``: solve, verify,
and write results.

Writes into DIR (default ``results/<sanitised problem name>``; the rule for an existing folder
is :mod:`attopt.io`'s: refused when not empty unless ``--force``, which replaces it atomically):
``trajectory.csv``/``.npz`` (node times, states), ``inputs.csv``/``.npz`` (inputs held per
interval), ``dense.csv``/``.npz`` (the re-integrated trajectory used for verification), CSV
columns named with frame and unit (``q_BN_w``, ``omega_B_x_rad_s``, ``h_w_1_Nms``),
``summary.json`` and the PNG plots of :mod:`attopt.plots.slew` (``--animate`` adds a movie).

Exit code 0 only when the problem was solved and verified; 1 for a solver or verification
failure: the evidence is still written (``summary.json`` with ``success: false``, the
``failed_stage``, the best candidate's figures, the multi-start table, the binding constraints
and a ``hint``, and the candidate's time histories and plots), and a one-line hint is printed;
2 for invalid input or an unusable ``--out`` (checked before solving; nothing is written).
"""
from __future__ import annotations

import json
import logging
import sys

from attopt.cli.common import add_output_options, add_result_options, output_dir
from attopt.errors import SolverFailed, VerificationFailed
from attopt.io import atomic_output_dir, jsonable, write_json

_log = logging.getLogger("attopt.cli.solve")


def register(sub):
    """Add the ``solve`` sub-command to an ``argparse`` sub-parser collection."""
    p = sub.add_parser("solve", help="solve a slew problem file",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("file", help="problem YAML file (docs/problem-schema.md)")
    add_output_options(p, default_help="results/<sanitised problem name>")
    add_result_options(p, json=True, animate="also write an animation of the manoeuvre (MP4 "
                                             "with ffmpeg, else GIF with pillow)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the command; returns the exit code (see the module docstring)."""
    from attopt.problem.loader import load_problem
    problem = load_problem(args.file)
    out = output_dir(args, problem.name)      # before solving: an unusable --out fails at once
    from attopt.mpc.slew import solve
    _log.info("solving '%s': %s, %s, %d intervals, %d start(s)", problem.name,
              problem.objective.kind.value, problem.solver.method.value,
              problem.solver.intervals, problem.solver.multistart)
    failure = None
    try:
        sol = solve(problem)
    except (SolverFailed, VerificationFailed) as err:
        failure, sol = err, err.solution
    extra = {"failure": str(failure)} if failure is not None else None
    if sol is not None:
        summary = sol.save(out, plots=not args.no_plots, force=args.force,
                           animate=args.animate, extra=extra)
    else:  # nothing finite to show: the summary alone
        summary = {"problem": problem.name, "status": getattr(failure, "status", None),
                   "success": False, "verified": False, "failed_stage": "multistart",
                   "failure": str(failure),
                   "hint": "no candidate had finite values: check the limits and scaling"}
        with atomic_output_dir(out, force=args.force) as tmp:
            write_json(tmp / "summary.json", summary)
    if args.json:
        print(json.dumps(jsonable(summary), indent=2))
    elif sol is not None and not getattr(args, "quiet", False):
        print(f"{problem.name}: {summary['status']}, verified={summary['verified']}, "
              f"final_time_s={summary['final_time_s']:.9g}, objective={summary['objective']:.9g}"
              f" {summary.get('objective_unit', '')}, solve_time_s="
              f"{summary['solve_time_s']:.3f}; wrote {out}/")
    if failure is not None:
        print(f"attopt solve: {failure}; evidence in {out}/summary.json", file=sys.stderr)
        if summary.get("hint"):
            print(f"attopt solve: hint: {summary['hint']}", file=sys.stderr)
        return 1
    return 0

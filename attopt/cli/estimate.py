"""``attopt estimate FILE [--out DIR] [--force] [--no-plots]``: fly an estimation scenario and
write its results (:mod:`attopt.scenario.output`: ``history.csv``/``.npz``, ``summary.json``,
plots). ``--out`` defaults to ``results/<sanitised scenario name>``; the rule for an existing
folder is :mod:`attopt.io`'s (refused when not empty unless ``--force``, which replaces it
atomically). The input and ``--out`` are both checked before the scenario is flown.
"""
from __future__ import annotations

import logging
import time

from attopt.cli.common import add_output_options, add_result_options, output_dir
from attopt.scenario import load_scenario, run_scenario, write_outputs

_log = logging.getLogger("attopt.cli.estimate")


def register(sub):
    """Add the ``estimate`` sub-command to an ``argparse`` sub-parser collection."""
    p = sub.add_parser("estimate", help="run an attitude-estimation scenario (sensors, MEKF, "
                                        "Wahba) and write time histories, summary and plots",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("file", help="scenario YAML file (see problems/estimation_*.yaml)")
    add_output_options(p, default_help="results/<sanitised scenario name>")
    add_result_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the command; returns the exit code (0, or 2 for invalid input / --out)."""
    scenario = load_scenario(args.file)          # all validation before anything is written
    out = output_dir(args, scenario.name)        # and before the (long) run
    t0 = time.perf_counter()
    _log.info("flying '%s': %g s of gyro at %g Hz with %s", scenario.name, scenario.duration_s,
              scenario.gyro.rate_hz, ", ".join(scenario.sensors) or "no other sensor")
    result = run_scenario(scenario)
    _log.info("run done in %.1f s; writing %s", time.perf_counter() - t0, out)
    s = write_outputs(result, out, force=args.force, plots=not args.no_plots)
    if getattr(args, "quiet", False):
        return 0
    e = s["attitude_error"]
    rms = ", ".join(f"{a} {v:.3g}" for a, v in e["rms_arcsec"].items())
    mx = ", ".join(f"{a} {v:.3g}" for a, v in e["max_abs_arcsec"].items())
    print(f"{args.file}: '{s['scenario']}', {s['duration_s']:g} s -> {out}")
    print(f"  MEKF attitude error after {s['settle_s']:g} s: RMS [{rms}] arcsec, "
          f"max [{mx}] arcsec")
    for name, d in s["sensors"].items():
        extra = (f", accepted {d['accepted']}, gated out {d['rejected_by_gate']}"
                 if "accepted" in d else "")
        print(f"  {name}: available {d['available_fraction']:.1%} of {d['samples']}{extra}")
    if "wahba" in s and s["wahba"]["rms_error_rad"] is not None:
        w = s["wahba"]
        print(f"  Wahba ({w['method']}, {' + '.join(w['sensors'])}): valid "
              f"{w['valid_fraction']:.1%}, RMS error {w['rms_error_arcsec']:.3g} arcsec")
    return 0

"""``attopt simulate FILE [--out DIR] [--force] [--json] [--no-plots] [--animate] [-q]``: fly a
closed-loop scenario and write its results.

Writes into DIR (default ``results/<sanitised scenario name>``; the output-folder rule of
:mod:`attopt.io`): ``history.csv``/``.npz`` (truth, estimate, errors, commands; columns named
with frame and unit), ``summary.json`` (pointing and estimation error, settle time, wheel
momenta, actuator effort, controller step times, fallbacks, faults) and the PNG plots of
:mod:`attopt.plots.simulation` (``--animate`` adds ``animation.mp4``/``.gif``, the sky-map
movie of ``solve --animate``). A progress bar (tqdm) is shown on a terminal; ``-q`` or a
non-terminal stderr turns it off.

Exit codes as for ``solve``: 0 the run completed (and met ``output.pointing_requirement_deg``
after ``settle_s`` when one is given); 1 the run failed (non-finite state, solver failure) or
missed its pointing requirement (the results are still written); 2 invalid input or an
unusable ``--out`` (checked before the run; nothing written).
"""
from __future__ import annotations

import json
import sys

from attopt.cli.common import add_output_options, add_result_options, output_dir
from attopt.errors import SpecError
from attopt.io import isatty, jsonable


def register(sub):
    """Add the ``simulate`` sub-command to an ``argparse`` sub-parser collection."""
    p = sub.add_parser("simulate", help="fly a closed-loop scenario (controller, allocation, "
                                        "actuators, sensors, MEKF) and write its results",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("file", help="closed-loop scenario YAML (docs/scenario-schema.md; "
                                "problems/sim_*.yaml)")
    add_output_options(p, default_help="results/<sanitised scenario name>")
    add_result_options(p, json=True, animate="also write animation.mp4 (ffmpeg) or "
                       "animation.gif (pillow): the body axes on the sky map with the pointing "
                       "error, rates and actuators")
    p.add_argument("--campaign", help="campaign YAML whose nominal is FILE: fly its run --run I "
                                      "(bit-identical to the campaign's run)")
    p.add_argument("--run", type=int, help="run index of --campaign")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the command; returns the exit code (see the module docstring)."""
    from attopt.simulation.build import SimulationScenario
    from attopt.simulation.run import simulate
    if args.campaign is not None or args.run is not None:   # one run of a campaign
        from attopt.campaign import scenario_of_run
        sc = scenario_of_run(args.campaign, args.run, nominal=args.file)
        if not isinstance(sc, SimulationScenario):
            raise SpecError("attopt simulate re-creates runs of closed-loop campaigns (kind: "
                            "simulate); for this campaign use attopt campaign FILE --run I "
                            "--out DIR", field="--campaign")
    else:
        sc = SimulationScenario.from_yaml(args.file)      # all validation first
    out = output_dir(args, sc.name)                   # then --out, before the run
    progress = isatty(sys.stderr) and not getattr(args, "quiet", False)
    r = simulate(sc, progress=progress)
    if args.animate and args.no_plots:
        print("attopt simulate: --animate ignored with --no-plots", file=sys.stderr)
    s = r.save(out, plots=not args.no_plots, force=args.force, animate=args.animate)
    pe = s["pointing_error"]
    if args.json:
        print(json.dumps(jsonable(s), indent=2))
    else:
        after = pe["after_settle"] or {}
        print(f"{args.file}: '{s['scenario']}', {s['duration_s']:g} s simulated in "
              f"{s['wall_time_s']:.3g} s -> {out}")
        if after:
            print(f"  pointing error after {s['settle_s']:g} s: RMS {after['rms_deg']:.3g} deg, "
                  f"max {after['max_deg']:.3g} deg, final {pe['final_deg']:.3g} deg"
                  + (f" (requirement {pe['requirement_deg']:.3g} deg, " + (
                      f"settled at {pe['settle_time_s']:.6g} s)" if pe.get("settle_time_s")
                      is not None else "never settled)") if pe.get("requirement_deg") else ""))
        print(f"  final rate {s['rate']['final_deg_s']:.3g} deg/s; fallbacks "
              f"{s['counters']['fallbacks']}")
    if pe.get("met_after_settle") is False:
        print(f"attopt simulate: pointing requirement {pe['requirement_deg']:g} deg not met "
              "after settle_s", file=sys.stderr)
        return 1
    return 0

"""``attopt codegen FILE --out DIR``: generate, build and check the flight C code of a
closed-loop scenario (its NMPC step, wheel allocator and MEKF), an estimation scenario (MEKF),
an NMPC controller file (``--plant PROBLEM`` for its plant, else benchmark B2's) or a slew
problem (wheel allocator) -- :mod:`attopt.codegen.flight`.

The folder holds C99 sources, ``attopt_flight.h`` (sizes as macros, I/O layout with units and
frames), ``Makefile``, ``CMakeLists.txt``, the test driver and ``report.json``; the command
builds the driver (double and float, ``-std=c99 -Wall -Wextra -Werror -pedantic``), runs it,
and, when ``arm-none-eabi-gcc`` / ``qemu-arm`` are installed (``apt-get install -y
gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-user``), reports the Cortex-M7 flash, RAM and
worst stack and checks the QEMU run against the x86-64 one.
"""
from __future__ import annotations

from attopt.cli.common import add_output_options, output_dir


def register(sub):
    """Add the ``codegen`` sub-command to an ``argparse`` sub-parser collection."""
    p = sub.add_parser("codegen", help="generate and check flight C code (NMPC step, wheel "
                                       "allocator, MEKF) for a scenario or controller file",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("file", help="closed-loop or estimation scenario, NMPC controller or slew "
                                "problem YAML file")
    add_output_options(p, default_help="results/<sanitised name>_codegen")
    p.add_argument("--plant", metavar="PROBLEM",
                   help="slew problem file giving the plant and target of an NMPC controller "
                        "file (default: benchmark B2)")
    p.add_argument("--no-build", action="store_true", help="write the sources only")
    p.add_argument("--no-cross", action="store_true",
                   help="skip the Cortex-M7 build and the QEMU run")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the command; returns the exit code (0, or 2 for invalid input / a failed build)."""
    from attopt.codegen.flight import components_from_file, generate_flight_code
    comps = components_from_file(args.file, plant_file=args.plant)  # validate first
    out = output_dir(args, f"{comps['name']}_codegen")
    rep = generate_flight_code(args.file, out, plant_file=args.plant, force=args.force,
                               build=not args.no_build,
                               cross=False if args.no_cross else None)
    if not getattr(args, "quiet", False):
        print(f"{args.file}: {comps['kind']} -> {out}")
        for line in rep.lines():
            print(f"  {line}")
    return 0

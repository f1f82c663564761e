"""The ``attopt`` command line.

Each sub-command lives in its own module, listed in :data:`COMMAND_MODULES`, exposing
``register(subparsers)``, which adds an ``argparse`` sub-parser whose ``func(args) -> int`` runs
the command and returns the exit code. Every sub-parser gets ``-v/--verbose`` and
``-q/--quiet`` automatically; the shared ``--out``/``--force`` options, the output-folder check
and the logging set-up are in :mod:`attopt.cli.common`.

Exit codes: 0 success; 1 a valid input that could not be solved (solver or verification
failure, non-finite computation; the evidence is written); 2 invalid input (a message naming
the file and field, or the option; nothing written). Expected failures
(:class:`attopt.errors.AttoptError`) end with a one-paragraph message on stderr, never a
traceback.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys

from attopt.errors import AttoptError, NonFiniteError, SolverFailed, VerificationFailed

COMMAND_MODULES = ("attopt.cli.solve", "attopt.cli.check", "attopt.cli.estimate", "attopt.cli.campaign",
                   "attopt.cli.simulate", "attopt.cli.codegen")

EXIT_OK = 0
EXIT_SOLVER = 1      # solver failed, solution did not verify, or a computation went non-finite
EXIT_INPUT = 2       # invalid input (problem file, arguments)

_log = logging.getLogger("attopt.cli")


def build_parser() -> argparse.ArgumentParser:
    """The ``attopt`` argument parser with every sub-command of ``COMMAND_MODULES``."""
    from attopt import __version__
    from attopt.cli.common import SubcommandAdder, verbosity_parent
    parser = argparse.ArgumentParser(prog="attopt", description="attopt: spacecraft attitude "
                                     "manoeuvres from YAML files (exit codes: 0 success, 1 not "
                                     "solved, evidence written; 2 invalid input)",
                                     parents=[verbosity_parent()])
    parser.add_argument("--version", action="version", version=f"attopt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    adder = SubcommandAdder(sub)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(adder)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``attopt`` command; returns the exit code (0, 1 or 2)."""
    from attopt.cli.common import configure_logging, reset_logging
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(getattr(args, "verbose", 0) or 0, bool(getattr(args, "quiet", False)))
    try:
        return _run(args)
    finally:
        reset_logging()


def _run(args) -> int:
    try:
        return int(args.func(args))
    except (SolverFailed, VerificationFailed, NonFiniteError) as err:
        print(f"attopt {args.command}: {err}", file=sys.stderr)
        return EXIT_SOLVER
    except AttoptError as err:
        print(f"attopt {args.command}: error: {_wrong_kind(args) or err}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as err:
        where = f" ({err.filename})" if getattr(err, "filename", None) else ""
        print(f"attopt {args.command}: error: {err.strerror or err}{where}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print(f"attopt {args.command}: interrupted; nothing written", file=sys.stderr)
        return 130


_COMMAND_KIND = {"solve": "problem", "estimate": "scenario", "simulate": "scenario",
                 "campaign": "campaign"}
"""The file kind (:data:`attopt.cli.check.FILE_KINDS`) each running command takes."""


def _wrong_kind(args) -> str | None:
    """One line for a file of another kind than the command takes (``attopt solve`` on an
    estimation scenario), naming the command that runs it; None when the kind is right or
    cannot be told (then the loader's own message stands)."""
    want = _COMMAND_KIND.get(getattr(args, "command", None))
    path = getattr(args, "file", None)
    if want is None or path is None:
        return None
    from attopt.cli.check import FILE_KINDS, detect_kind
    from attopt.problem.yaml_io import read_yaml
    try:
        data = read_yaml(path)
        got = detect_kind(data, str(path))
    except (AttoptError, OSError):
        return None
    if got.name == want:
        return None
    title = {k.name: k.title for k in FILE_KINDS}
    run = {"problem": f"run it with 'attopt solve {path}'",
           "campaign": f"run it with 'attopt campaign {path} --out DIR'",
           "scenario": (f"run it with 'attopt simulate {path}'" if "controller" in data
                        else f"run it with 'attopt estimate {path}'")}.get(
        got.name, "a scenario file names it")
    if want == "campaign" and got.name in ("problem", "scenario"):
        run += "; a campaign file names it as its 'nominal'"
    return (f"{path}: this is a {got.title}, not a {title.get(want, want)}: {run} "
            "('attopt check' validates any kind)")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

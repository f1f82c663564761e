"""What every ``attopt`` sub-command shares: verbosity/logging options, the ``--out``/``--force``
options and their checking, the output-folder rule (:mod:`attopt.io`).

A command module does::

    from attopt.cli.common import add_output_options, output_dir

    def register(sub):
        p = sub.add_parser("simulate", help="...")      # -v/-q are added automatically
        add_output_options(p)                            # --out, --force
        p.set_defaults(func=run)

    def run(args):
        spec = load(args.file)                           # validate the input first
        out = output_dir(args, spec.name)                # then check --out, before any work
        result = work(spec)
        result.save(out, force=args.force)

Logging: everything attopt reports goes to the ``attopt`` logger (progress at INFO). The
command line shows INFO on a terminal, WARNING otherwise (no chatter in pipelines);
``-v`` shows INFO everywhere, ``-vv`` DEBUG and IPOPT's own iteration output, ``-q`` errors
only. Python warnings are routed to the logger (shown with ``-v``).
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from attopt.io import default_output_dir, isatty, prepare_output_dir

__all__ = ["verbosity_parent", "add_output_options", "output_dir", "configure_logging",
           "reset_logging", "SubcommandAdder"]

_HANDLER_NAME = "attopt-cli"


def verbosity_parent() -> argparse.ArgumentParser:
    """A parent parser with ``-v/--verbose`` (repeatable) and ``-q/--quiet``; defaults are
    suppressed so that an option given before the sub-command is not overwritten."""
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_argument_group("output verbosity")
    g.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                   help="show progress (-v) or progress, debug and IPOPT output (-vv)")
    g.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                   help="print errors only")
    return p


class SubcommandAdder:
    """Wraps ``argparse``'s sub-parser collection so that every ``add_parser`` gets the
    verbosity options (:func:`verbosity_parent`); other attributes are delegated."""

    def __init__(self, sub):
        self._sub = sub

    def add_parser(self, name, **kwargs):
        """``sub.add_parser(name, **kwargs)`` with ``-v``/``-q`` added."""
        kwargs["parents"] = [*kwargs.get("parents", ()), verbosity_parent()]
        return self._sub.add_parser(name, **kwargs)

    def __getattr__(self, item):
        return getattr(self._sub, item)


def add_output_options(parser, *, default_help: str = "results/<sanitised name>",
                       required: bool = False):
    """Add ``--out DIR`` and ``--force`` with the documented output-folder rule."""
    parser.add_argument("--out", required=required, metavar="DIR",
                        help=f"output folder (default: {default_help}); must be absent or "
                             "empty unless --force")
    parser.add_argument("--force", action="store_true",
                        help="replace a non-empty output folder (atomically: the old one stays "
                             "until the new one is complete)")


def add_result_options(parser, *, json: bool = False, animate: str | None = None):
    """Add the result options shared by the commands: ``--no-plots``, and where the command
    has them ``--json`` (summary on stdout) and ``--animate`` (with ``animate`` as its help)."""
    if json:
        parser.add_argument("--json", action="store_true",
                            help="print the summary as JSON on stdout")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    if animate is not None:
        parser.add_argument("--animate", action="store_true", help=animate)


def output_dir(args, name=None, *, option: str = "--out") -> Path:
    """The checked output folder of a command: ``args.out``, else
    ``results/<sanitised name>``. Raises :class:`~attopt.errors.SpecError` naming ``option``
    when it is unusable; creates nothing (see :func:`attopt.io.prepare_output_dir`)."""
    out = getattr(args, "out", None)
    if out is None:
        out = default_output_dir(name if name is not None else "unnamed")
    return prepare_output_dir(out, force=bool(getattr(args, "force", False)), option=option)


def configure_logging(verbose: int = 0, quiet: bool = False, stream=None) -> int:
    """Attach one stderr handler to the ``attopt`` logger at the level the options ask for
    (see the module docstring); returns the level. Idempotent."""
    stream = stream or sys.stderr
    if quiet:
        level = logging.ERROR
    elif verbose >= 2:
        level = logging.DEBUG
    elif verbose == 1 or isatty(stream):
        level = logging.INFO
    else:
        level = logging.WARNING
    root = logging.getLogger("attopt")
    for h in list(root.handlers):
        if getattr(h, "name", None) == _HANDLER_NAME:
            root.removeHandler(h)
    h = logging.StreamHandler(stream)
    h.set_name(_HANDLER_NAME)
    h.setFormatter(logging.Formatter("attopt: %(message)s"))
    root.addHandler(h)
    root.setLevel(level)
    root.propagate = False
    logging.getLogger("attopt.ipopt").setLevel(logging.DEBUG if verbose >= 2 and not quiet
                                               else logging.INFO)
    logging.captureWarnings(True)
    warn = logging.getLogger("py.warnings")
    for h2 in list(warn.handlers):
        if getattr(h2, "name", None) == _HANDLER_NAME:
            warn.removeHandler(h2)
    if verbose >= 1 and not quiet:
        warn.addHandler(h)
    else:
        null = logging.NullHandler()
        null.set_name(_HANDLER_NAME)
        warn.addHandler(null)
    warn.propagate = False
    return level


def reset_logging() -> None:
    """Undo :func:`configure_logging` (the command is over): remove its handlers, let
    ``attopt`` records propagate again and stop capturing warnings."""
    for name in ("attopt", "py.warnings"):
        lg = logging.getLogger(name)
        for h in list(lg.handlers):
            if getattr(h, "name", None) == _HANDLER_NAME:
                lg.removeHandler(h)
        lg.propagate = True
    logging.getLogger("attopt").setLevel(logging.NOTSET)
    logging.getLogger("attopt.ipopt").setLevel(logging.NOTSET)
    logging.captureWarnings(False)



"""``attopt check FILE [--kind KIND]``: validate any attopt input file without running it.

The file's kind is told from its top-level keys through :data:`FILE_KINDS`, a small registry
other commands add to (one :class:`FileKind` line each, or :func:`register_file_kind`): the
kind with the most of its identifying keys present wins (ties go to the earlier entry), so a
file missing a key is still checked by the right loader and told which key is missing.
``--kind`` forces a kind. Exit 0 with a one-line description, or 2 with the loader's message.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass

from attopt.errors import SpecError

__all__ = ["FileKind", "FILE_KINDS", "register_file_kind", "detect_kind", "check_file",
           "describe_problem", "describe_scenario", "describe_campaign", "load_nmpc"]


@dataclass(frozen=True)
class FileKind:
    """One kind of input file.

    Attributes
    ----------
    name : str
        Short name (``--kind`` value), e.g. ``"problem"``.
    title : str
        What the file is, for messages (``"slew problem"``).
    keys : tuple of str
        Top-level keys that identify the kind (not all need be present).
    loader : str
        ``"module:function"``; the function takes the path and returns the validated object
        or raises :class:`~attopt.errors.SpecError`.
    describe : str or None
        ``"module:function"`` turning that object into a one-line description (default: the
        title and the object's ``name``).
    """

    name: str
    title: str
    keys: tuple
    loader: str
    describe: str | None = None


FILE_KINDS = [
    FileKind("problem", "slew problem",
             ("spacecraft", "actuators", "initial", "final", "objective", "constraints",
              "solver", "environment", "reference"),
             "attopt.problem.loader:load_problem", "attopt.cli.check:describe_problem"),
    FileKind("scenario", "scenario (estimation or closed loop)",
             ("seed", "duration_s", "orbit", "attitude", "sensors", "estimator", "output",
              "controller", "manoeuvre", "simulation"),
             "attopt.scenario.loader:load_any_scenario", "attopt.cli.check:describe_scenario"),
    FileKind("campaign", "Monte Carlo campaign",
             ("nominal", "kind", "runs", "overrides", "dispersions", "requirements"),
             "attopt.campaign.spec:load_campaign", "attopt.cli.check:describe_campaign"),
    FileKind("nmpc", "NMPC controller",
             ("horizon", "weights", "soft_constraints", "fallback"),
             "attopt.cli.check:load_nmpc"),
]
"""The registered file kinds, in priority order for ties."""


def register_file_kind(kind: FileKind, *, first: bool = False) -> None:
    """Add a :class:`FileKind` (replacing one of the same name); ``first`` wins ties."""
    FILE_KINDS[:] = [k for k in FILE_KINDS if k.name != kind.name]
    FILE_KINDS.insert(0, kind) if first else FILE_KINDS.append(kind)


def _resolve(ref: str):
    mod, _, fn = ref.partition(":")
    return getattr(importlib.import_module(mod), fn)


def detect_kind(data, source: str = "<input>") -> FileKind:
    """The :class:`FileKind` of a parsed file (see the module docstring); a
    :class:`~attopt.errors.SpecError` naming ``source`` when no kind fits."""
    expected = "; ".join(f"{k.title} ({', '.join(k.keys[:4])}, ...)" for k in FILE_KINDS)
    if not isinstance(data, dict):
        raise SpecError(f"the top level must be a mapping of keys; expected one of: {expected}",
                        source=source)
    present = {str(k) for k in data}
    scored = [(len(present & set(k.keys)), -i, k) for i, k in enumerate(FILE_KINDS)]
    best = max(scored, key=lambda s: s[:2], default=None)
    if best is None or best[0] == 0:
        raise SpecError(f"cannot tell what kind of file this is from its top-level keys; "
                        f"expected one of: {expected}", source=source)
    return best[2]


def load_nmpc(path):
    """An NMPC controller file (:meth:`attopt.mpc.nmpc.spec.NMPCSpec.from_yaml`)."""
    from attopt.mpc.nmpc.spec import NMPCSpec
    return NMPCSpec.from_yaml(path)


def describe_problem(problem) -> str:
    """One line on a :class:`~attopt.problem.spec.SlewProblem`."""
    return (f"slew problem '{problem.name}', {problem.objective.kind.value}, {len(problem.actuators)} "
            f"actuator set(s), {len(problem.cones)} cone(s), {problem.solver.method.value} "
            f"with {problem.solver.intervals} intervals")


def describe_campaign(c) -> str:
    """One line on a :class:`~attopt.campaign.spec.Campaign`."""
    from pathlib import Path
    kind = f"{c.kind}/{c.slew_mode}" if c.kind == "slew" else c.kind
    return (f"Monte Carlo campaign '{c.name}' ({kind}) of {Path(c.nominal_source).name}, "
            f"{c.runs} runs, seed {c.seed}, {len(c.dispersions)} dispersion(s): "
            f"{', '.join(d.path for d in c.dispersions) or 'none'}; "
            f"{len(c.requirements)} requirement(s)")


def describe_scenario(sc) -> str:
    """One line on an estimation :class:`~attopt.scenario.loader.Scenario`, or the object's
    own ``describe()`` (closed-loop scenarios)."""
    if hasattr(sc, "describe"):
        text = sc.describe()
        return text.split("OK: ", 1)[1] if "OK: " in text else text
    return (f"estimation scenario '{sc.name}', {sc.duration_s:g} s, {sc.profile} attitude, gyro + "
            f"{', '.join(sc.sensors) or 'no other sensor'}"
            + (f", Wahba {sc.wahba_method}" if sc.wahba_method else ""))


def check_file(path, kind: str | None = None):
    """Validate ``path``; returns ``(FileKind, validated object)``. Raises
    :class:`~attopt.errors.SpecError` (file and field named) for invalid input."""
    from attopt.problem.yaml_io import read_yaml
    if kind is not None:
        match = [k for k in FILE_KINDS if k.name == kind]
        if not match:
            raise SpecError(f"unknown kind {kind!r} (known: "
                            f"{', '.join(k.name for k in FILE_KINDS)})", field="--kind")
        fk = match[0]
    else:
        fk = detect_kind(read_yaml(path), str(path))
    return fk, _resolve(fk.loader)(path)


def register(sub):
    """Add the ``check`` sub-command to an ``argparse`` sub-parser collection."""
    p = sub.add_parser("check", help="validate any attopt input file (problem, scenario, ...) "
                                     "without running it",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("file", help="YAML file")
    p.add_argument("--kind", help="force the file kind (default: told from its keys)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Run the command; returns the exit code (0 valid, 2 invalid)."""
    fk, obj = check_file(args.file, args.kind)
    if fk.describe:
        text = _resolve(fk.describe)(obj)
    elif callable(getattr(obj, "describe", None)):
        text = obj.describe()
        text = text.split("OK: ", 1)[1] if "OK: " in text else text
    else:
        name = getattr(obj, "name", None)
        text = fk.title + (f" {name!r}" if name else "")
    print(f"{args.file}: OK: {text}")
    return 0

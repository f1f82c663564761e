"""Dotted paths into a parsed YAML document: ``spacecraft.inertia_kg_m2``, ``actuators[0].max_torque_Nm``,
``spacecraft.inertia_kg_m2[2][2]``.

A path is a key, then any sequence of ``.key`` and ``[index]`` parts. Reading a path that is not in
the document is a :class:`~attopt.errors.SpecError` naming the campaign field and, for a
misspelt key, the closest key that exists. Writing returns a new document (the input is never
modified), so one nominal document serves every run.
"""
from __future__ import annotations

import copy
import difflib
import re

from attopt.errors import SpecError

__all__ = ["parse_path", "get_path", "set_path", "format_path"]

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]|(\.)")


def parse_path(path: str, *, field: str | None = None) -> tuple:
    """The parts of ``path``: keys (str) and list indices (int). A malformed path is a
    :class:`SpecError` on ``field`` (default: the path itself)."""
    where = field or path
    if not isinstance(path, str) or not path:
        raise SpecError("a dispersion path must be a non-empty string such as "
                        "'spacecraft.inertia_kg_m2' or 'actuators[0].max_torque_Nm'", field=where)
    parts, pos, expect_key = [], 0, True
    while pos < len(path):
        m = _TOKEN.match(path, pos)
        if m is None:
            raise SpecError(f"malformed path {path!r} at character {pos + 1} (write keys joined "
                            "by '.', list indices as [0])", field=where)
        key, index, dot = m.groups()
        if key is not None:
            if not expect_key:
                raise SpecError(f"malformed path {path!r}: a key must follow '.'", field=where)
            parts.append(key)
            expect_key = False
        elif index is not None:
            if not parts:
                raise SpecError(f"malformed path {path!r}: it must start with a key",
                                field=where)
            parts.append(int(index))
        else:
            if expect_key:
                raise SpecError(f"malformed path {path!r}: empty key", field=where)
            expect_key = True
        pos = m.end()
    if expect_key:
        raise SpecError(f"malformed path {path!r}: it ends with '.'", field=where)
    return tuple(parts)


def format_path(parts) -> str:
    """The inverse of :func:`parse_path`."""
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else ("." if out else "") + p
    return out


def _step(node, part, parts_so_far, field):
    here = format_path(parts_so_far) or "the top level"
    if isinstance(part, int):
        if not isinstance(node, list):
            raise SpecError(f"{here} is not a list in the nominal file; [{part}] does not apply",
                            field=field)
        if part >= len(node):
            raise SpecError(f"index [{part}] is out of range: {here} has {len(node)} entries "
                            "in the nominal file", field=field)
        return node[part]
    if not isinstance(node, dict):
        raise SpecError(f"{here} is not a mapping in the nominal file; '.{part}' does not apply",
                        field=field)
    if part not in node:
        keys = [str(k) for k in node]
        near = difflib.get_close_matches(part, keys, n=1, cutoff=0.6)
        hint = f"; did you mean '{near[0]}'?" if near else ""
        listed = ", ".join(keys[:5]) + (f", ... ({len(keys)} keys)" if len(keys) > 5 else "")
        raise SpecError(f"'{part}' is not in {here} of the nominal file{hint} (keys there: "
                        f"{listed or 'none'}; only fields written in the nominal file can be "
                        "dispersed)", field=field)
    return node[part]


def get_path(doc, parts, *, field: str | None = None):
    """The value at ``parts`` (from :func:`parse_path`) in ``doc``; SpecError on ``field``
    when it is not there."""
    node = doc
    for k, part in enumerate(parts):
        node = _step(node, part, parts[:k], field or format_path(parts))
    return node


def set_path(doc, parts, value, *, field: str | None = None, copy_doc: bool = True,
             create: bool = False):
    """A copy of ``doc`` (deep, unless ``copy_doc`` is False) with ``value`` at ``parts``; the
    path must exist (with ``create``, its last key may be new in an existing mapping)."""
    out = copy.deepcopy(doc) if copy_doc else doc
    parent = get_path(out, parts[:-1], field=field or format_path(parts))
    if not (create and isinstance(parent, dict) and isinstance(parts[-1], str)):
        _step(parent, parts[-1], parts[:-1], field or format_path(parts))
    parent[parts[-1]] = value
    return out

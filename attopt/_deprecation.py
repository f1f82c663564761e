"""Renamed spec fields: the one mechanism that keeps a former keyword and attribute working.

Spec fields are named like the YAML keys users write (the key carries the unit, e.g.
``positions_m``, ``inertia_kg_m2``). When a field is renamed, :func:`renamed_fields` keeps the
former name working for one deprecation period, in the way of scipy and numpy: the old
constructor keyword and the old attribute both still work and both raise a
``DeprecationWarning`` naming the new name. Ground floor: imports nothing of attopt but
:mod:`attopt.errors`.
"""
from __future__ import annotations

import functools
import sys
import warnings

from attopt.errors import SpecError

__all__ = ["renamed_fields"]


def renamed_fields(cls, renames: dict[str, str]):
    """Accept the former names ``renames`` (``{old: new}``) of fields of the dataclass ``cls``.

    ``cls(old=value)`` becomes ``cls(new=value)`` with a ``DeprecationWarning``; passing both
    names is a :class:`~attopt.errors.SpecError` naming the old one. ``spec.old`` returns
    ``spec.new`` with a ``DeprecationWarning``. The signature shown by :mod:`inspect` (and so
    the docs) is the one with the new names. Returns ``cls`` (modified in place).
    """
    init = cls.__init__
    name = cls.__name__

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        for old, new in renames.items():
            if old in kwargs:
                if new in kwargs:
                    raise SpecError(f"{name}: give {new} only ({old} is its deprecated name)",
                                    field=old)
                warnings.warn(f"{name}({old}=...) is deprecated; use {new}",
                              DeprecationWarning, stacklevel=_outside(cls.__module__))
                kwargs[new] = kwargs.pop(old)
        init(self, *args, **kwargs)

    cls.__init__ = __init__
    for old, new in renames.items():
        setattr(cls, old, _deprecated_attribute(name, old, new))
    return cls


def _outside(module: str) -> int:
    """The ``stacklevel`` of the first caller outside ``module`` (the warning then points at
    the user's line also when a preset such as ``ThrusterArraySpec.couples12(..., com_B=...)``
    passed the old keyword on, and is shown by Python's default filters)."""
    frame, level = sys._getframe(2), 2  # the caller of the wrapper
    while frame is not None and frame.f_globals.get("__name__") == module:
        frame, level = frame.f_back, level + 1
    return level


def _deprecated_attribute(cls_name: str, old: str, new: str) -> property:
    def get(self):
        warnings.warn(f"{cls_name}.{old} is deprecated; use {new}", DeprecationWarning,
                      stacklevel=2)
        return getattr(self, new)

    return property(get, doc=f"Deprecated name of ``{new}``.")

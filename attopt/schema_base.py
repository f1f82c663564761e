"""Base of every attopt YAML file model (problems, scenarios, and the formats to come).

:class:`StrictModel` is a pydantic v2 model that refuses unknown keys (``extra="forbid"``), is
frozen, and validates in strict mode (no ``"1"`` -> ``1`` coercion). It adds ONE root rule for
every numeric value of every field of every model derived from it, checked *before* the fields'
own validators and any ``model_validator`` arithmetic run (a ``mode="before"`` model validator):

* the value is finite (no ``.inf``, ``.nan``);
* it is zero or its magnitude lies in a physically sane range, by default
  ``1e-12 <= |x| <= 1e9`` for real-valued fields (:data:`DEFAULT_MAGNITUDE`) and
  ``|n| <= 2**53`` for integer-only fields (:data:`DEFAULT_INT_MAGNITUDE`).

The rule walks numbers inside lists (vectors, matrices, lists of vectors); sub-model mappings
check their own fields. A field may override the range with an ``Annotated`` marker
``Magnitude(lo, hi)`` or with ``Field(json_schema_extra={"magnitude": (lo, hi)})``; ``lo`` is the
smallest accepted non-zero magnitude, ``hi`` the largest magnitude.

Messages never echo more than a short excerpt of a value (:func:`excerpt`).
"""
from __future__ import annotations

import math
import typing
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, model_validator
from pydantic_core import PydanticCustomError

__all__ = ["StrictModel", "Magnitude", "DEFAULT_MAGNITUDE", "DEFAULT_INT_MAGNITUDE", "excerpt",
           "MAX_ELEMENTS", "NUMBER_ERROR"]

DEFAULT_MAGNITUDE = (1e-12, 1e9)
"""(smallest non-zero, largest) accepted magnitude of a real-valued field, in the field's unit."""

DEFAULT_INT_MAGNITUDE = (0, 2 ** 53)
"""(unused, largest) accepted magnitude of an integer-only field (exact as a float)."""

MAX_ELEMENTS = 100_000
"""Largest number of list elements one field may hold (a bound on the walk, too)."""

_EXCERPT = 40


@dataclass(frozen=True)
class Magnitude:
    """``Annotated`` marker overriding the accepted magnitude range of a numeric field.

    ``lo``: smallest accepted non-zero magnitude (0 accepts any); ``hi``: largest magnitude.
    """

    lo: float = DEFAULT_MAGNITUDE[0]
    hi: float = DEFAULT_MAGNITUDE[1]


def excerpt(value, limit: int = _EXCERPT) -> str:
    """A short ``repr`` of ``value`` (at most about ``limit`` characters), safe on huge or
    deeply nested (even self-referencing) containers: it never builds the full repr."""
    out: list[str] = []
    budget = [limit]

    def emit(s: str) -> bool:
        if budget[0] <= 0:
            return False
        out.append(s[: budget[0]])
        budget[0] -= len(s)
        return budget[0] > 0

    def walk(v, depth: int) -> bool:
        if isinstance(v, (list, tuple)):
            if depth > 4:
                return emit("[...]")
            if not emit("["):
                return False
            for i, x in enumerate(v):
                if (i and not emit(", ")) or not walk(x, depth + 1):
                    return False
            return emit("]")
        if isinstance(v, dict):
            if depth > 4:
                return emit("{...}")
            if not emit("{"):
                return False
            for i, (k, x) in enumerate(v.items()):
                if (i and not emit(", ")) or not walk(k, depth + 1) or not emit(": ") \
                        or not walk(x, depth + 1):
                    return False
            return emit("}")
        if isinstance(v, str):
            return emit(repr(v[: limit + 2]))
        if isinstance(v, int) and not isinstance(v, bool) and v.bit_length() > 64:
            return emit(f"<integer of {len(str(v)) if v.bit_length() < 4000 else 'many'} digits>")
        return emit(repr(v)[: limit + 2])

    walk(value, 0)
    s = "".join(out)
    return s if budget[0] > 0 else s[: max(limit - 3, 1)] + "..."


def _leaf_types(tp) -> set:
    """Leaf types of an annotation (through Annotated, Optional, Union, List)."""
    origin = typing.get_origin(tp)
    if origin is None:
        return {tp}
    args = typing.get_args(tp)
    if origin is typing.Annotated:
        return _leaf_types(args[0])
    out = set()
    for a in args:
        if a is not type(None) and not isinstance(a, (str, int, float)):  # Literal args
            out |= _leaf_types(a)
    if origin is typing.Literal:
        out |= {type(a) for a in args}
    return out


_RULES: dict = {}


def _nested_magnitude(tp):
    """The magnitude range written inside an annotation (``Optional[Annotated[X,
    Magnitude(..)]]``, or a ``Field(json_schema_extra={"magnitude": ..})`` there), or None."""
    origin = typing.get_origin(tp)
    if origin is None:
        return None
    args = typing.get_args(tp)
    if origin is typing.Annotated:
        for m in args[1:]:
            if isinstance(m, Magnitude):
                return m.lo, m.hi
            extra = getattr(m, "json_schema_extra", None)
            if isinstance(extra, dict) and "magnitude" in extra:
                return tuple(extra["magnitude"])
        return _nested_magnitude(args[0])
    for a in args:
        found = _nested_magnitude(a)
        if found is not None:
            return found
    return None


def _field_rule(cls, name: str):
    """(lo, hi, walk_dicts) for field ``name`` of model ``cls`` (cached on the class)."""
    rule = _RULES.get((cls, name))
    if rule is not None:
        return rule
    f = cls.model_fields[name]
    lo, hi = DEFAULT_MAGNITUDE
    leaves = _leaf_types(f.annotation)
    number_leaves = {t for t in leaves if t in (int, float)}
    if number_leaves == {int}:
        lo, hi = DEFAULT_INT_MAGNITUDE
    nested = _nested_magnitude(f.annotation)   # e.g. inside Optional[...]
    if nested is not None:
        lo, hi = nested
    for m in f.metadata:
        if isinstance(m, Magnitude):
            lo, hi = m.lo, m.hi
    extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
    if "magnitude" in extra:
        lo, hi = extra["magnitude"]
    walk_dicts = not any(isinstance(t, type) and issubclass(t, BaseModel) for t in leaves)
    rule = _RULES[(cls, name)] = (lo, hi, walk_dicts)
    return rule


def _check_number(x, lo, hi, where: str):
    if isinstance(x, float) and not math.isfinite(x):
        raise ValueError(f"{where}must be finite, got {x!r}")
    mag = abs(x)
    if mag > hi:
        raise ValueError(f"{where}magnitude {excerpt(x, 24)} is beyond the accepted range "
                         f"(|x| <= {hi:g})")
    if x != 0 and mag < lo:
        raise ValueError(f"{where}magnitude {excerpt(x, 24)} is below the accepted range "
                         f"(0 or |x| >= {lo:g})")


def _walk(v, lo, hi, walk_dicts: bool):
    """Check every number of ``v`` (lists recursively; dicts only for non-model fields)."""
    stack = [(v, "")]
    seen = 0
    while stack:
        x, path = stack.pop()
        if isinstance(x, bool):
            continue
        if isinstance(x, (int, float)):
            _check_number(x, lo, hi, f"element {path}: " if path else "")
        elif isinstance(x, (list, tuple)):
            seen += len(x)
            if seen > MAX_ELEMENTS:
                raise ValueError(f"more than {MAX_ELEMENTS} list elements")
            stack.extend((e, f"{path}[{i}]") for i, e in reversed(list(enumerate(x))))
        elif walk_dicts and isinstance(x, dict):
            seen += len(x)
            if seen > MAX_ELEMENTS:
                raise ValueError(f"more than {MAX_ELEMENTS} elements")
            stack.extend((e, f"{path}[{excerpt(k, 20)}]") for k, e in x.items())


NUMBER_ERROR = "attopt_number"
"""pydantic error type of a violation of the rule; ``ctx["key"]`` is the offending key (the error's
``loc`` is the model holding it, because the rule runs before the fields are validated)."""


class StrictModel(BaseModel):
    """Strict, frozen, closed pydantic model whose numbers are finite and sanely sized.

    See the module docstring for the rule and how a field overrides its range.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    @model_validator(mode="before")
    @classmethod
    def _finite_and_sane(cls, data):
        if not isinstance(data, dict):
            return data
        fields = cls.model_fields
        for key, v in data.items():
            if key not in fields or v is None or isinstance(v, (str, bool)):
                continue
            lo, hi, walk_dicts = _field_rule(cls, key)
            try:
                _walk(v, lo, hi, walk_dicts)
            except ValueError as err:
                raise PydanticCustomError(NUMBER_ERROR, "{key}: {detail}",
                                          {"key": key, "detail": str(err)}) from None
        return data

"""Strict, bounded YAML reading shared by every attopt file format (problems, scenarios...).

* duplicate keys are an error (PyYAML would silently keep the last one);
* ``1e-8`` is a float (PyYAML's YAML 1.1 resolver would read it as a string);
* only the safe tags (``SafeLoader``): ``!!python/...`` is refused;
* syntax errors become :class:`~attopt.errors.SpecError` with the line and column.

The input is bounded, so that an untrusted file in a pipeline can neither hang nor exhaust
the reader (limits are module constants, overridable per call):

* file size: at most :data:`MAX_FILE_BYTES` (1 MiB; environment variable
  ``ATTOPT_MAX_YAML_BYTES`` or the ``max_bytes`` argument override it); a larger file is refused
  from its size before it is read;
* nesting depth of collections: at most :data:`MAX_DEPTH` (64) levels;
* aliases are allowed (``&v [1, 0, 0]`` ... ``*v``), but the document, with every alias expanded,
  may hold at most :data:`MAX_NODES` (100,000) nodes: a "billion laughs" bomb is refused after
  composing, in time linear in the file, before anything is constructed;
* integers have at most :data:`MAX_INT_DIGITS` (100) digits;
* messages quote at most a short excerpt of the offending text.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

import yaml

from attopt.errors import SpecError
from attopt.schema_base import excerpt

__all__ = ["read_yaml", "parse_yaml", "MAX_FILE_BYTES", "MAX_DEPTH", "MAX_NODES",
           "MAX_INT_DIGITS"]

MAX_FILE_BYTES = 1 << 20
"""Largest accepted YAML file (bytes); override with ``ATTOPT_MAX_YAML_BYTES`` or ``max_bytes``."""

MAX_DEPTH = 64
"""Deepest accepted nesting of YAML collections."""

MAX_NODES = 100_000
"""Most YAML nodes a document may hold once every alias is expanded."""

MAX_INT_DIGITS = 100
"""Longest accepted integer literal (digits)."""

_MAX_MESSAGE = 200


class _Refused(yaml.YAMLError):
    """A bound of this module was exceeded (message is final)."""


class _StrictLoader(yaml.SafeLoader):
    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise _Refused(f"nesting deeper than {MAX_DEPTH} levels at line {mark.line + 1}")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _construct_mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "a mapping key must be a plain value", key_node.start_mark) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {excerpt(key)} (first at line {seen[key] + 1})",
                key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


def _construct_int(loader, node):
    digits = sum(c.isdigit() for c in str(node.value))
    if digits > MAX_INT_DIGITS:
        raise yaml.constructor.ConstructorError(
            None, None, f"an integer of {digits} digits (at most {MAX_INT_DIGITS})",
            node.start_mark)
    return yaml.SafeLoader.construct_yaml_int(loader, node)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                              _construct_mapping)
_StrictLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\d+\.?\d*|\.\d+)[eE][-+]?\d+$"), list("-+0123456789."))


def _expanded_size(root) -> int:
    """Number of nodes of the document with every alias expanded (memoised: linear time)."""
    size: dict[int, int] = {}
    stack = [(root, False)]
    while stack:
        node, done = stack.pop()
        if id(node) in size:
            continue
        if isinstance(node, yaml.ScalarNode):
            size[id(node)] = 1
            continue
        children = ([c for pair in node.value for c in pair]
                    if isinstance(node, yaml.MappingNode) else list(node.value))
        if done:
            total = 1
            for c in children:
                total += size.get(id(c), 0)
                if total > MAX_NODES:
                    break
            size[id(node)] = total
        else:
            stack.append((node, True))
            stack.extend((c, False) for c in children if id(c) not in size)
    return size[id(root)]


def _short(text: str) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= _MAX_MESSAGE else text[: _MAX_MESSAGE - 3] + "..."


def parse_yaml(text: str, source: str = "<string>", *, max_bytes: int | None = None):
    """Parse YAML text strictly and within bounds (see module docstring); every failure is a
    :class:`SpecError` naming ``source``."""
    limit = _limit(max_bytes)
    if len(text) > limit:
        raise SpecError(f"the text is longer than {limit} characters (the limit; raise it with "
                        "ATTOPT_MAX_YAML_BYTES)", source=source)
    loader = _StrictLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        n = _expanded_size(node)
        if n > MAX_NODES:
            raise _Refused(f"more than {MAX_NODES} values once aliases are expanded "
                           "(an alias bomb?)")
        return loader.construct_document(node)
    except _Refused as err:
        raise SpecError(f"refused YAML: {err}", source=source) from None
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise SpecError(f"invalid YAML{where}: {_short(err.problem or err)}",
                        source=source) from None
    except yaml.YAMLError as err:
        raise SpecError(f"invalid YAML: {_short(err)}", source=source) from None
    except (ValueError, TypeError, OverflowError, RecursionError, MemoryError) as err:
        raise SpecError(f"invalid YAML value: {_short(err)}", source=source) from None
    finally:
        loader.dispose()


def _limit(max_bytes) -> int:
    if max_bytes is not None:
        return int(max_bytes)
    env = os.environ.get("ATTOPT_MAX_YAML_BYTES")
    if env:
        try:
            return int(env)
        except ValueError:
            raise SpecError(f"ATTOPT_MAX_YAML_BYTES must be an integer, got {excerpt(env)}") \
                from None
    return MAX_FILE_BYTES


def read_yaml(path, *, max_bytes: int | None = None) -> object:
    """Read a YAML file strictly and within bounds (module docstring); a missing, unreadable,
    oversized or empty file is a :class:`SpecError` naming it."""
    path = Path(path)
    limit = _limit(max_bytes)
    try:
        with open(path, "rb") as fh:
            try:
                size = os.fstat(fh.fileno()).st_size
            except OSError:
                size = 0
            if size > limit:
                raise SpecError(f"the file is {size} bytes, larger than the {limit}-byte limit "
                                "(raise it with ATTOPT_MAX_YAML_BYTES)", source=str(path))
            raw = fh.read(limit + 1)  # a pipe or device does not report its size
        if len(raw) > limit:
            raise SpecError(f"the file is larger than the {limit}-byte limit (raise it with "
                            "ATTOPT_MAX_YAML_BYTES)", source=str(path))
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise SpecError("file not found", source=str(path)) from None
    except IsADirectoryError:
        raise SpecError("is a directory, not a file", source=str(path)) from None
    except UnicodeDecodeError as err:
        raise SpecError(f"not UTF-8 text (byte {err.start})", source=str(path)) from None
    except OSError as err:
        raise SpecError(f"cannot read file: {_short(err.strerror or err)}",
                        source=str(path)) from None
    if not text.strip():
        raise SpecError("the file is empty", source=str(path))
    return parse_yaml(text, str(path), max_bytes=limit)

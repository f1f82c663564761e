"""The argument contract of attopt's public numeric functions, stated once (ground floor).

:func:`checked` wraps a public function of :mod:`attopt.sensors`, :mod:`attopt.environment`,
:mod:`attopt.actuators`, :mod:`attopt.estimation` or :mod:`attopt.mpc.allocation` so that it
obeys the same contract as the sensors' ``measure()``:

* every numeric argument is finite (``allow_inf`` names those where ``inf`` means "no limit"),
  else :class:`NonFiniteArgument` (a :class:`~attopt.errors.SpecError` naming the argument and
  a :class:`~attopt.errors.NonFiniteError`);
* declared domains are checked before any arithmetic: ``positive`` (> 0), ``nonneg`` (>= 0),
  ``nonzero`` (scalars != 0, vectors along the last axis of non-zero length), ``within`` (closed intervals
  ``{name: (lo, hi)}``), else :class:`SpecError` naming the argument;
* declared shapes (``shapes={"M": "k n", "weights": "n"}``: integers fixed, names bound at
  their first use and equal everywhere, an argument passed as ``None`` not checked) before any
  arithmetic, else :class:`DimensionError` naming the argument;
* numpy's shape errors (broadcasting, indexing) inside become :class:`DimensionError` naming
  the function and the shapes of its array arguments; a singular matrix is a :class:`SpecError`;
* no Python warning escapes (numpy floating-point warnings are silenced inside), and a
  non-finite result is a :class:`~attopt.errors.NonFiniteError` unless the function documents
  non-finite outputs (``nonfinite_out=True``; ``"inf"``: ``inf`` documented, e.g. "not
  visible", NaN still refused).

Only the outermost checked call validates: checked functions calling each other internally (with
intermediate values they own) pay for and obey one check, at the public boundary.
"""
from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import threading

import numpy as np

from attopt.schema_base import excerpt
from attopt.errors import AttoptError, DimensionError, NonFiniteError, SpecError

__all__ = ["checked", "finite_result", "NonFiniteArgument"]


class NonFiniteArgument(SpecError, NonFiniteError):
    """A NaN or Inf argument: both a :class:`SpecError` naming the argument (``field``) and a
    :class:`NonFiniteError` (what ``measure()`` raises for non-finite inputs)."""

_STATE = threading.local()


def _numeric(v):
    """``v`` as a float array if it is numeric data (number, array, list of numbers)."""
    if isinstance(v, (bool, np.bool_, str, bytes)) or v is None:
        return None
    if isinstance(v, (int, float, np.integer, np.floating)):
        return np.asarray(v, dtype=float)
    if isinstance(v, np.ndarray):
        k = v.dtype.kind
        return v if k == "f" else (v.astype(float) if k in "iu" else None)
    if isinstance(v, (list, tuple)) and v:
        try:
            a = np.asarray(v)
        except (ValueError, TypeError):
            return None
        return a.astype(float) if a.dtype.kind in "fiu" else None
    return None


def _short(v) -> str:
    a = np.asarray(v)
    if a.ndim == 0:
        return f"{float(a):.6g}"
    return f"an array of shape {a.shape}"


def finite_result(x, what: str):
    """Raise :class:`NonFiniteError` if ``x`` (number, array, tuple/list/dict of them, or a
    dataclass of them) holds NaN or Inf; return ``x``."""
    if isinstance(x, np.ndarray):
        if x.dtype.kind in "fc" and not np.all(np.isfinite(x)):
            raise NonFiniteError(f"{what} is not finite")
    elif isinstance(x, (float, np.floating)):
        if not np.isfinite(x):
            raise NonFiniteError(f"{what} is not finite ({x})")
    elif isinstance(x, (tuple, list)):
        for v in x:
            finite_result(v, what)
    elif isinstance(x, dict):
        for v in x.values():
            finite_result(v, what)
    elif dataclasses.is_dataclass(x) and not isinstance(x, type) and not getattr(
            x, "_attopt_nonfinite_ok", False):
        for f in dataclasses.fields(x):
            finite_result(getattr(x, f.name), what)
    return x


def _no_nan(x, qual):
    if isinstance(x, (tuple, list)):
        for v in x:
            _no_nan(v, qual)
    elif isinstance(x, (np.ndarray, float, np.floating)) and np.any(np.isnan(x)):
        raise NonFiniteError(f"the result of {qual} is NaN")


def _check_shapes(qual, shapes, arrays):
    dims = {}
    for name, spec in shapes.items():
        if name not in arrays:
            continue
        shape = np.shape(arrays[name])
        want = spec.split()
        ok = len(shape) == len(want)
        for d, w in zip(shape, want) if ok else ():
            if w.isdigit():
                ok = d == int(w)
            else:
                ok = dims.setdefault(w, d) == d
            if not ok:
                break
        if not ok:
            bound = ", ".join(f"{k} = {v}" for k, v in dims.items())
            raise DimensionError(f"{qual}: must have shape ({', '.join(want)}"
                                 f"{',' if len(want) == 1 else ''})"
                                 f"{' with ' + bound if bound else ''}, got {shape}", field=name)


def checked(fn=None, *, positive=(), nonneg=(), nonzero=(), within=None, allow_inf=(),
            nonfinite_out=False, skip=(), shapes=None):
    """Decorator applying the contract of the module docstring to ``fn``.

    ``positive``, ``nonneg``, ``nonzero``, ``allow_inf``, ``skip``: argument names;
    ``within``: ``{name: (lo, hi)}``, inclusive; ``shapes``: ``{name: "k n"}`` (dimension
    names shared between arguments). ``skip`` arguments are not checked at all
    (e.g. data the function masks itself).
    """
    if fn is None:
        return functools.partial(checked, positive=positive, nonneg=nonneg, nonzero=nonzero,
                                 within=within, allow_inf=allow_inf,
                                 nonfinite_out=nonfinite_out, skip=skip, shapes=shapes)
    shapes = dict(shapes or {})
    sig = inspect.signature(fn)
    names = [p.name for p in sig.parameters.values()
             if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    star = next((p.name for p in sig.parameters.values() if p.kind is p.VAR_POSITIONAL), None)
    within = dict(within or {})
    positive, nonneg, nonzero = set(positive), set(nonneg), set(nonzero)
    allow_inf, skip = set(allow_inf), set(skip) | {"self", "cls"}
    qual = fn.__qualname__

    def arguments(args, kwargs):
        for i, v in enumerate(args):
            yield (names[i] if i < len(names) else f"{star or 'args'}[{i - len(names)}]"), v
        yield from kwargs.items()

    domain = positive | nonneg | nonzero | set(within)

    def _scalar_domain(v, name):
        if name in positive and not v > 0:
            raise SpecError(f"{qual}: must be positive, got {v:.6g}", field=name)
        if name in nonneg and v < 0:
            raise SpecError(f"{qual}: must be >= 0, got {v:.6g}", field=name)
        if name in within and not within[name][0] <= v <= within[name][1]:
            lo, hi = within[name]
            raise SpecError(f"{qual}: must be in [{lo:.6g}, {hi:.6g}], got {v:.6g}", field=name)
        if name in nonzero and v == 0:
            raise SpecError(f"{qual}: must be non-zero", field=name)

    def check(args, kwargs):
        arrays = {}
        for name, v in arguments(args, kwargs):
            if name in skip:
                continue
            tv = type(v)
            if tv is float or tv is int:
                # fast path: a plain number
                if not math.isfinite(v) and not (name in allow_inf and not math.isnan(v)):
                    raise NonFiniteArgument(f"{qual}: must be finite, got {v}", field=name)
                if name in domain:
                    _scalar_domain(v, name)
                if name in shapes:
                    arrays[name] = v
                continue
            a = _numeric(v)
            if a is None:
                if name in domain and v is not None:   # text or an object for a number
                    raise SpecError(f"{qual}: expected a number, got {excerpt(v, 40)}",
                                    field=name)
                continue
            arrays[name] = a
            if name in allow_inf:
                if np.isnan(a).any():
                    raise NonFiniteArgument(f"{qual}: must not be NaN", field=name)
            elif not np.isfinite(a).all():
                raise NonFiniteArgument(f"{qual}: must be finite, got {_short(v)}", field=name)
            if name not in domain:
                continue
            if name in positive and (a <= 0).any():
                raise SpecError(f"{qual}: must be positive, got {_short(v)}", field=name)
            if name in nonneg and (a < 0).any():
                raise SpecError(f"{qual}: must be >= 0, got {_short(v)}", field=name)
            if name in within:
                lo, hi = within[name]
                if (a < lo).any() or (a > hi).any():
                    raise SpecError(f"{qual}: must be in [{lo:.6g}, {hi:.6g}], got {_short(v)}",
                                    field=name)
            if name in nonzero:
                if np.any((a == 0) if a.ndim == 0 else (np.max(np.abs(a), axis=-1) == 0)):
                    raise SpecError(f"{qual}: must be non-zero" + (" (a direction)" if a.ndim
                                                                   else ""), field=name)
        if shapes:
            _check_shapes(qual, shapes, arrays)
        return arrays

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if getattr(_STATE, "inside", False):
            return fn(*args, **kwargs)
        arrays = check(args, kwargs)
        _STATE.inside = True
        old = np.seterr(all="ignore")
        try:
            out = fn(*args, **kwargs)
        except AttoptError:
            raise
        except np.linalg.LinAlgError as exc:
            raise SpecError(f"{qual}: {exc} (a singular or degenerate argument)") from None
        except (ValueError, IndexError) as exc:
            text = str(exc)
            if isinstance(exc, IndexError) or any(w in text for w in ("shape", "broadcast",
                                                                       "dimension", "size")):
                shapes = ", ".join(f"{k} {np.shape(v)}" for k, v in arrays.items()
                                   if np.ndim(v))
                raise DimensionError(f"{qual}: arguments of incompatible shapes"
                                     f"{' (' + shapes + ')' if shapes else ''}: "
                                     f"{text[:120]}") from None
            raise SpecError(f"{qual}: invalid arguments: {text[:160]}") from None
        except (OverflowError, ZeroDivisionError, FloatingPointError) as exc:
            raise NonFiniteError(f"{qual}: {exc}") from None
        finally:
            np.seterr(**old)
            _STATE.inside = False
        if nonfinite_out == "inf":
            _no_nan(out, qual)
        elif not nonfinite_out:
            finite_result(out, f"the result of {qual}")
        return out

    wrapper.__attopt_checked__ = True
    return wrapper

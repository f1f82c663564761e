"""Dispersions: draw one value of a field of the nominal YAML document from its distribution.

Every draw is applied to the raw document (a parsed YAML mapping) by dotted path, and the
document then goes through the nominal file's own loader, so every drawn run is validated exactly
like a hand-written file. Each dispersion draws from its own random stream, so adding or
removing one dispersion does not change what the others draw.

Distributions (keys in ``docs/campaign-schema.md``):

* ``normal``, ``uniform``, ``truncated_normal`` -- numbers and lists of numbers, element by
  element (``sigma`` etc. in the field's unit, ``*_fraction`` relative to the nominal value);
  ``uniform_integer`` for whole-number fields;
* ``random_rotation`` -- attitudes (``{quaternion: ...}``, ``{axis, angle_deg}``, a 4-list
  ``q_BN``: ``q = q_nom (x) dq(phi)``, ``phi`` in B), directions (3-lists, turned actively) and
  lists of directions (each its own misalignment, or one common rotation); ``phi`` is Gaussian
  with ``rms / sqrt(3)`` per axis, so ``E|phi|^2 = rms^2``;
* ``inertia`` -- principal moments and principal axes (never raw entries): the drawn matrix is
  always symmetric positive definite and obeys the triangle inequality (draws that break it are
  redrawn, i.e. the moments follow the stated distribution conditioned on being physical);
* ``failure`` -- Bernoulli per candidate with an optional uniform random onset time.

The drawn parameters come back as a flat mapping ``column suffix -> float`` for the results
table (``[i]`` per element, ``.Jxx``/``.moment[k]``/``.axes_angle_deg`` for an inertia,
``.angle_deg`` for a rotation, ``.failed``/``.onset_s`` for a failure).
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from attopt.campaign import schema as S
from attopt.campaign.paths import get_path, parse_path, set_path
from attopt.dynamics.quaternion import (check_unit_quaternion, quat_from_axis_angle, quat_mul,
                                        quat_rotate_to_inertial, quat_to_dcm)
from attopt.errors import SpecError
from attopt.sensors.base import small_rotation_quat

__all__ = ["Dispersion", "stream_key", "draw_inertia", "random_rotation_vector",
           "MAX_REDRAWS"]

MAX_REDRAWS = 1000
"""Redraws allowed for a physical inertia before the run fails (the dispersion is too wide)."""


def stream_key(path: str) -> int:
    """A stable 32-bit number of a dispersion path; its draws come from the random stream
    ``SeedSequence(seed, spawn_key=(run, stream_key(path)))``."""
    return int.from_bytes(hashlib.blake2b(path.encode("utf-8"), digest_size=4).digest(), "big")


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _numeric_array(value, field):
    """``value`` (number or rectangular nested list of numbers) as a float array."""
    def ok(v):
        return _is_number(v) or (isinstance(v, list) and v and all(ok(x) for x in v))
    if not ok(value):
        raise SpecError(f"the nominal value {value!r} is not a number or a list of numbers; "
                        "this distribution disperses numeric fields", field=field)
    try:
        a = np.array(value, dtype=float)
    except ValueError:
        raise SpecError("the nominal value is a ragged list", field=field) from None
    if a.dtype == object:
        raise SpecError("the nominal value is a ragged list", field=field)
    return a


def _param_like(value, field, nominal_shape, name):
    if value is None:
        return None
    try:
        a = np.array(value, dtype=float)
    except ValueError:   # a ragged list (the schema has checked every number is finite)
        raise SpecError("is a ragged list; give one number or one per element",
                        field=f"{field}.{name}") from None
    if a.shape != () and a.shape != nominal_shape:
        raise SpecError(f"'{name}' has shape {list(a.shape)} but the field has shape "
                        f"{list(nominal_shape)}; give one number or one per element",
                        field=f"{field}.{name}")
    return np.broadcast_to(a, nominal_shape)


def _element_params(a: np.ndarray) -> dict:
    if a.ndim == 0:
        return {"": float(a)}
    return {"".join(f"[{i}]" for i in idx): float(a[idx]) for idx in np.ndindex(a.shape)}


def _to_yaml(a: np.ndarray):
    return float(a) if a.ndim == 0 else a.tolist()


def random_rotation_vector(rng: np.random.Generator, rms_rad: float, size=None) -> np.ndarray:
    """Rotation vector(s) (rad) with independent Gaussian components of standard deviation
    ``rms_rad / sqrt(3)``: the rotation angle has RMS ``rms_rad``."""
    shape = (3,) if size is None else (size, 3)
    return rng.standard_normal(shape) * (rms_rad / math.sqrt(3.0))


def _principal(J: np.ndarray):
    """Principal moments and axes of J, ordered so that axis k is the one closest to body axis
    k (for a diagonal J: the diagonal itself, axes the identity)."""
    if np.all(J == np.diag(np.diag(J))):
        return np.diag(J).copy(), np.eye(3)
    m, V = np.linalg.eigh(J)
    best, best_score = None, -1.0
    for perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        score = sum(abs(V[k, perm[k]]) for k in range(3))
        if score > best_score:
            best, best_score = perm, score
    V = V[:, best]
    m = m[list(best)]
    V = V * np.where(np.diag(V) < 0, -1.0, 1.0)        # axis k points along +body axis k
    if np.linalg.det(V) < 0:
        V[:, 2] = -V[:, 2]
    return m, V


PHYSICAL_RTOL = 1e-9
"""Relative tolerance of the triangle inequality, that of :class:`RigidBodySpec` (a flat plate,
``I1 + I2 = I3``, is physical; rounding must not make it otherwise)."""


def _physical(m) -> bool:
    m = np.asarray(m, float)
    k = 1 - PHYSICAL_RTOL
    return bool(np.all(m > 0) and m[0] + m[1] >= m[2] * k and m[1] + m[2] >= m[0] * k
                and m[0] + m[2] >= m[1] * k)


def draw_inertia(J_nominal, model: S.InertiaModel, rng: np.random.Generator):
    """A physical inertia (kg m^2, B) drawn about ``J_nominal`` (3x3 or 3 principal moments);
    returns ``(J, moments, rotation_vector_rad)``. Moments are dispersed about the nominal
    principal moments and their axes turned by a random rotation; a draw that is not positive or
    breaks the triangle inequality is redrawn (at most :data:`MAX_REDRAWS` times, then a
    :class:`SpecError`)."""
    J0 = np.asarray(J_nominal, dtype=float)
    if J0.shape == (3,):
        J0 = np.diag(J0)
    m0, V = _principal(0.5 * (J0 + J0.T))
    sig = absolute = None
    uniform = False
    if model.moments_sigma_fraction is not None:
        sig, absolute = np.broadcast_to(np.asarray(model.moments_sigma_fraction, float), 3), False
    elif model.moments_sigma_kg_m2 is not None:
        sig, absolute = np.broadcast_to(np.asarray(model.moments_sigma_kg_m2, float), 3), True
    elif model.moments_half_width_fraction is not None:
        sig, absolute, uniform = (np.broadcast_to(
            np.asarray(model.moments_half_width_fraction, float), 3), False, True)
    elif model.moments_half_width_kg_m2 is not None:
        sig, absolute, uniform = (np.broadcast_to(
            np.asarray(model.moments_half_width_kg_m2, float), 3), True, True)
    rms = (model.axes_rms_rad if model.axes_rms_rad is not None
           else math.radians(model.axes_rms_deg) if model.axes_rms_deg is not None else 0.0)
    for _ in range(MAX_REDRAWS):
        if sig is None:
            m = m0.copy()
        else:
            if uniform:
                z = rng.uniform(-1.0, 1.0, 3)
            elif model.truncate_sigmas is not None:
                c = model.truncate_sigmas
                z = ndtri(ndtr(-c) + rng.uniform(0.0, 1.0, 3) * (ndtr(c) - ndtr(-c)))
            else:
                z = rng.standard_normal(3)
            m = m0 + sig * z if absolute else m0 * (1.0 + sig * z)
        phi = random_rotation_vector(rng, rms) if rms > 0 else np.zeros(3)
        if _physical(m):
            break
    else:
        raise SpecError(f"no physical inertia in {MAX_REDRAWS} draws (positive moments obeying "
                        "the triangle inequality); the moment dispersion is too wide")
    R = quat_to_dcm(small_rotation_quat(phi)).T       # active rotation of the principal axes
    W = R @ V
    J = W @ np.diag(m) @ W.T
    return 0.5 * (J + J.T), m, phi


@dataclass(frozen=True)
class Dispersion:
    """One field of the nominal document and its distribution (validated against the nominal
    value by :meth:`check`)."""

    path: str
    model: object

    @property
    def parts(self) -> tuple:
        return parse_path(self.path, field=self.field)

    @property
    def field(self) -> str:
        return f"dispersions.{self.path}"

    @property
    def key(self) -> int:
        return stream_key(self.path)

    # ---- validation at load time ------------------------------------------------------------
    def check(self, doc) -> None:
        """Check that the distribution fits the nominal value (kind, shape, positivity...);
        :class:`SpecError` on ``dispersions.<path>`` otherwise."""
        m, f = self.model, self.field
        parts = self.parts
        value = get_path(doc, parts, field=f)
        leaf = next((p for p in reversed(parts) if isinstance(p, str)), "")
        if leaf == "inertia_kg_m2" and not isinstance(m, S.InertiaModel):
            raise SpecError("an inertia is dispersed with type: inertia (principal moments and "
                            "axes), never entry by entry: raw entries break symmetry, positive "
                            "definiteness or the triangle inequality", field=f)
        if isinstance(m, (S.NormalModel, S.UniformModel, S.TruncatedNormalModel)):
            a = _numeric_array(value, f)
            for name in ("sigma", "sigma_fraction", "low", "high", "half_width",
                         "half_width_fraction"):
                p = _param_like(getattr(m, name, None), f, a.shape, name)
                if p is not None and name in ("sigma", "sigma_fraction", "half_width",
                                              "half_width_fraction") and np.any(p < 0):
                    raise SpecError("must not be negative", field=f"{f}.{name}")
            lo = _param_like(getattr(m, "low", None), f, a.shape, "low")
            hi = _param_like(getattr(m, "high", None), f, a.shape, "high")
            if lo is not None and hi is not None and np.any(hi < lo):
                raise SpecError("high must not be below low", field=f"{f}.high")
            if isinstance(m, S.TruncatedNormalModel):
                if lo is not None and np.any(lo > a) or hi is not None and np.any(hi < a):
                    raise SpecError("the truncation interval [low, high] must contain the "
                                    "nominal value", field=f)
        elif isinstance(m, S.UniformIntegerModel):
            if not (_is_number(value) and isinstance(value, int)):
                raise SpecError(f"uniform_integer disperses a whole-number field; the nominal "
                                f"value is {value!r}", field=f)
        elif isinstance(m, S.RandomRotationModel):
            _rotation_target(value, f)
        elif isinstance(m, S.InertiaModel):
            a = _numeric_array(value, f)
            if a.shape not in ((3,), (3, 3)):
                raise SpecError(f"an inertia is a 3x3 matrix or 3 principal moments, the nominal "
                                f"value has shape {list(a.shape)}", field=f)
            for name in ("moments_sigma_fraction", "moments_sigma_kg_m2",
                         "moments_half_width_fraction", "moments_half_width_kg_m2"):
                p = _param_like(getattr(m, name), f, (3,), name)
                if p is not None and np.any(p < 0):
                    raise SpecError("must not be negative", field=f"{f}.{name}")
            J = a if a.shape == (3, 3) else np.diag(a)
            if np.max(np.abs(J - J.T)) > 1e-9 * np.max(np.abs(J)) or not _physical(
                    np.linalg.eigvalsh(0.5 * (J + J.T))):
                raise SpecError("the nominal inertia is not a physical one (symmetric, positive "
                                "definite, triangle inequality)", field=f)
        elif isinstance(m, S.FailureModel):
            if (m.items is not None or m.append is not None) and not isinstance(value, list):
                raise SpecError(f"failure with items or append writes a list; the nominal "
                                f"value is {value!r}, not a list (write e.g. 'faults: []' in "
                                "the nominal file)", field=f)
            if m.items is not None and m.append is None and not all(
                    isinstance(v, int) and not isinstance(v, bool) for v in value):
                raise SpecError("failure with items fills a list of indices; the nominal list "
                                "holds other things", field=f)
            if m.onset_field is not None:
                op = parse_path(m.onset_field, field=f"{f}.onset_field")
                ov = get_path(doc, op, field=f"{f}.onset_field")
                if not _is_number(ov):
                    raise SpecError(f"onset_field must name a number (a time, s); it holds "
                                    f"{ov!r}", field=f"{f}.onset_field")

    # ---- drawing -----------------------------------------------------------------------------
    def apply(self, doc, rng: np.random.Generator) -> dict:
        """Draw and write this field into ``doc`` (modified in place); returns the drawn
        parameters ``{column suffix: float}``."""
        m, f, parts = self.model, self.field, self.parts
        value = get_path(doc, parts, field=f)
        if isinstance(m, (S.NormalModel, S.UniformModel, S.TruncatedNormalModel)):
            a = _numeric_array(value, f)
            x = _draw_scalarwise(m, a, rng, f)
            set_path(doc, parts, _to_yaml(x), field=f, copy_doc=False)
            return _element_params(x)
        if isinstance(m, S.UniformIntegerModel):
            x = int(rng.integers(m.low, m.high, endpoint=True))
            set_path(doc, parts, x, field=f, copy_doc=False)
            return {"": float(x)}
        if isinstance(m, S.RandomRotationModel):
            return self._rotate(doc, value, rng)
        if isinstance(m, S.InertiaModel):
            J, mom, phi = draw_inertia(_numeric_array(value, f), m, rng)
            set_path(doc, parts, J.tolist(), field=f, copy_doc=False)
            out = {f".moment[{k}]": float(mom[k]) for k in range(3)}
            names = ("x", "y", "z")
            for i in range(3):
                for j in range(i, 3):
                    out[f".J{names[i]}{names[j]}"] = float(J[i, j])
            out[".axes_angle_deg"] = math.degrees(float(np.linalg.norm(phi)))
            return out
        if isinstance(m, S.FailureModel):
            return self._fail(doc, value, rng)
        raise SpecError(f"unsupported distribution {type(m).__name__}", field=f)  # pragma: no cover

    def _rotate(self, doc, value, rng):
        m, f, parts = self.model, self.field, self.parts
        rms = m.rms_rad if m.rms_rad is not None else math.radians(m.rms_deg)
        kind = _rotation_target(value, f)
        if kind == "vectors" and not m.common:
            v = np.asarray(value, float)
            phis = random_rotation_vector(rng, rms, size=len(v))
            out = quat_rotate_to_inertial(small_rotation_quat(phis), v)
            set_path(doc, parts, out.tolist(), field=f, copy_doc=False)
            return {f"[{k}].angle_deg": math.degrees(float(np.linalg.norm(p)))
                    for k, p in enumerate(phis)}
        phi = random_rotation_vector(rng, rms)
        dq = small_rotation_quat(phi)
        if kind == "attitude_map":
            q = _attitude_quaternion(value, f)
            new = {"quaternion": quat_mul(q, dq).tolist()}
        elif kind == "quaternion":
            q = check_unit_quaternion(np.asarray(value, float), tol=1e-3, field=f)
            new = quat_mul(q, dq).tolist()
        else:                                  # vector or common rotation of vectors
            new = quat_rotate_to_inertial(dq, np.asarray(value, float)).tolist()
        set_path(doc, parts, new, field=f, copy_doc=False)
        out = {".angle_deg": math.degrees(float(np.linalg.norm(phi)))}
        out.update({f".rotvec_deg[{k}]": math.degrees(float(phi[k])) for k in range(3)})
        return out

    def _fail(self, doc, value, rng):
        m, f, parts = self.model, self.field, self.parts
        out = {}
        if m.append is not None:
            items = m.items if m.items is not None else [None]
            hit = rng.uniform(0.0, 1.0, len(items)) < m.probability
            onsets = (rng.uniform(m.onset_low_s, m.onset_high_s, len(items))
                      if m.onset_low_s is not None else [None] * len(items))
            new = list(value)
            for it, h, t in zip(items, hit, onsets):
                tag = "" if it is None else f"[{it}]"
                if h:
                    entry = dict(m.append)
                    if it is not None:
                        entry[m.item_key] = it
                    if t is not None:
                        entry[m.onset_key] = float(t)
                    new.append(entry)
                out[f".failed{tag}"] = float(h)
                if t is not None:
                    out[f".onset_s{tag}"] = float(t) if h else float("nan")
            set_path(doc, parts, new, field=f, copy_doc=False)
            return out
        if m.items is not None:
            hit = rng.uniform(0.0, 1.0, len(m.items)) < m.probability
            failed = sorted(set(value) | {it for it, h in zip(m.items, hit) if h})
            set_path(doc, parts, failed, field=f, copy_doc=False)
            out.update({f".failed[{it}]": float(h) for it, h in zip(m.items, hit)})
            any_hit = bool(np.any(hit))
        else:
            any_hit = bool(rng.uniform(0.0, 1.0) < m.probability)
            if any_hit:
                set_path(doc, parts, m.set_to, field=f, copy_doc=False)
            out[".failed"] = float(any_hit)
        if m.onset_field is not None:
            onset = float(rng.uniform(m.onset_low_s, m.onset_high_s))
            if any_hit:
                set_path(doc, parse_path(m.onset_field), onset, field=f"{f}.onset_field",
                         copy_doc=False)
            out[".onset_s"] = onset if any_hit else float("nan")
        return out


def has_int(v) -> bool:
    """All numbers of ``v`` are Python ints (an integer-looking nominal value)."""
    return _has_int(v)


def _has_int(v) -> bool:
    if isinstance(v, list):
        return all(_has_int(x) for x in v)
    return isinstance(v, int) and not isinstance(v, bool)


def _rotation_target(value, field) -> str:
    if isinstance(value, dict):
        if "quaternion" in value or "axis" in value:
            return "attitude_map"
        raise SpecError("random_rotation applies to an attitude ({quaternion: ...} or {axis, "
                        "angle_deg}), a quaternion [q1, q2, q3, q4], a direction [x, y, z] or a "
                        "list of directions", field=field)
    if isinstance(value, list) and value and all(_is_number(x) for x in value):
        if len(value) == 4:
            return "quaternion"
        if len(value) == 3:
            return "vector"
    if (isinstance(value, list) and value and all(
            isinstance(r, list) and len(r) == 3 and all(_is_number(x) for x in r)
            for r in value)):
        return "vectors"
    raise SpecError(f"random_rotation applies to an attitude, a quaternion (4 numbers), a "
                    f"direction (3 numbers) or a list of directions; the nominal value is "
                    f"{value!r}", field=field)


def _attitude_quaternion(value: dict, field) -> np.ndarray:
    if "quaternion" in value:
        return check_unit_quaternion(np.asarray(value["quaternion"], float), tol=1e-3,
                                     field=f"{field}.quaternion")
    angle = (math.radians(value["angle_deg"]) if "angle_deg" in value
             else value.get("angle_rad"))
    if angle is None or not _is_number(angle):
        raise SpecError("an axis-angle attitude needs angle_deg or angle_rad", field=field)
    return quat_from_axis_angle(np.asarray(value["axis"], float), angle)


def _draw_scalarwise(m, a: np.ndarray, rng, f) -> np.ndarray:
    shape = a.shape

    def arr(name):
        return _param_like(getattr(m, name, None), f, shape, name)

    if isinstance(m, S.NormalModel):
        z = rng.standard_normal(shape)
        return a + arr("sigma") * z if m.sigma is not None else a * (1 + arr("sigma_fraction") * z)
    if isinstance(m, S.UniformModel):
        u = rng.uniform(0.0, 1.0, shape)
        if m.low is not None:
            lo, hi = arr("low"), arr("high")
        else:
            w = arr("half_width") if m.half_width is not None else \
                np.abs(a) * arr("half_width_fraction")
            lo, hi = a - w, a + w
        return lo + (hi - lo) * u
    # truncated normal by inverse CDF (one uniform per element: stream-stable)
    sigma = arr("sigma") if m.sigma is not None else np.abs(a) * arr("sigma_fraction")
    safe = np.where(sigma > 0, sigma, 1.0)
    zlo = np.full(shape, -np.inf)
    zhi = np.full(shape, np.inf)
    if m.truncate_sigmas is not None:
        zlo[...] = -m.truncate_sigmas
        zhi[...] = m.truncate_sigmas
    if m.low is not None:
        zlo = np.maximum(zlo, (arr("low") - a) / safe)
    if m.high is not None:
        zhi = np.minimum(zhi, (arr("high") - a) / safe)
    u = rng.uniform(0.0, 1.0, shape)
    plo, phi = ndtr(zlo), ndtr(zhi)
    z = ndtri(plo + u * (phi - plo))
    z = np.clip(z, zlo, zhi)
    return np.where(sigma > 0, a + sigma * z, a)

"""Load slew problems from YAML into validated :class:`~attopt.problem.spec.SlewProblem` objects.

Every error is a :class:`~attopt.errors.SpecError` whose text names the file, the field (dotted
path, e.g. ``constraints.keep_out[0].half_angle_deg``) and what was expected; unknown keys get a
"did you mean" suggestion, and a bare angle or rate key is told which unit-carrying keys exist.
"""
from __future__ import annotations

import difflib
import re
import typing
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ValidationError

from attopt.actuators.body_torque import BodyTorqueSpec
from attopt.actuators.cmg import CMGArraySpec
from attopt.actuators.magnetorquers import MagnetorquerArraySpec
from attopt.actuators.thrusters import ThrusterArraySpec
from attopt.actuators.wheels import WheelArraySpec
from attopt.dynamics.quaternion import check_unit_quaternion
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.environment.orbit import R_EARTH, KeplerOrbit
from attopt.errors import SpecError
from attopt.problem import schema as S
from attopt.problem.spec import (ActuatorSet, Attitude, BoundaryCondition, Cone, ConeKind, Environment, Method,
                                 Objective, ObjectiveKind, RateLimit, SlewProblem, SolverOptions)
from attopt.problem.yaml_io import read_yaml
from attopt.schema_base import NUMBER_ERROR, excerpt

__all__ = ["load_problem", "problem_from_dict", "QUATERNION_TOLERANCE", "format_validation_error",
           "validate_file_model", "yaml_field", "relocated"]

QUATERNION_TOLERANCE = 1e-3
"""A YAML quaternion whose norm is within this of 1 is normalised; a larger error is refused."""


_ACTUATOR_TAGS = tuple(S.ACTUATOR_MODELS)
_ACTUATOR_TYPES = ", ".join(_ACTUATOR_TAGS)


def _loc_to_path(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _model_for(root: type, loc) -> type | None:
    """The pydantic model class reached by following ``loc`` from ``root`` (or None)."""
    cls = root
    for part in loc:
        if isinstance(part, int) or cls is None:
            continue
        if not (isinstance(cls, type) and issubclass(cls, BaseModel)):
            return None
        f = cls.model_fields.get(part)
        if f is None:
            # a discriminator tag in the location (e.g. 'body_torque'): pick that variant
            continue
        cls = _unwrap(f.annotation)
    return cls if isinstance(cls, type) and issubclass(cls, BaseModel) else None


def _unwrap(tp):
    args = typing.get_args(tp)
    origin = typing.get_origin(tp)
    if origin is typing.Annotated:
        return _unwrap(args[0])
    if origin in (list, typing.List):
        return _unwrap(args[0])
    if origin is typing.Union:
        models = [_unwrap(a) for a in args if a is not type(None)]
        models = [m for m in models if isinstance(m, type) and issubclass(m, BaseModel)]
        return models[0] if len(models) == 1 else (models or [None])[0]
    return tp


def _variant(loc, root):
    # for discriminated unions pydantic puts the tag in loc; map it to the model class
    for part in loc:
        if isinstance(part, str) and part in S.ACTUATOR_MODELS:
            return S.ACTUATOR_MODELS[part]
    return None


def _unknown_key_message(key, allowed):
    unit_keys = [a for a in allowed if a.startswith(f"{key}_")]
    if unit_keys:
        return (f"'{key}' has no unit; write one of {', '.join(repr(k) for k in unit_keys)} "
                "(a bare number is never taken as degrees)")
    near = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
    hint = f"; did you mean '{near[0]}'?" if near else ""
    return f"unknown key {excerpt(key)}{hint} (allowed: {_clip(', '.join(allowed), 120)})"


def format_validation_error(err: ValidationError, root: type, source: str) -> SpecError:
    """One short, one-line SpecError for what pydantic found: the problem with its YAML field
    path, or the first two of several (and how many more); values are quoted as excerpts."""
    lines = []
    first_field = None
    for e in err.errors():
        loc = tuple(e["loc"])
        clean = tuple(p for p in loc if not (isinstance(p, str) and (p in _ACTUATOR_TAGS
                                                                      or "[" in p)))
        if e["type"] == "extra_forbidden":
            parent = _variant(loc, root) or _model_for(root, loc[:-1])
            allowed = list(parent.model_fields) if parent else []
            msg = _unknown_key_message(loc[-1], allowed)
            field = _loc_to_path(clean[:-1]) or "<top level>"
        elif e["type"] == NUMBER_ERROR:
            msg = e["ctx"]["detail"]
            field = _loc_to_path(clean + (e["ctx"]["key"],))
        elif e["type"] == "missing":
            msg = f"required key '{loc[-1]}' is missing"
            field = _loc_to_path(clean[:-1]) or "<top level>"
        else:
            field = _loc_to_path(clean) or "<top level>"
            text = e["msg"].removeprefix("Value error, ")
            if e["type"] in ("model_type", "dict_type"):   # pydantic's wording is long
                text = "expected a mapping of keys"
            got = e.get("input")
            msg = text if e["type"] == "value_error" else f"{text} (got {excerpt(got)})"
            if e["type"] == "union_tag_invalid":   # the union's own tags (actuators, sensors)
                tag = got.get("type") if isinstance(got, dict) else got
                expected = (e.get("ctx") or {}).get("expected_tags") or _ACTUATOR_TYPES
                what = ("actuator" if "actuators" in field else
                        "sensor" if "sensors" in field else "entry")
                msg = f"unknown {what} type {excerpt(tag)}; expected one of: {expected}"
        first_field = first_field or field
        lines.append((field, msg))
    # a misspelt required key shows up twice ("unknown key 'duraton_s'; did you mean
    # 'duration_s'?" and "required key 'duration_s' is missing"): keep the suggestion only
    suggested = {(f, m.split("did you mean '", 1)[1].split("'", 1)[0]) for f, m in lines
                 if "did you mean '" in m}
    lines = [(f, m) for f, m in lines
             if not any(m == f"required key '{k}' is missing" and f == sf for sf, k in suggested)]
    if len(lines) == 1:
        return SpecError(lines[0][1], field=lines[0][0], source=source)
    shown = "; ".join(f"field '{f}': {_clip(m, 90)}" for f, m in lines[:2])
    more = f" (and {len(lines) - 2} more)" if len(lines) > 2 else ""
    return SpecError(f"{len(lines)} problems: {shown}{more}", source=source)


def _clip(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


class _At:
    """Context manager adding a field prefix to SpecErrors raised inside."""

    def __init__(self, field, replace=False):
        self.field = field
        self.replace = replace

    def __enter__(self):
        return self

    def __exit__(self, et, ev, tb):
        if isinstance(ev, SpecError):
            if self.replace:
                raise type(ev)(ev.message, field=self.field, source=ev.source) from None
            raise ev.located(field_prefix=self.field) from None
        return False


def _attitude(m: S.AttitudeModel) -> Attitude:
    if m.quaternion is not None:
        with _At("quaternion", replace=True):
            return Attitude(check_unit_quaternion(m.quaternion, tol=QUATERNION_TOLERANCE,
                                                  field=None))
    angle = np.radians(m.angle_deg) if m.angle_deg is not None else m.angle_rad
    with _At("axis", replace=True):
        return Attitude.from_axis_angle(m.axis, angle)


def _end(m: S.EndModel) -> BoundaryCondition:
    with _At("attitude"):
        att = _attitude(m.attitude)
    rate = np.zeros(3)
    if m.rate_rad_s is not None:
        rate = np.array(m.rate_rad_s)
    elif m.rate_deg_s is not None:
        rate = np.radians(m.rate_deg_s)
    states = {}
    if m.wheel_momentum_Nms is not None:
        states["h_w"] = m.wheel_momentum_Nms
    if m.gimbal_angles_rad is not None:
        states["delta"] = m.gimbal_angles_rad
    elif m.gimbal_angles_deg is not None:
        states["delta"] = np.radians(m.gimbal_angles_deg)
    return BoundaryCondition(att, rate, states)


# THE mapping from the field names of the spec objects (SI, internal) to the YAML key the user
# wrote, for every error raised while the specs are built. A tuple lists the alternative keys
# (units) of one quantity: the one present in the user's mapping is named.
_SPEC_TO_YAML = {
    # rigid body, boundary conditions
    "rate": ("rate_rad_s", "rate_deg_s"),
    "h_w": "wheel_momentum_Nms", "delta": ("gimbal_angles_rad", "gimbal_angles_deg"),
    # actuators
    "elevation_rad": "pyramid_elevation_deg", "spin_inertia_kg_m2": "spin_inertia_kg_m2",
    "saturation_speed_rad_s": ("saturation_speed_rad_s", "saturation_speed_rpm"),
    "knee_speed_rad_s": ("knee_speed_rad_s", "knee_speed_rpm"), "beta_rad": "skew_angle_deg",
    "max_gimbal_rate_rad_s": ("max_gimbal_rate_rad_s", "max_gimbal_rate_deg_s"),
    "index": "failed", "positions_m/directions_B": "positions_m",
    # cones and rate limits
    "half_angle": ("half_angle_deg", "half_angle_rad"),
    "max_rate": ("max_rate_rad_s", "max_rate_deg_s"),
    "max_rate_norm": ("max_rate_norm_rad_s", "max_rate_norm_deg_s"),
    # orbit (KeplerOrbit fields, raised under 'environment' in problems, 'orbit' in scenarios)
    "a_m": ("orbit.altitude_km", "orbit.semi_major_axis_km", "altitude_km"),
    "e": "orbit.eccentricity", "i_rad": ("orbit.inclination_deg", "inclination_deg"),
    "raan_rad": ("orbit.raan_deg", "raan_deg"),
    "argp_rad": ("orbit.arg_perigee_deg", "arg_latitude_deg"),
    "M0_rad": ("orbit.mean_anomaly_deg", "arg_latitude_deg"),
    # scenario sensors and estimator (spec field in SI -> the unit-carrying key)
    "fov_half_angle_rad": "fov_half_angle_deg", "sigma_cross_rad": "sigma_cross_arcsec",
    "sigma_roll_rad": "sigma_roll_arcsec", "sun_exclusion_rad": "sun_exclusion_deg",
    "earth_exclusion_rad": "earth_exclusion_deg", "max_rate_rad_s": "max_rate_deg_s",
    "sigma_centroid_m": "sigma_centroid_um", "focal_length_m": "focal_length_mm",
    "min_stars": "max_stars", "cell_tilt_rad": "cell_tilt_deg", "sigma_T": "sigma_nT",
    "bias_T": "bias_nT", "bias0_rad_s": "bias_deg_h", "sigma0_att_rad": "sigma0_att_deg",
    "sigma0_bias_rad_s": "sigma0_bias_deg_h", "mounting": "boresight_B",
}
# spec fields whose YAML key lives elsewhere in the file
_SPEC_TO_YAML_ABSOLUTE = {"gimbal_angles_rad": ("initial.gimbal_angles_rad",
                                                 "initial.gimbal_angles_deg"),
                          "sigma_arw_rad_sqrt_s": "sensors.gyro.arw_rad_sqrt_s",
                          "sigma_rrw_rad_s_sqrt_s": "sensors.gyro.rrw_rad_s_sqrt_s"}

_PATH_PART = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _parts(path: str) -> list:
    return [name if name else int(idx) for name, idx in _PATH_PART.findall(path)]


def _lookup(data, parts):
    for p in parts:
        if isinstance(p, int):
            data = data[p] if isinstance(data, list) and -len(data) <= p < len(data) else None
        else:
            data = data.get(p) if isinstance(data, dict) else None
    return data


def _join(parts) -> str:
    return _loc_to_path(tuple(parts))


MAX_MESSAGE = 200
"""Longest message text of a file error (the value excerpts of spec errors are clipped)."""


def relocated(err: SpecError, data, source: str) -> SpecError:
    """``err`` raised while building specs from the document ``data``, re-addressed for the
    user: its field mapped to the YAML key (:func:`yaml_field`), the file named, and its message
    clipped to :data:`MAX_MESSAGE` characters (spec errors may quote whole arrays)."""
    return type(err)(_clip(" ".join(err.message.split()), MAX_MESSAGE),
                     field=yaml_field(err.field, data), source=source)


def yaml_field(field: str | None, data) -> str | None:
    """The YAML path the user wrote for an internal spec ``field`` (dotted, e.g.
    ``environment.i_rad`` -> ``environment.orbit.inclination_deg``); ``data`` is the parsed
    document, used to pick the unit alternative that is present. Paths already in YAML terms
    are returned unchanged."""
    if not field:
        return field
    if field.endswith(".<top level>"):  # a nested document's top level is its key here
        field = field[: -len(".<top level>")]
    parts = _parts(field)
    if not parts or isinstance(parts[-1], int):
        return field
    head, leaf = parts[:-1], parts[-1]
    if leaf in _SPEC_TO_YAML_ABSOLUTE and _lookup(data, parts) is None:
        head, target = [], _SPEC_TO_YAML_ABSOLUTE[leaf]
    elif leaf in _SPEC_TO_YAML and _lookup(data, parts) is None:
        target = _SPEC_TO_YAML[leaf]
    else:
        return field
    options = target if isinstance(target, tuple) else (target,)
    for opt in options:
        cand = head + _parts(opt)
        if _lookup(data, cand) is not None:
            return _join(cand)
    return _join(head + _parts(options[0]))


def _cone(m: S.ConeModel, kind: ConeKind) -> Cone:
    half = np.radians(m.half_angle_deg) if m.half_angle_deg is not None else m.half_angle_rad
    return Cone(m.name, kind, m.boresight_B, m.direction_N, float(half))


def _rpm(rad_s, rpm):
    if rad_s is not None:
        return rad_s
    return None if rpm is None else np.asarray(rpm, dtype=float) * (2 * np.pi / 60)


def _columns(vectors):
    return None if vectors is None else np.asarray(vectors, dtype=float).T


def _actuator(m, initial: BoundaryCondition | None = None) -> ActuatorSet:
    if isinstance(m, S.BodyTorqueModel):
        return ActuatorSet(BodyTorqueSpec(m.max_torque_Nm, m.max_norm_Nm))
    if isinstance(m, S.WheelsModel):
        kw = dict(spin_inertia_kg_m2=m.spin_inertia_kg_m2, max_torque_Nm=m.max_torque_Nm,
                  max_momentum_Nms=m.max_momentum_Nms,
                  saturation_speed_rad_s=_rpm(m.saturation_speed_rad_s, m.saturation_speed_rpm),
                  knee_speed_rad_s=_rpm(m.knee_speed_rad_s, m.knee_speed_rpm),
                  viscous_friction_Nms=m.viscous_friction_Nms,
                  coulomb_friction_Nm=m.coulomb_friction_Nm,
                  coulomb_smoothing_rad_s=m.coulomb_smoothing_rad_s,
                  bias_momentum_Nms=m.bias_momentum_Nms)
        if m.preset == "pyramid4":
            spec = WheelArraySpec.pyramid4(
                **({} if m.pyramid_elevation_deg is None
                   else {"elevation_rad": np.radians(m.pyramid_elevation_deg)}), **kw)
        elif m.preset is not None:
            spec = getattr(WheelArraySpec, m.preset)(**kw)
        else:
            spec = WheelArraySpec(axes_B=_columns(m.axes_B), **kw)
        for k, i in enumerate(sorted(m.failed, reverse=True)):
            with _At(f"failed[{k}]", replace=True):
                spec = spec.without(i)
        return ActuatorSet(spec)
    if isinstance(m, S.CMGModel):
        rate = m.max_gimbal_rate_rad_s if m.max_gimbal_rate_rad_s is not None else np.radians(
            m.max_gimbal_rate_deg_s)
        delta0 = None if initial is None else initial.actuator_states.get("delta")
        extra = {} if delta0 is None else {"gimbal_angles_rad": np.asarray(delta0)}
        if m.preset == "pyramid4":
            kw = {} if m.skew_angle_deg is None else {"beta_rad": np.radians(m.skew_angle_deg)}
            spec = CMGArraySpec.pyramid4(rotor_momentum_Nms=m.rotor_momentum_Nms,
                                         max_gimbal_rate_rad_s=rate, **kw, **extra)
        else:
            spec = CMGArraySpec(_columns(m.gimbal_axes_B), _columns(m.spin_axes_B),
                                m.rotor_momentum_Nms, rate, **extra)
        opts = {} if m.min_singularity is None else {"min_singularity": m.min_singularity}
        return ActuatorSet(spec, opts)
    if isinstance(m, S.MagnetorquersModel):
        return ActuatorSet(MagnetorquerArraySpec(m.max_dipole_Am2, _columns(m.axes_B)))
    if isinstance(m, S.ThrustersModel):
        kw = dict(max_thrust_N=m.max_thrust_N, isp_s=m.isp_s,
                  min_impulse_bit_Ns=m.min_impulse_bit_Ns)
        if m.com_m is not None:
            kw["com_m"] = m.com_m
        if m.preset == "couples12":
            return ActuatorSet(ThrusterArraySpec.couples12(m.arm_m, **kw))
        return ActuatorSet(ThrusterArraySpec(_columns(m.positions_m), _columns(m.directions_B),
                                           **kw))
    raise SpecError(f"unsupported actuator {type(m).__name__}")  # pragma: no cover


def _orbit(m: S.OrbitModel) -> KeplerOrbit:
    if m.altitude_km is not None and m.altitude_km <= 0:
        raise SpecError(f"altitude must be above the surface (km > 0), got {m.altitude_km}",
                        field="orbit.altitude_km")
    a = R_EARTH + 1e3 * m.altitude_km if m.altitude_km is not None else 1e3 * m.semi_major_axis_km
    return KeplerOrbit(a_m=a, e=m.eccentricity, i_rad=np.radians(m.inclination_deg),
                       raan_rad=np.radians(m.raan_deg), argp_rad=np.radians(m.arg_perigee_deg),
                       M0_rad=np.radians(m.mean_anomaly_deg))


def _rate_limit(c: S.ConstraintsModel):
    per_axis = c.max_rate_rad_s if c.max_rate_rad_s is not None else (
        None if c.max_rate_deg_s is None else np.radians(c.max_rate_deg_s))
    norm = c.max_rate_norm_rad_s if c.max_rate_norm_rad_s is not None else (
        None if c.max_rate_norm_deg_s is None else float(np.radians(c.max_rate_norm_deg_s)))
    if per_axis is None and norm is None:
        return None
    return RateLimit(per_axis, norm)


def validate_file_model(model: type, data, source: str):
    """Validate a parsed YAML document against a pydantic file model; every failure is one
    :class:`SpecError` naming the file and fields (shared by all attopt file formats)."""
    if not isinstance(data, dict):
        raise SpecError(f"the top level must be a mapping of keys, got {type(data).__name__}",
                        source=source)
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise format_validation_error(err, model, source) from None


def problem_from_dict(data, source: str = "<dict>") -> SlewProblem:
    """Build a :class:`SlewProblem` from a parsed YAML mapping (see ``docs/problem-schema.md``)."""
    m = validate_file_model(S.ProblemFile, data, source)
    try:
        with _At("spacecraft.inertia_kg_m2", replace=True):
            body = RigidBodySpec(np.array(m.spacecraft.inertia_kg_m2, dtype=float))
        with _At("initial"):
            initial = _end(m.initial)
        acts = []
        for i, a in enumerate(m.actuators):
            with _At(f"actuators[{i}]"):
                acts.append(_actuator(a, initial))
        with _At("final"):
            final = _end(m.final)
        cones = []
        for kind, lst in ((ConeKind.KEEP_OUT, m.constraints.keep_out),
                          (ConeKind.KEEP_IN, m.constraints.keep_in)):
            for i, c in enumerate(lst):
                with _At(f"constraints.{kind.value}[{i}]"):
                    cones.append(_cone(c, kind))
        with _At("constraints"):
            rate = _rate_limit(m.constraints)
        with _At("environment"):
            e = m.environment
            env = Environment(orbit=_orbit(e.orbit) if e.orbit else None,
                              gravity_gradient=e.gravity_gradient,
                              disturbance_Nm=e.disturbance_Nm,
                              disturbance_frame=e.disturbance_frame)
        with _At("objective"):
            o = m.objective
            obj = Objective(ObjectiveKind(o.type), o.final_time_s, o.max_final_time_s,
                            o.time_weight, o.energy_weight)
        with _At("solver"):
            s = m.solver
            opts = SolverOptions(Method(s.method), s.intervals, s.substeps, s.collocation_degree,
                                 s.multistart, s.refine, s.max_iterations, s.tolerance,
                                 s.verify_tolerance)
        problem = SlewProblem(body=body, actuators=tuple(acts), initial=initial, final=final,
                              objective=obj, cones=tuple(cones), rate_limit=rate,
                              environment=env, solver=opts, name=m.name,
                              description=m.description, source=source)
        problem.plant()  # actuator/boundary consistency is checked when the plant is built
        return problem
    except SpecError as err:
        raise relocated(err, data, source) from None


def load_problem(path) -> SlewProblem:
    """Read and validate a slew problem file (YAML)."""
    path = Path(path)
    return problem_from_dict(read_yaml(path), str(path))

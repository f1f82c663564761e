"""The YAML schema of slew problems (pydantic models), documented in ``docs/problem-schema.md``.

Keys carry their unit (``angle_deg``, ``rate_rad_s``, ``max_torque_Nm``...). A bare angle such as
``angle: 90`` is refused: the loader says which unit-carrying keys exist. The models only check
types and shapes; physical validation (positive-definite inertia, unit quaternion, infeasible
cones...) happens when the :mod:`attopt.problem.spec` objects are built.
"""
from __future__ import annotations

from typing import Annotated, List, Literal, Optional, Union

from pydantic import BeforeValidator, Field, model_validator

from attopt.schema_base import Magnitude, StrictModel, excerpt

__all__ = ["ProblemFile"]

Vec3 = Annotated[List[float], Field(min_length=3, max_length=3)]
Vec4 = Annotated[List[float], Field(min_length=4, max_length=4)]


# Physically sane ranges of rates (overriding the default 1e9): a body or gimbal rate above
# 1e3 rad/s (about 10,000 rpm) describes no spacecraft, and the verification integrator would
# need ~rate x t_f steps; wheel speeds up to 1e4 rad/s (about 95,000 rpm).
RAD_S = Magnitude(1e-12, 1e3)
DEG_S = Magnitude(1e-12, 6e4)
WHEEL_RAD_S = Magnitude(1e-12, 1e4)
WHEEL_RPM = Magnitude(1e-12, 1e5)


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _number_or_vec3(v):
    if _is_number(v):
        return v
    if isinstance(v, list) and len(v) == 3 and all(_is_number(x) for x in v):
        return v
    raise ValueError(f"expected a number or a list of 3 numbers, got {excerpt(v)}")


def _matrix_or_vec3(v):
    if isinstance(v, list) and len(v) == 3 and all(_is_number(x) for x in v):
        return v
    if (isinstance(v, list) and len(v) == 3 and all(isinstance(r, list) and len(r) == 3
                                                    and all(_is_number(x) for x in r) for r in v)):
        return v
    raise ValueError(f"expected a 3x3 matrix [[Jxx, Jxy, Jxz], [..], [..]] or 3 principal "
                     f"moments [J1, J2, J3], got {excerpt(v)}")


NumberOrVec3 = Annotated[Union[float, List[float]], BeforeValidator(_number_or_vec3)]
MatrixOrVec3 = Annotated[Union[List[List[float]], List[float]], BeforeValidator(_matrix_or_vec3)]


def _one_of(values: dict, names: tuple, where: str, required: bool = True):
    given = [n for n in names if values.get(n) is not None]
    if len(given) > 1:
        raise ValueError(f"give only one of {', '.join(names)} in {where}, not {' and '.join(given)}")
    if required and not given:
        raise ValueError(f"{where} needs one of: {', '.join(names)}")
    return given[0] if given else None


class SpacecraftModel(StrictModel):
    """YAML section; keys, units and defaults in ``docs/problem-schema.md``."""

    inertia_kg_m2: MatrixOrVec3
    name: Optional[str] = None


class BodyTorqueModel(StrictModel):
    """YAML section; keys, units and defaults in ``docs/problem-schema.md``."""

    type: Literal["body_torque"]
    max_torque_Nm: Optional[NumberOrVec3] = None  # either limit suffices (BodyTorqueSpec)
    max_norm_Nm: Optional[float] = None


def _vectors(v):
    if (isinstance(v, list) and len(v) >= 1
            and all(isinstance(r, list) and len(r) == 3 and all(_is_number(x) for x in r)
                    for r in v)):
        return v
    raise ValueError(f"expected a list of 3-vectors [[x, y, z], ...], got {excerpt(v)}")


def _number_or_list(v):
    if _is_number(v) or (isinstance(v, list) and v and all(_is_number(x) for x in v)):
        return v
    raise ValueError(f"expected a number or a list of numbers, got {excerpt(v)}")


Vectors = Annotated[List[List[float]], BeforeValidator(_vectors)]
NumberOrList = Annotated[Union[float, List[float]], BeforeValidator(_number_or_list)]


class WheelsModel(StrictModel):
    """Reaction/momentum wheels: a preset or explicit spin axes (one 3-vector per wheel, B)."""

    type: Literal["reaction_wheels"]
    preset: Optional[Literal["orthogonal3", "orthogonal3_skew1", "pyramid4"]] = None
    pyramid_elevation_deg: Optional[float] = None
    axes_B: Optional[Vectors] = None
    spin_inertia_kg_m2: NumberOrList
    max_torque_Nm: NumberOrList
    max_momentum_Nms: NumberOrList
    saturation_speed_rad_s: Annotated[Optional[NumberOrList], WHEEL_RAD_S] = None
    saturation_speed_rpm: Annotated[Optional[NumberOrList], WHEEL_RPM] = None
    knee_speed_rad_s: Annotated[Optional[NumberOrList], WHEEL_RAD_S] = None
    knee_speed_rpm: Annotated[Optional[NumberOrList], WHEEL_RPM] = None
    viscous_friction_Nms: NumberOrList = 0.0
    coulomb_friction_Nm: NumberOrList = 0.0
    coulomb_smoothing_rad_s: float = 0.5
    bias_momentum_Nms: NumberOrList = 0.0
    failed: List[int] = []

    @model_validator(mode="after")
    def _check(self):
        _one_of({"preset": self.preset, "axes_B": self.axes_B}, ("preset", "axes_B"),
                "reaction_wheels")
        if self.pyramid_elevation_deg is not None and self.preset != "pyramid4":
            raise ValueError("pyramid_elevation_deg goes with preset: pyramid4")
        _one_of({"saturation_speed_rad_s": self.saturation_speed_rad_s,
                 "saturation_speed_rpm": self.saturation_speed_rpm},
                ("saturation_speed_rad_s", "saturation_speed_rpm"), "reaction_wheels",
                required=False)
        _one_of({"knee_speed_rad_s": self.knee_speed_rad_s, "knee_speed_rpm": self.knee_speed_rpm},
                ("knee_speed_rad_s", "knee_speed_rpm"), "reaction_wheels", required=False)
        return self


class CMGModel(StrictModel):
    """Single-gimbal CMGs: the 4-CMG pyramid preset or explicit gimbal and spin axes."""

    type: Literal["cmg"]
    preset: Optional[Literal["pyramid4"]] = None
    skew_angle_deg: Optional[float] = None
    gimbal_axes_B: Optional[Vectors] = None
    spin_axes_B: Optional[Vectors] = None
    rotor_momentum_Nms: NumberOrList
    max_gimbal_rate_rad_s: Annotated[Optional[NumberOrList], RAD_S] = None
    max_gimbal_rate_deg_s: Annotated[Optional[NumberOrList], DEG_S] = None
    min_singularity: Optional[float] = None

    @model_validator(mode="after")
    def _check(self):
        _one_of({"preset": self.preset, "gimbal_axes_B": self.gimbal_axes_B},
                ("preset", "gimbal_axes_B"), "cmg")
        if (self.gimbal_axes_B is None) != (self.spin_axes_B is None):
            raise ValueError("explicit CMG axes need both gimbal_axes_B and spin_axes_B")
        if self.skew_angle_deg is not None and self.preset != "pyramid4":
            raise ValueError("skew_angle_deg goes with preset: pyramid4")
        _one_of({"max_gimbal_rate_rad_s": self.max_gimbal_rate_rad_s,
                 "max_gimbal_rate_deg_s": self.max_gimbal_rate_deg_s},
                ("max_gimbal_rate_rad_s", "max_gimbal_rate_deg_s"), "cmg")
        return self


class MagnetorquersModel(StrictModel):
    """Magnetic torque rods (coil axes default to the body axes); need environment.orbit."""

    type: Literal["magnetorquers"]
    max_dipole_Am2: NumberOrList
    axes_B: Optional[Vectors] = None


class ThrustersModel(StrictModel):
    """Attitude thrusters: the 12-thruster couples preset or explicit positions/directions."""

    type: Literal["thrusters"]
    preset: Optional[Literal["couples12"]] = None
    arm_m: Optional[float] = None
    positions_m: Optional[Vectors] = None
    directions_B: Optional[Vectors] = None
    max_thrust_N: NumberOrList
    isp_s: NumberOrList = 220.0
    min_impulse_bit_Ns: NumberOrList = 0.0
    com_m: Optional[Vec3] = None

    @model_validator(mode="after")
    def _check(self):
        _one_of({"preset": self.preset, "positions_m": self.positions_m},
                ("preset", "positions_m"), "thrusters")
        if self.preset == "couples12" and self.arm_m is None:
            raise ValueError("preset couples12 needs arm_m (m)")
        if (self.positions_m is None) != (self.directions_B is None):
            raise ValueError("explicit thrusters need both positions_m and directions_B")
        return self


ACTUATOR_MODELS = {"body_torque": BodyTorqueModel, "reaction_wheels": WheelsModel,
                   "cmg": CMGModel, "magnetorquers": MagnetorquersModel,
                   "thrusters": ThrustersModel}

ActuatorModel = Annotated[Union[BodyTorqueModel, WheelsModel, CMGModel, MagnetorquersModel,
                                ThrustersModel], Field(discriminator="type")]


class AttitudeModel(StrictModel):
    """YAML section; keys, units and defaults in ``docs/problem-schema.md``."""

    quaternion: Optional[Vec4] = None
    axis: Optional[Vec3] = None
    angle_deg: Optional[float] = None
    angle_rad: Optional[float] = None

    @model_validator(mode="after")
    def _check(self):
        form = _one_of({"quaternion": self.quaternion, "axis": self.axis},
                       ("quaternion", "axis"), "attitude")
        if form == "axis":
            _one_of({"angle_deg": self.angle_deg, "angle_rad": self.angle_rad},
                    ("angle_deg", "angle_rad"), "an axis-angle attitude")
        elif self.angle_deg is not None or self.angle_rad is not None:
            raise ValueError("an angle goes with 'axis', not with 'quaternion'")
        return self


class EndModel(StrictModel):
    """YAML section; keys, units and defaults in ``docs/problem-schema.md``."""

    attitude: AttitudeModel
    rate_rad_s: Annotated[Optional[Vec3], RAD_S] = None
    rate_deg_s: Annotated[Optional[Vec3], DEG_S] = None
    wheel_momentum_Nms: Optional[List[float]] = None
    gimbal_angles_rad: Optional[List[float]] = None
    gimbal_angles_deg: Optional[List[float]] = None

    @model_validator(mode="after")
    def _check(self):
        _one_of({"rate_rad_s": self.rate_rad_s, "rate_deg_s": self.rate_deg_s},
                ("rate_rad_s", "rate_deg_s"), "a boundary condition", required=False)
        _one_of({"gimbal_angles_rad": self.gimbal_angles_rad,
                 "gimbal_angles_deg": self.gimbal_angles_deg},
                ("gimbal_angles_rad", "gimbal_angles_deg"), "a boundary condition",
                required=False)
        return self


class ConeModel(StrictModel):
    """YAML section; keys, units and defaults in ``docs/problem-schema.md``."""

    name: str
    boresight_B: Vec3
    direction_N: Vec3
    half_angle_deg: Optional[float] = None
    half_angle_rad: Optional[float] = None

    @model_validator(mode="after")
    def _check(self):
        _one_of({"half_angle_deg": self.half_angle_deg, "half_angle_rad": self.half_angle_rad},
                ("half_angle_deg", "half_angle_rad"), "a cone")
        return self


class ConstraintsModel(StrictModel):
    """YAML section; keys, units and defaults in ``docs/problem-schema.md``."""

    max_rate_rad_s: Annotated[Optional[NumberOrVec3], RAD_S] = None
    max_rate_deg_s: Annotated[Optional[NumberOrVec3], DEG_S] = None
    max_rate_norm_rad_s: Annotated[Optional[float], RAD_S] = None
    max_rate_norm_deg_s: Annotated[Optional[float], DEG_S] = None
    keep_out: List[ConeModel] = []
    keep_in: List[ConeModel] = []

    @model_validator(mode="after")
    def _check(self):
        _one_of({"max_rate_rad_s": self.max_rate_rad_s, "max_rate_deg_s": self.max_rate_deg_s},
                ("max_rate_rad_s", "max_rate_deg_s"), "constraints", required=False)
        _one_of({"max_rate_norm_rad_s": self.max_rate_norm_rad_s,
                 "max_rate_norm_deg_s": self.max_rate_norm_deg_s},
                ("max_rate_norm_rad_s", "max_rate_norm_deg_s"), "constraints", required=False)
        return self


class OrbitModel(StrictModel):
    """YAML section; keys, units and defaults in ``docs/problem-schema.md``."""

    altitude_km: Optional[float] = None
    semi_major_axis_km: Optional[float] = None
    eccentricity: float = 0.0
    inclination_deg: float = 0.0
    raan_deg: float = 0.0
    arg_perigee_deg: float = 0.0
    mean_anomaly_deg: float = 0.0

    @model_validator(mode="after")
    def _check(self):
        _one_of({"altitude_km": self.altitude_km, "semi_major_axis_km": self.semi_major_axis_km},
                ("altitude_km", "semi_major_axis_km"), "orbit")
        if self.altitude_km is not None and self.eccentricity != 0:
            raise ValueError("altitude_km describes a circular orbit; give semi_major_axis_km "
                             "with a non-zero eccentricity")
        return self


class EnvironmentModel(StrictModel):
    """YAML section; keys, units and defaults in ``docs/problem-schema.md``."""

    orbit: Optional[OrbitModel] = None
    gravity_gradient: bool = False
    disturbance_Nm: Optional[Vec3] = None
    disturbance_frame: Literal["B", "N"] = "B"


class ObjectiveModel(StrictModel):
    """YAML section; keys, units and defaults in ``docs/problem-schema.md``."""

    type: Literal["minimum_time", "minimum_energy", "weighted"]
    final_time_s: Optional[float] = None
    max_final_time_s: Optional[float] = None
    time_weight: float = 1.0
    energy_weight: float = 0.0


def _solver_defaults():
    import dataclasses

    from attopt.problem.spec import SolverOptions
    return {f.name: f.default for f in dataclasses.fields(SolverOptions)}


_SD = _solver_defaults()


class SolverModel(StrictModel):
    """Defaults are those of :class:`attopt.problem.spec.SolverOptions` (one source of truth)."""

    method: Literal["multiple_shooting", "collocation"] = _SD["method"].value
    intervals: int = _SD["intervals"]
    substeps: int = _SD["substeps"]
    collocation_degree: int = _SD["collocation_degree"]
    multistart: int = _SD["multistart"]
    refine: bool = _SD["refine"]
    max_iterations: int = _SD["max_iterations"]
    tolerance: Annotated[float, Magnitude(1e-14, 1.0)] = _SD["tolerance"]
    verify_tolerance: Annotated[float, Magnitude(1e-14, 1.0)] = _SD["verify_tolerance"]


class ProblemFile(StrictModel):
    """YAML section; keys, units and defaults in ``docs/problem-schema.md``."""

    name: str
    description: str = ""
    reference: str = ""
    spacecraft: SpacecraftModel
    actuators: Annotated[List[ActuatorModel], Field(min_length=1)]
    initial: EndModel
    final: EndModel
    constraints: ConstraintsModel = ConstraintsModel()
    environment: EnvironmentModel = EnvironmentModel()
    objective: ObjectiveModel
    solver: SolverModel = SolverModel()

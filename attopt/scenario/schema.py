"""YAML schema of scenarios (pydantic models; strict: unknown keys are refused), documented key
by key in ``docs/scenario-schema.md`` (generated from these models: ``python -m
attopt.scenario.schema_doc``; a test keeps the two equal).

One schema for both kinds of scenario: an *estimation* scenario (``attopt estimate``) flies a
prescribed attitude (``attitude``) past its sensors and estimators; a *closed-loop* scenario
(``attopt simulate``) is the same file with a ``controller`` (and ``spacecraft``,
``actuators``, ``initial``, ``manoeuvre`` ...) instead of the prescribed attitude. The
spacecraft, actuator and initial-state sections are those of the slew problems
(:mod:`attopt.problem.schema`), so a problem's spacecraft can be pasted into a scenario.

Keys carry their unit (``rate_deg_s``, ``sigma_cross_arcsec``, ``bias_deg_h``, ``sigma_nT``);
a bare ``rate`` or ``sigma`` is refused and the loader says which unit-carrying keys exist.
Physical checks (positive noise, unit vectors, rates dividing the gyro rate) happen when the
scenario objects are built in :mod:`attopt.scenario.loader`.
"""
from __future__ import annotations

from typing import Annotated, List, Literal, Optional, Union

from pydantic import ConfigDict, Field, model_validator

from attopt.problem.schema import ActuatorModel, SpacecraftModel
from attopt.problem.schema import EndModel as ProblemEnd
from attopt.schema_base import StrictModel

Vec3 = Annotated[List[float], Field(min_length=3, max_length=3)]
Vec4 = Annotated[List[float], Field(min_length=4, max_length=4)]
PosFloat = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class _Strict(StrictModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


class OrbitModel(_Strict):
    altitude_km: PosFloat
    inclination_deg: float = 0.0
    raan_deg: float = 0.0
    arg_latitude_deg: float = 0.0
    epoch_jd: Optional[float] = None


class AttitudeModel(_Strict):
    profile: Literal["constant_rate", "nadir"]
    q0_BN: Optional[Vec4] = None
    rate_deg_s: Optional[Vec3] = None

    @model_validator(mode="after")
    def _check(self):
        if self.profile == "constant_rate":
            if self.q0_BN is None or self.rate_deg_s is None:
                raise ValueError("profile 'constant_rate' needs q0_BN and rate_deg_s")
        elif self.q0_BN is not None or self.rate_deg_s is not None:
            raise ValueError("profile 'nadir' follows the orbit frame; q0_BN and rate_deg_s "
                             "do not apply")
        return self


class GyroModel(_Strict):
    rate_hz: PosFloat
    arw_rad_sqrt_s: NonNeg
    rrw_rad_s_sqrt_s: NonNeg
    bias_deg_h: Vec3 = [0.0, 0.0, 0.0]
    lsb_rad_s: NonNeg = 0.0


class StarTrackerModel(_Strict):
    rate_hz: PosFloat
    boresight_B: Vec3
    output: Literal["quaternion", "star_vectors"] = "quaternion"
    sigma_cross_arcsec: PosFloat = 5.0
    sigma_roll_arcsec: PosFloat = 40.0
    sigma_centroid_um: PosFloat = 2.0
    focal_length_mm: PosFloat = 50.0
    mag_limit: float = 6.0
    max_stars: Annotated[int, Field(ge=1)] = 20
    fov_half_angle_deg: PosFloat = 10.0
    sun_exclusion_deg: NonNeg = 30.0
    earth_exclusion_deg: NonNeg = 20.0
    max_rate_deg_s: PosFloat = 2.0


class SunSensorModel(_Strict):
    type: Literal["four_cell"] = "four_cell"
    rate_hz: PosFloat
    boresight_B: Vec3
    fov_half_angle_deg: PosFloat = 50.0
    cell_tilt_deg: PosFloat = 30.0
    current_max_A: PosFloat = 1e-3
    sigma_A: NonNeg = 1e-6


class MagnetometerModel(_Strict):
    rate_hz: PosFloat
    sigma_nT: PosFloat
    bias_nT: Vec3 = [0.0, 0.0, 0.0]


# ------------------------------------------------------------------ every other sensor model
def _sensor_classes():
    from attopt.sensors import gps_attitude, horizon, magnetometer, spin_sun_sensor
    from attopt.sensors import sun_sensors as ss
    return {"cosine_sun": ss.CosineSunSensor, "two_cell_sun": ss.TwoCellSunSensor,
            "four_cell_sun": ss.FourCellSunSensor,
            "refractive_slit_sun": ss.RefractiveSlitSunSensor,
            "sun_presence": ss.SunPresenceSensor, "digital_sun": ss.DigitalSunSensor,
            "spin_sun": spin_sun_sensor.TwoSlitSpinSunSensor,
            "static_horizon": horizon.StaticHorizonSensor,
            "scanning_horizon": horizon.ScanningHorizonSensor,
            "magnetometer_full": magnetometer.Magnetometer,
            "gps_attitude": gps_attitude.GpsAttitudeSensor}


#: ``sensors.extra[].type`` -> sensor class of :mod:`attopt.sensors` (every model the package
#: has besides the gyro and star tracker, which have their own sections)
EXTRA_SENSOR_CLASSES = _sensor_classes()

_SKIP = {"mounting", "constellation", "reference_field"}


def _extra_model(tag, cls):
    """A strict model whose keys are the sensor dataclass's own SI fields (units in their
    names: ``_rad``, ``_m``, ``_A``, ``_T``, ``_s``, ``_hz``), defaults from the class."""
    import dataclasses
    import enum

    import numpy as np
    from pydantic import create_model
    fields = {"type": (Literal[tag], ...), "name": (Optional[str], None)}
    names = {f.name for f in dataclasses.fields(cls)}
    if "mounting" in names:
        fields["boresight_B"] = (Vec3, [0.0, 0.0, 1.0])
    for f in dataclasses.fields(cls):
        if f.name in _SKIP:
            continue
        if f.default is not dataclasses.MISSING:
            d = f.default
        elif f.default_factory is not dataclasses.MISSING:
            d = f.default_factory()
        else:
            fields[f.name] = (float, ...)
            continue
        if isinstance(d, bool):
            fields[f.name] = (bool, d)
        elif isinstance(d, enum.Enum):
            fields[f.name] = (Literal[tuple(m.value for m in type(d))], d.value)
        elif isinstance(d, (int, np.integer)) and not isinstance(d, bool):
            fields[f.name] = (int, int(d))
        elif isinstance(d, (float, np.floating)):
            fields[f.name] = (float, float(d))
        else:
            a = np.asarray(d, dtype=float)
            if a.shape == (3,):
                fields[f.name] = (Vec3, a.tolist())
            elif a.ndim == 2 and a.shape[-1] == 3:
                fields[f.name] = (List[Vec3], a.tolist())
            elif a.shape == (3, 3):
                fields[f.name] = (List[Vec3], a.tolist())
    model = create_model(f"{cls.__name__}Model", __base__=_Strict, **fields)
    model.__doc__ = (f"``type: {tag}`` -- :class:`{cls.__module__}.{cls.__name__}`; keys are "
                     "its fields (SI units in the names).")
    return model


EXTRA_SENSOR_MODELS = {tag: _extra_model(tag, cls) for tag, cls in EXTRA_SENSOR_CLASSES.items()}
ExtraSensorModel = Annotated[Union[tuple(EXTRA_SENSOR_MODELS.values())],
                             Field(discriminator="type")]


class SensorsModel(_Strict):
    gyro: Optional[GyroModel] = None
    star_tracker: Optional[StarTrackerModel] = None
    sun_sensor: Optional[SunSensorModel] = None
    magnetometer: Optional[MagnetometerModel] = None
    extra: List[ExtraSensorModel] = []


class MEKFModel(_Strict):
    initial_error_deg: NonNeg = 0.0
    initial_error_axis_B: Vec3 = [1.0, 0.0, 0.0]
    sigma0_att_deg: PosFloat = 10.0
    sigma0_bias_deg_h: PosFloat = 10.0
    gating: bool = True
    gate_probability: Annotated[float, Field(gt=0, lt=1)] = 0.9999
    reset_after_rejections: Annotated[int, Field(ge=0)] = 10
    underweighting: NonNeg = 0.5
    underweighting_ratio: PosFloat = 100.0


class WahbaModel(_Strict):
    method: Literal["quest", "q_method", "svd", "quest_gibbs", "triad", "triad_symmetric"] = \
        "quest"
    sensors: Optional[Annotated[List[Literal["star_tracker", "sun_sensor", "magnetometer"]],
                                Field(min_length=1)]] = None


class EstimatorModel(_Strict):
    navigation: Literal["mekf", "truth"] = "mekf"
    mekf: MEKFModel = MEKFModel()
    wahba: Optional[WahbaModel] = None


class OutputModel(_Strict):
    record_rate_hz: PosFloat = 1.0
    settle_s: NonNeg = 0.0
    pointing_requirement_deg: Optional[PosFloat] = None


# ------------------------------------------------------------------ closed-loop sections
class SolarPressureModel(_Strict):
    area_m2: NonNeg
    cp_offset_m: Vec3
    reflectivity: Annotated[float, Field(ge=0, le=1)] = 0.3


class AerodynamicModel(_Strict):
    area_m2: NonNeg
    cp_offset_m: Vec3
    drag_coefficient: NonNeg = 2.2
    density_kg_m3: Optional[Annotated[float, Field(ge=0)]] = None


class SimEnvironmentModel(_Strict):
    gravity_gradient: bool = False
    residual_dipole_Am2: Optional[Vec3] = None
    solar_pressure: Optional[SolarPressureModel] = None
    aerodynamic: Optional[AerodynamicModel] = None
    disturbance_Nm: Optional[Vec3] = None
    disturbance_frame: Literal["B", "N"] = "B"


class PDModel(_Strict):
    K_Nm: NonNeg
    P_Nms: NonNeg
    Ki_per_s: NonNeg = 0.0
    integral_limit: PosFloat = 1e9
    control_law_type: Literal[0, 1] = 0


class BDotModel(_Strict):
    gain_Am2_s_T: NonNeg = 1e5
    bang_bang: bool = False


class DumpingModel(_Strict):
    gain_per_s: NonNeg
    rate_hz: PosFloat = 1.0


class ControllerModel(_Strict):
    type: Literal["pd", "bdot", "slew_tracking", "nmpc"]
    rate_hz: PosFloat
    allocator: Literal["qp", "pinv"] = "qp"
    pd: Optional[PDModel] = None
    bdot: BDotModel = BDotModel()
    nmpc: Optional[dict] = None
    momentum_dumping: Optional[DumpingModel] = None

    @model_validator(mode="after")
    def _check(self):
        if self.type in ("pd", "slew_tracking") and self.pd is None:
            raise ValueError(f"controller type '{self.type}' needs a 'pd' section (K_Nm, P_Nms)")
        if self.type == "nmpc" and self.nmpc is None:
            raise ValueError("controller type 'nmpc' needs an 'nmpc' section "
                             "(docs/nmpc-schema.md)")
        return self


class ManoeuvreModel(_Strict):
    type: Literal["hold", "slew", "nadir", "detumble"]
    target: Optional[ProblemEnd] = None
    objective: Literal["minimum_time", "minimum_energy"] = "minimum_time"
    final_time_s: Optional[PosFloat] = None

    @model_validator(mode="after")
    def _check(self):
        if self.type in ("hold", "slew") and self.target is None:
            raise ValueError(f"manoeuvre '{self.type}' needs a target (attitude: ...)")
        if self.type in ("nadir", "detumble") and self.target is not None:
            raise ValueError(f"manoeuvre '{self.type}' has no target")
        return self


class HardwareModel(_Strict):
    actuator: Literal["reaction_wheels", "cmg", "magnetorquers", "thrusters", "body_torque"]
    delay_samples: Annotated[int, Field(ge=0, le=1000)] = 0
    lsb: NonNeg = 0.0
    modulation: Literal["none", "pwm", "pwpf"] = "none"
    pwpf_Km: PosFloat = 4.5
    pwpf_Tm_s: PosFloat = 0.15
    pwpf_u_on: PosFloat = 0.45
    pwpf_u_off: NonNeg = 0.15


class FaultModel(_Strict):
    type: Literal["actuator_failure", "sensor_outage", "gyro_bias_jump"]
    time_s: Optional[NonNeg] = None
    actuator: Optional[Literal["reaction_wheels", "cmg", "magnetorquers", "thrusters"]] = None
    index: Optional[Annotated[int, Field(ge=0, le=64)]] = None
    detection_delay_s: NonNeg = 0.0
    sensor: Optional[str] = None
    start_s: Optional[NonNeg] = None
    end_s: Optional[NonNeg] = None
    delta_deg_h: Optional[Vec3] = None

    @model_validator(mode="after")
    def _check(self):
        need = {"actuator_failure": ("actuator", "index", "time_s"),
                "sensor_outage": ("sensor", "start_s", "end_s"),
                "gyro_bias_jump": ("time_s", "delta_deg_h")}[self.type]
        missing = [k for k in need if getattr(self, k) is None]
        if missing:
            raise ValueError(f"fault '{self.type}' needs {', '.join(missing)}")
        if self.type == "sensor_outage" and self.end_s <= self.start_s:
            raise ValueError("end_s must be after start_s")
        return self


class SimulationModel(_Strict):
    rate_hz: PosFloat = 10.0
    max_step_s: PosFloat = 0.02


class ScenarioFile(_Strict):
    name: str
    description: str = ""
    seed: Annotated[int, Field(ge=0)]
    duration_s: PosFloat
    orbit: OrbitModel
    attitude: Optional[AttitudeModel] = None
    sensors: SensorsModel = SensorsModel()
    estimator: EstimatorModel = EstimatorModel()
    output: OutputModel = OutputModel()
    # closed loop (attopt simulate)
    spacecraft: Optional[SpacecraftModel] = None
    actuators: Optional[Annotated[List[ActuatorModel], Field(min_length=1)]] = None
    initial: Optional[ProblemEnd] = None
    environment: SimEnvironmentModel = SimEnvironmentModel()
    controller: Optional[ControllerModel] = None
    manoeuvre: Optional[ManoeuvreModel] = None
    hardware: List[HardwareModel] = []
    faults: List[FaultModel] = []
    simulation: SimulationModel = SimulationModel()

    @model_validator(mode="after")
    def _kind(self):
        if self.controller is None:
            if self.attitude is None:
                raise ValueError("an estimation scenario needs 'attitude' (the prescribed "
                                 "profile); a closed-loop scenario needs 'controller'")
            extra = [k for k in ("spacecraft", "actuators", "initial", "manoeuvre")
                     if getattr(self, k) is not None]
            if extra:
                raise ValueError(f"{', '.join(extra)} belong to a closed-loop scenario, which "
                                 "needs a 'controller' section")
        else:
            if self.attitude is not None:
                raise ValueError("a closed-loop scenario flies its own attitude: give "
                                 "'initial' (and a 'manoeuvre'), not 'attitude'")
            missing = [k for k in ("spacecraft", "actuators", "initial", "manoeuvre")
                       if getattr(self, k) is None]
            if missing:
                raise ValueError(f"a closed-loop scenario needs {', '.join(missing)}")
        return self

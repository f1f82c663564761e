"""YAML schema of scenarios (pydantic models; strict: unknown keys are refused), documented key
by key in ``docs/scenario-schema.md`` (generated from these models by :func:`schema_markdown`:
``python -m attopt.scenario.schema > docs/scenario-schema.md``; a test keeps the two equal and
checks that every key is described).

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


class FlightSoftwareModel(_Strict):
    """What the flight software believes (closed loop): the spacecraft and actuator models of
    the controller and the allocator, where they differ from the truth's."""

    spacecraft: Optional[SpacecraftModel] = None
    actuators: Optional[Annotated[List[ActuatorModel], Field(min_length=1)]] = None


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
    flight_software: Optional[FlightSoftwareModel] = None

    @model_validator(mode="after")
    def _kind(self):
        if self.controller is None:
            if self.attitude is None:
                raise ValueError("an estimation scenario needs 'attitude' (the prescribed "
                                 "profile); a closed-loop scenario needs 'controller'")
            extra = [k for k in ("spacecraft", "actuators", "initial", "manoeuvre",
                                 "flight_software")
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


# ------------------------------------------------------------------ the key-by-key reference
_SECTIONS = [
    ("top level", "ScenarioFile"), ("orbit", "OrbitModel"),
    ("attitude (estimation scenarios)", "AttitudeModel"), ("sensors", "SensorsModel"),
    ("sensors.gyro", "GyroModel"), ("sensors.star_tracker", "StarTrackerModel"),
    ("sensors.sun_sensor", "SunSensorModel"), ("sensors.magnetometer", "MagnetometerModel"),
    ("estimator", "EstimatorModel"), ("estimator.mekf", "MEKFModel"),
    ("estimator.wahba", "WahbaModel"), ("output", "OutputModel"),
    ("environment (closed loop)", "SimEnvironmentModel"),
    ("environment.solar_pressure", "SolarPressureModel"),
    ("environment.aerodynamic", "AerodynamicModel"), ("manoeuvre", "ManoeuvreModel"),
    ("controller", "ControllerModel"), ("controller.pd", "PDModel"),
    ("controller.bdot", "BDotModel"), ("controller.momentum_dumping", "DumpingModel"),
    ("hardware[]", "HardwareModel"), ("faults[]", "FaultModel"),
    ("simulation", "SimulationModel"), ("flight_software (closed loop)", "FlightSoftwareModel"),
]

#: one line per key: what it means (units and defaults come from the models themselves)
KEY_DOCS = {
    "ScenarioFile": {
        "name": "scenario name (also the default output folder results/<name>)",
        "description": "free text", "seed": "seed of every random stream (runs repeat exactly)",
        "duration_s": "length of the run", "orbit": "the orbit (section below)",
        "attitude": "prescribed attitude profile: makes the file an estimation scenario",
        "sensors": "sensors flown (section below)", "estimator": "navigation filter",
        "output": "recording and evaluation", "spacecraft": "as in docs/problem-schema.md: "
        "inertia_kg_m2 is the body inertia WITHOUT the wheels' spin inertia about their axes "
        "(the total J + sum Is a a^T is used where the mass distribution matters, e.g. the "
        "gravity gradient)",
        "actuators": "as in docs/problem-schema.md (reaction_wheels, cmg, magnetorquers, "
        "thrusters, body_torque)",
        "initial": "initial attitude, rate and actuator states, as the problems' 'initial'",
        "environment": "environment torques of the truth model", "controller":
        "the controller: makes the file a closed-loop scenario (attopt simulate)",
        "manoeuvre": "what the controller flies", "hardware": "actuator hardware effects, one "
        "entry per actuator set", "faults": "injected faults", "simulation": "loop rate and "
        "truth integration step", "flight_software": "the flight software's own models of "
        "the spacecraft and actuators (section below); absent: it knows the truth"},
    "FlightSoftwareModel": {
        "spacecraft": "the inertia the controllers use (PD gyroscopic term, NMPC prediction "
        "model, slew_tracking's solved slew); absent: the truth's 'spacecraft'",
        "actuators": "the actuator models of the controllers and the allocator (axes, limits); "
        "the same sets, in the same order and of the same sizes as the truth's 'actuators'; "
        "absent: the truth's. The hardware (what the actuators really give), the truth "
        "dynamics and the sensors stay the top-level sections: a Monte Carlo campaign writes "
        "the nominal values here and disperses the truth (docs/campaign-schema.md)"},
    "OrbitModel": {"altitude_km": "circular orbit altitude above the equatorial radius",
                   "inclination_deg": "inclination", "raan_deg": "right ascension of the "
                   "ascending node", "arg_latitude_deg": "argument of latitude at t = 0",
                   "epoch_jd": "Julian date of t = 0 (Sun ephemeris and Earth rotation agree); "
                   "none: J2000 Sun, field GMST 0"},
    "AttitudeModel": {"profile": "constant_rate (q0_BN, rate_deg_s) or nadir (B = LVLH)",
                      "q0_BN": "initial attitude, scalar last", "rate_deg_s": "body rate"},
    "SensorsModel": {"gyro": "rate-integrating IMU; drives the MEKF",
                     "star_tracker": "star tracker", "sun_sensor": "four-cell Sun sensor",
                     "magnetometer": "three-axis magnetometer",
                     "extra": "any other sensor model of attopt.sensors: a list of entries "
                     "with 'type' (table below), an optional unique 'name', 'boresight_B' and "
                     "the class's own fields (SI units in the names)"},
    "GyroModel": {"rate_hz": "sample rate", "arw_rad_sqrt_s": "angle random walk (rate noise)",
                  "rrw_rad_s_sqrt_s": "rate random walk (bias drift)",
                  "bias_deg_h": "initial bias", "lsb_rad_s": "quantisation step (0: none)"},
    "StarTrackerModel": {
        "rate_hz": "frame rate", "boresight_B": "boresight direction in B",
        "output": "quaternion (attitude solution) or star_vectors (stars through the focal "
        "plane, QUEST per frame)", "sigma_cross_arcsec": "1-sigma error across the boresight",
        "sigma_roll_arcsec": "1-sigma error about the boresight",
        "sigma_centroid_um": "star centroid noise (star_vectors)",
        "focal_length_mm": "focal length (star_vectors)", "mag_limit": "faintest magnitude",
        "max_stars": "stars used per frame", "fov_half_angle_deg": "field of view half-angle",
        "sun_exclusion_deg": "Sun exclusion half-angle", "earth_exclusion_deg":
        "Earth-limb exclusion angle", "max_rate_deg_s": "tracking rate limit"},
    "SunSensorModel": {"type": "four_cell", "rate_hz": "sample rate",
                       "boresight_B": "boresight in B", "fov_half_angle_deg": "field of view",
                       "cell_tilt_deg": "cell tilt from the boresight",
                       "current_max_A": "cell current at normal incidence",
                       "sigma_A": "cell current noise, 1-sigma (same scale as current_max_A)"},
    "MagnetometerModel": {"rate_hz": "sample rate", "sigma_nT": "noise per axis, 1-sigma",
                          "bias_nT": "constant bias per axis"},
    "EstimatorModel": {"navigation": "mekf (sensors + filter) or truth (perfect knowledge; "
                       "closed loop only)", "mekf": "filter settings", "wahba":
                       "per-epoch Wahba solution from the vector sensors (estimation only)"},
    "MEKFModel": {"initial_error_deg": "initial estimate error angle",
                  "initial_error_axis_B": "its axis", "sigma0_att_deg": "initial attitude "
                  "sigma", "sigma0_bias_deg_h": "initial bias sigma", "gating": "chi-square "
                  "innovation gate", "gate_probability": "gate probability",
                  "reset_after_rejections": "reset after this many rejections in a row",
                  "underweighting": "measurement underweighting factor",
                  "underweighting_ratio": "prior/measurement ratio where it applies"},
    "WahbaModel": {"method": "Wahba solver", "sensors": "vector sensors of the problem"},
    "OutputModel": {"record_rate_hz": "record rate (divides the gyro or loop rate)",
                    "settle_s": "statistics from this time on", "pointing_requirement_deg":
                    "pointing requirement after settle_s (closed loop: exit 1 if missed)"},
    "SimEnvironmentModel": {
        "gravity_gradient": "gravity-gradient torque with the total inertia J + sum Is a a^T",
        "residual_dipole_Am2": "residual magnetic dipole in B (torque m x B in the field model)",
        "solar_pressure": "flat-plate solar radiation pressure (Sun along the run, cylindrical eclipse)",
        "aerodynamic": "flat-plate drag, non-rotating atmosphere",
        "disturbance_Nm": "constant disturbance torque", "disturbance_frame": "its frame, B or N"},
    "SolarPressureModel": {"area_m2": "illuminated area", "cp_offset_m": "centre of pressure "
                           "from the centre of mass, in B", "reflectivity": "reflectivity "
                           "(force factor 1 + reflectivity)"},
    "AerodynamicModel": {"area_m2": "ram area", "cp_offset_m": "centre of pressure from the "
                         "centre of mass, in B", "drag_coefficient": "C_D",
                         "density_kg_m3": "constant density; none: exponential atmosphere"},
    "ManoeuvreModel": {"type": "hold (target), slew (to target), nadir (track LVLH), "
                       "detumble (B-dot)", "target": "target attitude (and rate), as the "
                       "problems' 'final'", "objective": "of the slew a slew_tracking "
                       "controller tracks", "final_time_s": "its final time (minimum energy)"},
    "ControllerModel": {"type": "pd (Basilisk's mrpFeedback), bdot, slew_tracking (solve the "
                        "slew, track it with feed-forward + mrpFeedback), nmpc",
                        "rate_hz": "controller rate (divides the loop rate; nmpc: 1/dt_s)",
                        "allocator": "qp (attopt.mpc.allocation) or pinv (wheels' "
                        "pseudo-inverse, Basilisk's rwMotorTorque)", "pd": "PD/PID gains",
                        "bdot": "B-dot gain", "nmpc": "NMPC controller (docs/nmpc-schema.md)",
                        "momentum_dumping": "magnetic momentum dumping beside the controller"},
    "PDModel": {"K_Nm": "attitude gain K (torque per MRP)", "P_Nms": "rate gain P",
                "Ki_per_s": "integral gain Ki (0: off)", "integral_limit":
                "per-component limit of the integrated K sigma dt (N m s, as Basilisk's "
                "integralLimit; the key has no unit suffix for Basilisk's name)", "control_law_type":
                "mrpFeedback's controlLawType (0: (omega_RN + Ki z) x H, 1: omega x H)"},
    "BDotModel": {"gain_Am2_s_T": "m = -k dB/dt gain", "bang_bang": "full dipole, sign law"},
    "DumpingModel": {"gain_per_s": "T_des = -k A (h_w - bias)", "rate_hz": "its rate"},
    "HardwareModel": {"actuator": "which actuator set", "delay_samples": "command delay in "
                      "loop periods", "lsb": "command quantisation step (the input's unit)",
                      "modulation": "thrusters: none, pwm (min. impulse bit) or pwpf",
                      "pwpf_Km": "PWPF filter gain", "pwpf_Tm_s": "PWPF filter time "
                      "constant", "pwpf_u_on": "Schmitt trigger on level", "pwpf_u_off":
                      "Schmitt trigger off level"},
    "FaultModel": {"type": "actuator_failure, sensor_outage or gyro_bias_jump",
                   "time_s": "when (failure, bias jump)", "actuator": "failed set",
                   "index": "failed actuator (0-based)", "detection_delay_s":
                   "FDIR delay before the allocator drops it", "sensor": "sensor name "
                   "(outage)", "start_s": "outage start", "end_s": "outage end",
                   "delta_deg_h": "gyro bias step"},
    "SimulationModel": {"rate_hz": "loop rate (truth control period 1/rate_hz)",
                        "max_step_s": "largest RK4 step of the truth (sub-steps per period)"},
}

_UNITS = [("_rad_s_sqrt_s", "rad/s^(3/2)"), ("_rad_sqrt_s", "rad/s^(1/2)"),
          ("_Am2_s_T", "A m^2 s/T"), ("_kg_m3", "kg/m^3"), ("_deg_h", "deg/h"),
          ("_deg_s", "deg/s"), ("_rad_s", "rad/s"), ("_per_s", "1/s"), ("_arcsec", "arcsec"),
          ("_Nms", "N m s"), ("_Nm", "N m"), ("_Am2", "A m^2"), ("_m2", "m^2"),
          ("_km", "km"), ("_mm", "mm"), ("_um", "um"), ("_nT", "nT"), ("_deg", "deg"),
          ("_rad", "rad"), ("_hz", "Hz"), ("_jd", "days (Julian date)"), ("_Tm_s", "s"),
          ("_s", "s"), ("_m", "m"), ("_A", "A"), ("_T", "T")]


def _unit(key: str) -> str:
    for suf, u in _UNITS:
        if key.endswith(suf):
            return u
    return "-"


def _type_name(f) -> str:
    import typing

    from pydantic import BaseModel
    t = f.annotation
    args = typing.get_args(t)
    if typing.get_origin(t) is Union and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        t = rest[0] if len(rest) == 1 else t
    if typing.get_origin(t) is Annotated:
        t = typing.get_args(t)[0]
    if isinstance(t, type) and issubclass(t, BaseModel):
        return "section" if t.__module__ == __name__ else "section (problem schema)"
    text = repr(t).replace("typing.", "")
    if typing.get_origin(t) is Literal or "Literal[" in text:
        vals = text[text.index("Literal[") + 8:].split("]")[0]
        return "one of " + vals.replace("'", "")
    for word, name in (("List[List", "list of 3-vectors"), ("List[Annotated[Union", "list"),
                       ("List[", "list"), ("bool", "bool"), ("int", "int"),
                       ("float", "number"), ("str", "text"), ("dict", "mapping")):
        if word in text:
            return name
    return getattr(t, "__name__", text)


def _default(f) -> str:
    if f.is_required():
        return "**required**"
    d = f.default
    if d is None:
        return "none"
    if isinstance(d, StrictModel):
        return "(defaults)"
    if isinstance(d, list) and not d:
        return "[]"
    if d == "":
        return '`""`'
    return f"`{d}`"


def _table(model) -> list:
    docs = KEY_DOCS.get(model.__name__, {})
    rows = ["| key | type | unit | default | meaning |", "|---|---|---|---|---|"]
    for name, f in model.model_fields.items():
        rows.append(f"| `{name}` | {_type_name(f)} | {_unit(name)} | {_default(f)} | "
                    f"{docs.get(name, '')} |")
    return rows


def schema_markdown() -> str:
    """``docs/scenario-schema.md``: every key of every scenario section with its type, unit,
    default and meaning, generated from these models (a test keeps the file equal to it)."""
    g = globals()
    out = ["# Scenario files (`attopt estimate`, `attopt simulate`)", "",
           "<!-- generated from attopt/scenario/schema.py by "
           "`python -m attopt.scenario.schema > docs/scenario-schema.md`; do not edit -->", "",
           "One schema for both kinds. An **estimation** scenario (`attopt estimate`) flies a "
           "prescribed `attitude` past its sensors and estimators. A **closed-loop** scenario "
           "(`attopt simulate`) has a `controller`, `spacecraft`, `actuators`, `initial` and "
           "`manoeuvre` instead, and flies the spacecraft under its own control: truth "
           "(RK4 fold over each loop period, `q_BN` renormalised once per period), navigation "
           "(perfect or gyro + sensors + MEKF), controllers at their own rates, allocation, "
           "actuator hardware (delay, quantisation, failure, saturation, torque-speed line, "
           "thruster PWM/PWPF). Keys carry their unit; a bare `rate` or `angle` is refused "
           "and unknown keys get a 'did you mean'. Every error names the file and the "
           "field. Shipped examples: `problems/estimation_*.yaml`, `problems/sim_*.yaml`.", "",
           "The `spacecraft`, `actuators`, `initial` and `manoeuvre.target` sections are "
           "those of the slew problems ([problem-schema.md](problem-schema.md)): "
           "`spacecraft.inertia_kg_m2` is the body inertia *without* the wheels' spin inertia "
           "about their axes (the wheel momenta `h_w` are the rotors' absolute momenta); the "
           "gravity gradient uses the total inertia `J + sum Is a a^T`. The `controller.nmpc` "
           "mapping is an NMPC controller file ([nmpc-schema.md](nmpc-schema.md)).", "",
           "Rates: every sensor rate divides the gyro rate (estimation) or the loop rate "
           "`simulation.rate_hz` (closed loop); controller and record rates divide the loop "
           "rate. A command computed from the state at `t_k` acts over `[t_k, t_k+1)` (plus "
           "`hardware[].delay_samples`).", "",
           "MEKF pointing bound (closed loop, PD law; derived in "
           "`tests/test_simulation_scenarios.py`): with Farrenkopf's steady-state filter sigma "
           "per axis `sigma_F,i` (gyro ARW/RRW, star-tracker cross/roll noise, its update "
           "interval) and the control jitter `sigma_c^2 = ARW^2 P / (2 K/4)` per axis, the "
           "pointing error norm stays below `3 s` and its RMS below `1.5 s`, "
           "`s = sqrt(sum_i sigma_F,i^2 + 3 sigma_c^2)`.", ""]
    for title, name in _SECTIONS:
        model = g[name]
        out += [f"## `{title}`", ""] + _table(model) + [""]
    out += ["## `sensors.extra[]` types", "",
            "Each entry: `type`, optional `name` (default: the type; unique), `boresight_B` "
            "(mounting boresight in B, default [0, 0, 1]) where the sensor has a mounting, "
            "and the fields below (the sensor class's own, SI, its defaults). Direction and "
            "quaternion outputs update the MEKF; scalar, binary and code outputs are recorded "
            "(availability, status).", ""]
    for tag, model in EXTRA_SENSOR_MODELS.items():
        cls = EXTRA_SENSOR_CLASSES[tag]
        out += [f"### `{tag}` ({cls.__module__}.{cls.__name__})", ""]
        rows = ["| key | type | unit | default |", "|---|---|---|---|"]
        for name, f in model.model_fields.items():
            if name in ("type", "name", "boresight_B"):
                continue
            rows.append(f"| `{name}` | {_type_name(f)} | {_unit(name)} | {_default(f)} |")
        out += rows + [""]
    return "\n".join(out)


if __name__ == "__main__":  # pragma: no cover
    print(schema_markdown(), end="")

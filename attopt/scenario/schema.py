"""YAML schema of estimation scenarios (pydantic models; strict: unknown keys are refused).

Keys carry their unit (``rate_deg_s``, ``sigma_cross_arcsec``, ``bias_deg_h``, ``sigma_nT``);
a bare ``rate`` or ``sigma`` is refused and the loader says which unit-carrying keys exist.
Physical checks (positive noise, unit vectors, rates dividing the gyro rate) happen when the
scenario objects are built in :mod:`attopt.scenario.loader`.
"""
from __future__ import annotations

from typing import Annotated, List, Literal, Optional

from pydantic import ConfigDict, Field, model_validator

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


class SensorsModel(_Strict):
    gyro: GyroModel
    star_tracker: Optional[StarTrackerModel] = None
    sun_sensor: Optional[SunSensorModel] = None
    magnetometer: Optional[MagnetometerModel] = None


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
    mekf: MEKFModel = MEKFModel()
    wahba: Optional[WahbaModel] = None


class OutputModel(_Strict):
    record_rate_hz: PosFloat = 1.0
    settle_s: NonNeg = 0.0


class ScenarioFile(_Strict):
    name: str
    description: str = ""
    seed: Annotated[int, Field(ge=0)]
    duration_s: PosFloat
    orbit: OrbitModel
    attitude: AttitudeModel
    sensors: SensorsModel
    estimator: EstimatorModel = EstimatorModel()
    output: OutputModel = OutputModel()

"""Load estimation scenarios from YAML into a validated :class:`Scenario`.

Every error is a :class:`~attopt.errors.SpecError` naming the file and the dotted field
(``sensors.star_tracker.sigma_cross_arcsec``); unknown keys get a "did you mean" suggestion
(difflib), a bare unit-less key is told which unit-carrying keys exist. The YAML reader and the
message formatting are the project's shared ones (:mod:`attopt.problem.yaml_io`,
:func:`attopt.problem.loader.validate_file_model`).

YAML layout (units in the key names; see ``problems/estimation_*.yaml``)::

    name, description, seed, duration_s
    orbit:      altitude_km, inclination_deg, raan_deg, arg_latitude_deg, epoch_jd
    attitude:   profile (constant_rate | nadir), q0_BN, rate_deg_s
    sensors:
      gyro:         rate_hz, arw_rad_sqrt_s, rrw_rad_s_sqrt_s, bias_deg_h, lsb_rad_s
      star_tracker: rate_hz, boresight_B, output (quaternion | star_vectors),
                    sigma_cross_arcsec, sigma_roll_arcsec (quaternion output),
                    sigma_centroid_um, focal_length_mm, mag_limit, max_stars (star vectors),
                    fov_half_angle_deg, sun_exclusion_deg, earth_exclusion_deg, max_rate_deg_s
      sun_sensor:   type (four_cell), rate_hz, boresight_B, fov_half_angle_deg, cell_tilt_deg,
                    current_max_A, sigma_A
      magnetometer: rate_hz, sigma_nT, bias_nT
    estimator:
      mekf:   initial_error_deg, initial_error_axis_B, sigma0_att_deg, sigma0_bias_deg_h,
              gating, gate_probability, reset_after_rejections, underweighting,
              underweighting_ratio
      wahba:  method, sensors (the vector sensors whose observations form the per-epoch
              Wahba problem; default: every vector sensor; they must share one rate)
    output:     record_rate_hz, settle_s

Every sensor rate must divide the gyro rate (the gyro clock drives the filter).
"""
from __future__ import annotations

import math

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from attopt.dynamics.quaternion import check_unit_quaternion
from attopt.environment.orbit import KeplerOrbit
from attopt.environment.snapshot import Environment
from attopt.errors import SpecError
from attopt.estimation.mekf import MEKFConfig
from attopt.problem.loader import relocated, validate_file_model
from attopt.problem.yaml_io import read_yaml
from attopt.scenario import schema as S
from attopt.sensors.base import Mounting
from attopt.sensors.gyro import GyroSpec
from attopt.sensors.magnetometer import Magnetometer
from attopt.sensors.star_tracker import StarTracker
from attopt.sensors.sun_sensors import FourCellSunSensor

__all__ = ["Scenario", "load_scenario", "scenario_from_dict", "load_any_scenario",
           "any_scenario_from_dict", "validate_scenario_file", "build_environment",
           "build_gyro", "build_sensors", "build_mekf"]

ARCSEC = np.pi / (180 * 3600)
DEG_H = np.pi / (180 * 3600)          # deg/h -> rad/s


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated estimation scenario (SI units inside).

    Attributes
    ----------
    name, description, source : str
    seed : int
    duration_s : float
    environment : attopt.environment.snapshot.Environment
    profile : str
        ``"constant_rate"`` or ``"nadir"``.
    q0_BN : ndarray (4,) or None
        Initial attitude of the constant-rate profile.
    rate_B_rad_s : ndarray (3,) or None
        Body rate of the constant-rate profile (rad/s).
    gyro : attopt.sensors.gyro.GyroSpec
    sensors : dict[str, object]
        The other sensors by name (``star_tracker``, ``sun_sensor``, ``magnetometer``), each
        with ``measure(t, q_BN, omega_B, env, rng)`` and ``rate_hz``.
    mekf : attopt.estimation.mekf.MEKFConfig
    initial_error_rad : ndarray (3,)
        Rotation vector (rad, body) from the true to the initial estimated attitude.
    star_tracker_output : str
        ``"quaternion"`` or ``"star_vectors"`` (each star a vector update of the MEKF).
    wahba_method : str or None
    wahba_sensors : tuple of str
        Vector sensors feeding the per-epoch Wahba solution.
    record_rate_hz, settle_s : float
    """

    name: str
    description: str
    source: str
    seed: int
    duration_s: float
    environment: Environment
    profile: str
    q0_BN: np.ndarray | None
    rate_B_rad_s: np.ndarray | None
    gyro: GyroSpec
    sensors: dict
    mekf: MEKFConfig
    initial_error_rad: np.ndarray
    star_tracker_output: str
    wahba_method: str | None
    wahba_sensors: tuple
    record_rate_hz: float
    settle_s: float

    @classmethod
    def from_yaml(cls, path) -> "Scenario":
        """Load and validate a scenario file (same as :func:`load_scenario`)."""
        return load_scenario(path)


class _At:
    def __init__(self, field):
        self.field = field

    def __enter__(self):
        return self

    def __exit__(self, et, ev, tb):
        if isinstance(ev, SpecError):
            raise ev.located(field_prefix=self.field) from None
        if isinstance(ev, ValueError) and not isinstance(ev, SpecError):
            raise SpecError(str(ev), field=self.field) from None


def _unit(v, field):
    v = np.asarray(v, float)
    n = np.linalg.norm(v)
    if not np.all(np.isfinite(v)) or n == 0:
        raise SpecError("must be a finite non-zero direction", field=field)
    return v / n


def check_divides(rate, clock_hz, field, clock_name="the gyro rate",
                  why="the clock that drives the filter"):
    """A rate (Hz) that must be > 0 and divide ``clock_hz`` (Hz) exactly (to 1e-9): sensor,
    record and controller rates against the gyro or loop clock; SpecError on ``field``."""
    if isinstance(rate, bool) or not (isinstance(rate, (int, float)) and math.isfinite(rate)
                                      and rate > 0):
        raise SpecError(f"must be a rate > 0 (Hz), got {rate!r}", field=field)
    ratio = clock_hz / rate
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise SpecError(f"{rate:g} Hz must divide {clock_name} {clock_hz:g} Hz"
                        + (f" ({why})" if why else ""), field=field)


def _one_line(err: SpecError, source: str) -> SpecError:
    """The shared validator lists every pydantic failure on its own line. A misspelt required
    key shows up twice ("unknown key 'duraton_s'; did you mean 'duration_s'?" and "required key
    'duration_s' is missing"): keep the suggestion only, and join what is left into one line."""
    lines = [ln.strip() for ln in err.message.splitlines()[1:] if ln.strip()]
    if not lines:
        return err
    suggested = set(re.findall(r"^(field '[^']*'): unknown key '[^']*'; did you mean '([^']*)'",
                               "\n".join(lines), flags=re.M))
    keep = [ln for ln in lines
            if not any(ln == f"{f}: required key '{k}' is missing" for f, k in suggested)]
    if len(keep) == 1:
        m = re.match(r"^field '([^']*)': (.*)$", keep[0])
        if m:
            return SpecError(m.group(2), field=m.group(1), source=source)
    return SpecError(f"{len(keep)} problems: " + "; ".join(keep), source=source)


def scenario_from_dict(data, source: str = "<dict>") -> Scenario:
    """Build a :class:`Scenario` from a parsed YAML mapping."""
    try:
        m = validate_file_model(S.ScenarioFile, data, source)
    except SpecError as err:
        raise _one_line(err, source) if "\n" in err.message else err from None
    if m.controller is not None:
        raise SpecError("this is a closed-loop scenario (it has a 'controller'); run it with "
                        "'attopt simulate'", field="controller", source=source)
    try:
        return _build(m, source)
    except SpecError as err:
        raise relocated(err, data, source) from None


def build_environment(o: S.OrbitModel) -> Environment:
    """The scenario's :class:`Environment` from its ``orbit`` section (circular orbit)."""
    with _At("orbit"):
        orbit = KeplerOrbit.circular(o.altitude_km * 1e3, np.deg2rad(o.inclination_deg),
                                     np.deg2rad(o.raan_deg), np.deg2rad(o.arg_latitude_deg))
        return (Environment(orbit) if o.epoch_jd is None
                else Environment.from_epoch(orbit, epoch_jd=o.epoch_jd))


def build_gyro(g: S.GyroModel) -> GyroSpec:
    """The gyro spec of a ``sensors.gyro`` section (SI)."""
    with _At("sensors.gyro"):
        return GyroSpec(arw_rad_sqrt_s=g.arw_rad_sqrt_s, rrw_rad_s_sqrt_s=g.rrw_rad_s_sqrt_s,
                        bias0_rad_s=np.array(g.bias_deg_h) * DEG_H, lsb_rad_s=g.lsb_rad_s,
                        rate_hz=g.rate_hz)


def build_sensors(sen: S.SensorsModel, clock_hz: float, clock_name: str = "the gyro rate"
                  ) -> dict:
    """The sensors of a ``sensors`` section other than the gyro, by name; every rate must
    divide ``clock_hz`` (the gyro rate of an estimation scenario, the loop rate of a closed
    loop)."""
    def _check(rate, field):
        check_divides(rate, clock_hz, field, clock_name)

    sensors = {}
    if sen.star_tracker is not None:
        with _At("sensors.star_tracker"):
            s = sen.star_tracker
            _check(s.rate_hz, "rate_hz")
            with _At("boresight_B"):
                mnt = Mounting.from_boresight(_unit(s.boresight_B, None),
                                              axis_S=StarTracker.BORESIGHT_S)
            sensors["star_tracker"] = StarTracker(
                mounting=mnt, fov_half_angle_rad=np.deg2rad(s.fov_half_angle_deg),
                sigma_cross_rad=s.sigma_cross_arcsec * ARCSEC,
                sigma_roll_rad=s.sigma_roll_arcsec * ARCSEC,
                sun_exclusion_rad=np.deg2rad(s.sun_exclusion_deg),
                earth_exclusion_rad=np.deg2rad(s.earth_exclusion_deg),
                max_rate_rad_s=np.deg2rad(s.max_rate_deg_s), rate_hz=s.rate_hz,
                sigma_centroid_m=s.sigma_centroid_um * 1e-6,
                focal_length_m=s.focal_length_mm * 1e-3, mag_limit=s.mag_limit,
                max_stars=s.max_stars, min_stars=min(3, s.max_stars))
    if sen.sun_sensor is not None:
        with _At("sensors.sun_sensor"):
            s = sen.sun_sensor
            _check(s.rate_hz, "rate_hz")
            with _At("boresight_B"):
                mnt = Mounting.from_boresight(_unit(s.boresight_B, None))
            sensors["sun_sensor"] = FourCellSunSensor(
                mounting=mnt, cell_tilt_rad=np.deg2rad(s.cell_tilt_deg),
                current_max_A=s.current_max_A, sigma_A=s.sigma_A,
                fov_half_angle_rad=np.deg2rad(s.fov_half_angle_deg), rate_hz=s.rate_hz)
    if sen.magnetometer is not None:
        with _At("sensors.magnetometer"):
            s = sen.magnetometer
            _check(s.rate_hz, "rate_hz")
            sensors["magnetometer"] = Magnetometer(sigma_T=s.sigma_nT * 1e-9,
                                                   bias_T=np.array(s.bias_nT) * 1e-9,
                                                   rate_hz=s.rate_hz)
    for i, e in enumerate(sen.extra):
        with _At(f"sensors.extra[{i}]"):
            name = e.name or e.type
            if name in sensors:
                raise SpecError(f"a second sensor named '{name}'; give each a distinct 'name'",
                                field="name")
            _check(e.rate_hz, "rate_hz")
            sensors[name] = build_extra_sensor(e)
    return sensors


def build_extra_sensor(e):
    """The :mod:`attopt.sensors` object of one ``sensors.extra`` entry (its keys are the
    class's own SI fields; ``boresight_B`` gives the mounting's boresight)."""
    import dataclasses
    import enum
    cls = S.EXTRA_SENSOR_CLASSES[e.type]
    kw = {}
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    for k, v in e.model_dump().items():
        if k in ("type", "name", "boresight_B"):
            continue
        d = defaults.get(k)
        if isinstance(d, enum.Enum):
            v = type(d)(v)
        elif isinstance(v, list):
            v = np.array(v, dtype=float)
            if isinstance(d, tuple):
                v = tuple(tuple(float(x) for x in row) for row in v) if v.ndim == 2 else \
                    tuple(float(x) for x in v)
        kw[k] = v
    if "boresight_B" in type(e).model_fields:
        with _At("boresight_B"):
            kw["mounting"] = Mounting.from_boresight(_unit(e.boresight_B, None))
    return cls(**kw)


def build_mekf(e: S.EstimatorModel, g: S.GyroModel):
    """``(MEKFConfig, initial_error_rad)`` of an ``estimator`` section with the gyro ``g``."""
    with _At("estimator.mekf"):
        k = e.mekf
        cfg = MEKFConfig(g.arw_rad_sqrt_s, g.rrw_rad_s_sqrt_s,
                         sigma0_att_rad=float(np.deg2rad(k.sigma0_att_deg)),
                         sigma0_bias_rad_s=float(k.sigma0_bias_deg_h * DEG_H), gating=k.gating,
                         gate_probability=k.gate_probability,
                         reset_after_rejections=k.reset_after_rejections,
                         underweighting=float(k.underweighting),
                         underweighting_ratio=float(k.underweighting_ratio))
        with _At("initial_error_axis_B"):
            axis = _unit(k.initial_error_axis_B, None)
        if k.initial_error_deg > 180:
            raise SpecError("must be at most 180 deg", field="initial_error_deg")
        err0 = axis * np.deg2rad(k.initial_error_deg)
    return cfg, err0


def _build(m: S.ScenarioFile, source: str) -> Scenario:
    if m.sensors.gyro is None:
        raise SpecError("required key 'gyro' is missing (an estimation scenario's filter is "
                        "driven by the gyro)", field="sensors")
    env = build_environment(m.orbit)
    q0 = rate = None
    if m.attitude.profile == "constant_rate":
        with _At("attitude.q0_BN"):
            q0 = check_unit_quaternion(np.array(m.attitude.q0_BN, float), tol=1e-3, field=None)
        rate = np.deg2rad(np.array(m.attitude.rate_deg_s, float))
    sen = m.sensors
    g = sen.gyro
    gyro = build_gyro(g)
    sensors = build_sensors(sen, g.rate_hz)
    if not sensors:
        raise SpecError("at least one of star_tracker, sun_sensor, magnetometer is needed "
                        "besides the gyro", field="sensors")
    e = m.estimator
    cfg, err0 = build_mekf(e, g)
    st_out = sen.star_tracker.output if sen.star_tracker is not None else "quaternion"
    vector_sensors = [n for n in ("star_tracker", "sun_sensor", "magnetometer") if n in sensors
                      and (n != "star_tracker" or st_out == "star_vectors")]
    wahba, wsens = None, ()
    if e.wahba is not None:
        with _At("estimator.wahba.sensors"):
            wsens = tuple(e.wahba.sensors or vector_sensors)
            for n in wsens:
                if n not in vector_sensors:
                    raise SpecError(f"'{n}' is not a configured vector sensor (vector sensors: "
                                    f"{', '.join(vector_sensors) or 'none'}; a star tracker "
                                    "counts with output: star_vectors)")
            if len(set(wsens)) != len(wsens):
                raise SpecError("a sensor is listed twice")
            if len({sensors[n].rate_hz for n in wsens}) > 1:
                raise SpecError("the Wahba sensors must share one rate (one problem per epoch)")
            if sum(n != "star_tracker" for n in wsens) < 2 and "star_tracker" not in wsens:
                raise SpecError("a Wahba problem needs two directions: list two vector sensors "
                                "or a star tracker with output: star_vectors")
        wahba = e.wahba.method
    if rate is not None:
        w = float(np.linalg.norm(rate))
        if w > gyro.range_rad_s:
            raise SpecError(f"body rate {np.rad2deg(w):g} deg/s exceeds the gyro range "
                            f"{np.rad2deg(gyro.range_rad_s):g} deg/s: the gyro would saturate "
                            "throughout", field="attitude.rate_deg_s")
        if w / g.rate_hz > np.pi / 2:
            raise SpecError(f"the body turns {np.rad2deg(w / g.rate_hz):g} deg per gyro sample "
                            "(more than 90 deg): raise sensors.gyro.rate_hz",
                            field="attitude.rate_deg_s")
    with _At("output.record_rate_hz"):
        check_divides(m.output.record_rate_hz, g.rate_hz, None)
    if m.output.settle_s >= m.duration_s:
        raise SpecError("must be shorter than duration_s", field="output.settle_s")
    # the run lasts K gyro periods; every sensor and the record need samples in it
    t_end = round(m.duration_s * g.rate_hz) / g.rate_hz
    for name, rate_hz in [(f"sensors.{n}.rate_hz", s.rate_hz) for n, s in sensors.items()] + [
            ("output.record_rate_hz", m.output.record_rate_hz)]:
        if np.floor(t_end * rate_hz + 1e-9) < 1:
            raise SpecError(f"{rate_hz:g} Hz gives no sample in the {m.duration_s:g} s run",
                            field=name)
    last_rec = np.floor(t_end * m.output.record_rate_hz + 1e-9) / m.output.record_rate_hz
    if last_rec < m.output.settle_s:
        raise SpecError(f"no recorded epoch after settle_s (last record at {last_rec:g} s); "
                        "shorten settle_s or raise output.record_rate_hz",
                        field="output.settle_s")
    if m.duration_s * g.rate_hz > 5e6:
        raise SpecError("more than 5 million gyro samples; shorten the run or lower the rate",
                        field="duration_s")
    return Scenario(name=m.name, description=m.description, source=source, seed=m.seed,
                    duration_s=float(m.duration_s), environment=env, profile=m.attitude.profile,
                    q0_BN=q0, rate_B_rad_s=rate, gyro=gyro, sensors=sensors, mekf=cfg,
                    initial_error_rad=err0, star_tracker_output=st_out, wahba_method=wahba,
                    wahba_sensors=wsens,
                    record_rate_hz=float(m.output.record_rate_hz),
                    settle_s=float(m.output.settle_s))


def load_scenario(path) -> Scenario:
    """Read and validate an estimation scenario file (YAML)."""
    path = Path(path)
    return scenario_from_dict(read_yaml(path), str(path))


def any_scenario_from_dict(data, source: str = "<dict>"):
    """An estimation :class:`Scenario` (no ``controller`` section) or a closed-loop
    :class:`attopt.simulation.build.SimulationScenario` (with one), from a parsed mapping."""
    try:
        m = validate_file_model(S.ScenarioFile, data, source)
    except SpecError as err:
        raise _one_line(err, source) if "\n" in err.message else err from None
    try:
        if m.controller is None:
            return _build(m, source)
        from attopt.simulation.build import build_simulation
        return build_simulation(m, data, source)
    except SpecError as err:
        raise relocated(err, data, source) from None


def load_any_scenario(path):
    """Read and validate a scenario file of either kind (see :func:`any_scenario_from_dict`)."""
    path = Path(path)
    return any_scenario_from_dict(read_yaml(path), str(path))


def validate_scenario_file(path) -> str:
    """Validate a scenario file (either kind) without running it; returns a one-line summary.
    Raises :class:`~attopt.errors.SpecError` naming the file and field (for ``attopt check``)."""
    sc = load_any_scenario(path)
    if isinstance(sc, Scenario):
        return (f"{path}: OK: estimation scenario '{sc.name}', {sc.duration_s:g} s, sensors: "
                f"gyro, {', '.join(sc.sensors)}")
    return sc.describe()

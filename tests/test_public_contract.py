"""The measure() contract for every public function of attopt.sensors, attopt.environment,
attopt.actuators, attopt.estimation (Wahba included) and attopt.mpc.allocation (issue 13,
item 6).

Each public function (and the public methods listed below) has one valid example call here. The
meta-test derives hostile calls from it -- every numeric argument in turn replaced by NaN, by
Inf, and (for arrays) given one extra element on its last axis -- and asserts the contract:
the call raises an :class:`attopt.errors.AttoptError` (``SpecError`` / ``DimensionError`` /
``NonFiniteError``) or returns a finite result; never another exception, never a Python warning,
never silent NaN. Out-of-domain calls listed per function must be refused. A new public function
without an entry fails :func:`test_every_public_function_is_covered`.

``inf_ok``: argument slots where ``inf`` is a documented input ("no limit"); the Inf variant
there may return ``inf`` (never NaN).
``flagged_ok``: the batch Wahba entry points with ``on_invalid="flag"`` announce a defective
problem in the result (``valid`` False, ``flags`` set) instead of raising: NaN/Inf variants may
return, but then every problem with a NaN field must be flagged invalid.
"""
from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import warnings

import numpy as np
import pytest

import attopt.actuators
import attopt.environment
import attopt.estimation
import attopt.mpc.allocation
import attopt.sensors
from attopt.errors import AttoptError
from attopt.sensors.base import Measurement

from attopt.actuators import cmg, magnetorquers as mtq, thrusters as thr, wheels
from attopt.environment import earth, magnetic_field as mf, orbit as orb, snapshot, stars, sun
from attopt.estimation import analytic, geometric, mekf, synthetic, wahba
from attopt.mpc.allocation import (CMGAllocator, MagneticAllocator, QPAllocator,
                                   ThrusterAllocator, WheelAllocator)
from attopt.mpc.allocation import geometry as ageo, qp as aqp, result as ares, shortcuts as ashort
from attopt.sensors import (base, gps_attitude as gps, gyro, horizon, sampling, spin_sun_sensor as ssun,
                            star_id, star_tracker as stt, sun_sensors as suns)

SKIP_MODULES = {"attopt.actuators.body_torque"}
rng = np.random.default_rng


class C:
    """One valid call ``fn(*args, **kwargs)``; ``bad`` lists (args, kwargs) that must be refused;
    ``nonfinite_ok``: the function documents non-finite outputs (e.g. ``inf`` = not visible);
    ``missing_ok``: a NaN measurement is documented as "no measurement" (the result says so in
    its status), so NaN/Inf variants need not raise."""

    def __init__(self, fn, *args, bad=(), nonfinite_ok=False, fixed=(), missing_ok=False,
                 flagged_ok=False, inf_ok=(), **kwargs):
        self.fn, self.args, self.kwargs, self.missing_ok = fn, args, kwargs, missing_ok
        self.flagged_ok, self.inf_ok = flagged_ok, set(inf_ok)
        self.bad, self.nonfinite_ok, self.fixed = bad, nonfinite_ok, set(fixed)

    @property
    def name(self):
        f = self.fn
        return getattr(f, "__qualname__", repr(f))


ORBIT = orb.KeplerOrbit.circular(700e3, np.deg2rad(97))
ENV = snapshot.Environment(ORBIT)
SNAP = ENV.at(np.array([0.0, 10.0]))
DIP = mf.TiltedDipole()
R_N = np.array([7.0e6, 0.0, 0.0])
Q = np.array([0.0, 0.0, 0.0, 1.0])
Q2 = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, np.sin(0.1), np.cos(0.1)]])
T2 = np.array([0.0, 10.0])
W2 = np.array([[0.0, 0.0, 0.01], [0.0, 0.0, 0.01]])
GSPEC = gyro.GyroSpec()
TRACKER = stt.StarTracker()
CAT = stars.synthetic_catalogue(500, seed=1)
CMG = cmg.CMGArraySpec.pyramid4(rotor_momentum_Nms=1.0, max_gimbal_rate_rad_s=1.0)
MTQ = mtq.MagnetorquerArraySpec([1.0, 1.0, 1.0])
THR = thr.ThrusterArraySpec.couples12(0.5, 1.0)
RW = wheels.WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.01, max_torque_Nm=0.1, max_momentum_Nms=1.0)
PWPF = thr.PWPFModulator()
MOUNT = base.Mounting()
MRG = gyro.MechanicalRateGyro(1.0, 0.01, 10.0, 0.5)
RIG = gyro.RateIntegratingGyro(1.0, 0.01, 0.5)
S_N = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8], [-0.6, 0.0, 0.8],
                [0.0, -0.6, 0.8]])
B_TRUE = np.array([0.3, 0.2, 0.9])
FRAC = ((S_N @ B_TRUE) / gps.GPS_L1_WAVELENGTH_M + 0.5) % 1.0 - 0.5
CFG = mekf.MEKFConfig(1e-5, 1e-8)
H_NORMALS = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.6, 0.8, 0.0]])
SUN_N = np.array([1.0, 0.0, 0.0])
IC1 = geometric.cone_intersection([1, 0, 0], 1.0, [0, 1, 0], 1.2)
IC2 = geometric.cone_intersection([1, 0, 0], 1.01, [0, 1, 0], 1.19)


# Wahba: two problems of three unit-vector pairs (b = A r, A a rotation about z)
_A = np.array([[np.cos(0.3), -np.sin(0.3), 0.0], [np.sin(0.3), np.cos(0.3), 0.0], [0, 0, 1.0]])
WR = np.array([[[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]], [[1.0, 0, 0], [0, 0.6, 0.8], [0, 1.0, 0]]])
WB = WR @ _A.T
WW = np.array([[1.0, 2.0, 0.5], [1.0, 1.0, 1.0]])
WQ = wahba.solve_wahba(WB, WR, WW).q_BN
WBM = wahba.attitude_profile_matrix(WB, WR, WW)

# allocation: the notes' pyramid (wheels), the CMG pyramid, coils + wheels, 12 thrusters
PYR_M = -RW.axes_B
PYR_LO, PYR_HI = np.full(4, -0.1), np.full(4, 0.1)
PYR_C = ageo.facet_normals(PYR_M)
PYR_H = ageo.support(PYR_C, PYR_M, PYR_LO, PYR_HI)
QPA = QPAllocator(PYR_M, PYR_LO, PYR_HI)
WA = WheelAllocator(RW, dt_s=0.1)
CA = CMGAllocator(CMG)
MA = MagneticAllocator(MTQ, RW)
TA = ThrusterAllocator(THR)
TA6 = ThrusterAllocator(THR, include_force=True)
T3 = np.array([0.05, -0.02, 0.03])
B_FIELD = np.array([1e-5, 2e-5, 3e-5])


def _mekf():
    return mekf.MEKF(CFG, Q)


def _gyro_meas():
    return gyro.simulate_gyro(GSPEC, np.arange(5) * 0.1, np.zeros(3), rng(0))


CASES = [
    # ---------------------------------------------------------------------- sensors.base
    C(base.perturb_direction, np.array([1.0, 0.0, 0.0]), 0.01, rng(0),
      bad=[((np.zeros(3), 0.01, rng(0)), {}), ((np.array([1.0, 0, 0]), -0.1, rng(0)), {})]),
    C(base.quantise, np.array([0.1, 0.2]), 0.05, bad=[((np.array([0.1]), -0.05), {})]),
    C(base.saturate, np.array([0.1, 2.0]), 1.0, bad=[((np.array([0.1]), -1.0), {})]),
    C(base.small_rotation_quat, np.array([0.1, 0.0, 0.0])),
    C(base.rotvec_from_quat, Q),
    C(base.rotvec_to_dcm, np.array([0.1, 0.0, 0.0])),
    C(base.prepare_inputs, T2, Q2, W2, SNAP),
    C(base.sample_times, 10.0, 0.0, 1.0, bad=[((0.0, 0.0, 1.0), {}), ((10.0, 1.0, 0.0), {}),
                                             ((1e300, 0.0, 1e10), {})]),
    C(base.check_nonneg, np.array([1.0]), "x"),
    C(base.check_positive, np.array([1.0]), "x"),
    C(base.check_finite, np.array([1.0]), "x"),
    C(base.check_vector, np.array([1.0, 2.0, 3.0]), 3, "x", fixed=[1]),
    C(base.check_dcm, np.eye(3), "A"),
    C(base.check_scale_and_coupling, GSPEC),
    C(base.vector_observations, __import__('attopt.sensors.magnetometer', fromlist=['x']).Magnetometer()
      .measure(0.0, Q, np.zeros(3), ENV.at(0.0), rng(0))),
    C(MOUNT.to_body, np.array([1.0, 0.0, 0.0])),
    C(MOUNT.axis_B, np.array([1.0, 0.0, 0.0]), bad=[((np.zeros(3),), {})]),
    C(MOUNT.true_sensor_from_inertial, Q),
    C(base.Mounting.from_boresight, np.array([1.0, 0.0, 0.0]),
      bad=[((np.zeros(3),), {})]),
    # ---------------------------------------------------------------------- gps
    C(gps.resolve_baseline, S_N, FRAC, float(np.linalg.norm(B_TRUE)),
      bad=[((S_N[:2], FRAC[:2], 1.0), {}), ((S_N, FRAC, 1.0), {"wavelength_m": -0.19}),
           ((np.tile(S_N[:1], (5, 1)), FRAC, 1.0), {}), ((S_N, FRAC, -1.0), {}),
           ((S_N, FRAC[:3], 1.0), {})]),
    C(gps.attitude_from_baselines, np.eye(3)[:2], np.eye(3)[:2],
      bad=[((np.zeros((2, 3)), np.eye(3)[:2]), {})]),
    C(gps.GpsConstellation().positions_N, 0.0),
    C(gps.GpsAttitudeSensor().visible_los_N, 0.0, Q, R_N),
    # ---------------------------------------------------------------------- gyro
    C(gyro.simulate_gyro, GSPEC, np.arange(5) * 0.1, np.zeros((5, 3)), rng(0),
      bad=[((GSPEC, np.arange(5) * 0.1, np.zeros((4, 3)), rng(0)), {}),
           ((GSPEC, np.array([0.0, 0.2, 0.1]), np.zeros(3), rng(0)), {})]),
    C(gyro.allan_deviation, np.random.default_rng(0).standard_normal(100), 0.1, [1, 2, 4],
      bad=[((np.ones(100), 0.0, [1]), {}), ((np.ones(100), -0.1, [1]), {}),
           ((np.ones(100), 0.1, [0]), {}), ((np.ones(100), 0.1, [80]), {})]),
    C(gyro.sagnac_time_difference, 0.1, 0.05, bad=[((0.1, -0.05), {}), ((0.1, 0.05, 0), {})]),
    C(gyro.rate_from_sagnac, 1e-15, 0.01, bad=[((1e-15, 0.0), {}), ((1e-15, 0.01, 0), {})]),
    C(MRG.steady_state_angle, 0.1), C(MRG.rate_from_angle, 0.01), C(MRG.rebalance_torque, 0.1),
    C(MRG.simulate, np.linspace(0, 1, 11), np.full(11, 0.1),
      bad=[((np.array([0.0, 0.5, 0.2]), np.zeros(3)), {}),
           ((np.linspace(0, 1, 11), np.zeros(5)), {})]),
    C(RIG.steady_state_rate, 0.1), C(RIG.rate_from_output_rate, 0.1),
    C(RIG.angle_from_output, 0.01),
    C(RIG.simulate, np.linspace(0, 1, 11), np.full(11, 0.1),
      bad=[((np.array([0.0, 0.5, 0.2]), np.zeros(3)), {})]),
    # ---------------------------------------------------------------------- horizon
    C(horizon.horizon_vector, 1.0, 0.5),
    C(horizon.horizon_angles, np.array([0.0, 0.6, 0.8]), bad=[((np.zeros(3),), {})]),
    C(horizon.nadir_angle_from_chord, 1.0, 0.8, 1.0, nonfinite_ok=True),
    C(horizon.ScanningHorizonSensor().chord, np.array([0.0, 0.6, 0.8]), 1.0,
      bad=[((np.zeros(3), 1.0), {})]),
    C(horizon.ScanningHorizonSensor().signal, 0.3, np.array([0.0, 0.6, 0.8]), 1.0),
    # ---------------------------------------------------------------------- sampling
    C(sampling.interpolate_truth, T2, Q2, W2, np.array([5.0]),
      bad=[((T2, Q2, W2, np.array([50.0])), {}), ((T2[::-1], Q2, W2, np.array([5.0])), {})]),
    C(sampling.sample_sensor, suns.CosineSunSensor(), ENV, T2, Q2, W2, rng(0)),
    # ---------------------------------------------------------------------- spin Sun sensor
    C(ssun.slit_delay_s, 0.3, 0.5, 1.0, bad=[((1.4, 1.2, 1.0), {}), ((0.3, 0.5, 0.0), {})]),
    C(ssun.sun_elevation_from_delay, 0.3, 0.5, 1.0, bad=[((0.3, 0.5, 0.0), {})]),
    C(ssun.sun_elevation_from_delay_with_errors, 0.3, 0.5, 1.0,
      bad=[((0.3, 2.0, 1.0), {}), ((0.3, 0.5, 0.0), {}), ((0.3, 0.5, 1.0), {"eps_rad": 2.0})]),
    C(ssun.slit_normals_S, 0.5, bad=[((2.0,), {})]),
    C(ssun.slit_crossing_azimuths, ssun.slit_normals_S(0.5), 0.3, nonfinite_ok=True,
      bad=[((np.zeros((2, 3)), 0.3), {})]),
    C(ssun.TwoSlitSpinSunSensor().pulse_interval, 0.3, 1.0),
    # ---------------------------------------------------------------------- star id / tracker
    C(star_id.identify_direct, CAT.unit_N[:3], Q, CAT, 0.01,
      bad=[((CAT.unit_N[:3], Q, CAT, -0.01), {})]),
    C(star_id.star_id_rates, TRACKER, 0.001, rng(0), n_frames=2,
      bad=[((TRACKER, 0.001, rng(0)), {"n_frames": 0}), ((TRACKER, -1.0, rng(0)), {})]),
    C(TRACKER.observe_stars, 0.0, Q, np.zeros(3), ENV.at(0.0), rng(0)),
    C(stt.focal_plane_project, np.array([0.0, 1.0, 0.0]), 0.05,
      bad=[((np.array([0.0, 1.0, 0.0]), 0.0), {}), ((np.array([0.0, 1.0, 0.0]), -0.05), {})]),
    C(stt.focal_plane_to_unit, 0.001, 0.002, 0.05,
      bad=[((0.001, 0.002, 0.0), {}), ((0.001, 0.002, -0.05), {})]),
    # ---------------------------------------------------------------------- Sun sensors
    C(suns.refraction_sun_angle, 0.0005, 0.002, 1.46,
      bad=[((0.0005, 0.0, 1.46), {}), ((0.0005, 0.002, 0.5), {})]),
    C(suns.gray_encode, 5, fixed=[0], bad=[((-1,), {})]),
    C(suns.gray_decode, 7, fixed=[0], bad=[((-1,), {})]),
    C(suns.digital_fov_rad, 7, fixed=[0], bad=[((0,), {}), ((7, -0.01), {})]),
    C(suns.sun_vector_from_cosines, H_NORMALS, H_NORMALS @ [0.6, 0.8, 0.0],
      bad=[((H_NORMALS[:2], np.ones(2)), {}), ((np.zeros((4, 3)), np.ones(4)), {})]),
    C(suns.albedo_fraction, np.eye(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0]),
      SUN_N, 1.0, 0.3, bad=[((np.eye(3), np.zeros(3), np.array([0.0, 0.0, -1.0]), SUN_N, 1.0,
                             0.3), {}), ((np.eye(3), np.array([0.0, 0.0, 1.0]),
                                          np.array([0.0, 0.0, -1.0]), SUN_N, 1.0, -0.3), {})]),
    C(suns.SunPresenceSensor().present, np.array([1.0, 0.0, 0.0]), 1.0),
    C(suns.DigitalSunSensor().strip_fractions, 0.1),
    C(suns.DigitalSunSensor().decode, np.zeros(8, dtype=int), fixed=[0]),
    C(suns.RefractiveSlitSunSensor().spot_offset_m, np.array([0.0, 0.1, 1.0])),
    # ---------------------------------------------------------------------- environment
    C(earth.nadir_N, R_N, bad=[((np.zeros(3),), {})]),
    C(earth.earth_angular_radius, R_N, bad=[((np.zeros(3),), {}), ((R_N * 0.5,), {}),
                                            ((R_N,), {"radius_m": -1.0})]),
    C(earth.gmst_rad, 2451545.0),
    C(earth.angle_between, np.array([1.0, 0, 0]), np.array([0.0, 1, 0]),
      bad=[((np.zeros(3), np.array([0.0, 1, 0])), {})]),
    C(DIP.field_N, R_N, 0.0, bad=[((np.zeros(3), 0.0), {}), ((R_N[:2], 0.0), {})]),
    C(mf.IGRFField().field_N, R_N, 0.0, bad=[((np.zeros(3), 0.0), {})]),
    C(ORBIT.state, 100.0),
    C(orb.KeplerOrbit.circular, 700e3, bad=[((-7e6,), {})]),
    C(snapshot.EnvironmentSnapshot.from_vectors, 0.0, R_N, SUN_N,
      bad=[((0.0, np.zeros(3), SUN_N), {})]),
    C(ENV.at, T2),
    C(snapshot.Environment.from_epoch, ORBIT, 2451545.0),
    C(stars.synthetic_catalogue, 10, fixed=[0], bad=[((-1,), {}), ((10,), {"mag_min": 7.0})]),
    C(stars.radec_to_unit, 0.1, 0.2),
    C(stars.unit_to_radec, np.array([1.0, 0.0, 0.0]), bad=[((np.zeros(3),), {})]),
    C(stars.load_default_catalogue),
    C(stars.StarCatalogue.from_radec, [1, 2], [0.1, 0.2], [0.0, 0.1], [3.0, 4.0], fixed=[0],
      bad=[(([1, 2], [0.1], [0.0, 0.1], [3.0, 4.0]), {})]),
    C(CAT.brighter_than, 4.0),
    C(CAT.in_cone, np.array([1.0, 0.0, 0.0]), 0.2, bad=[((np.zeros(3), 0.2), {})]),
    C(sun.julian_date, 2026, 1, 1, fixed=[0, 1, 2],
      bad=[((2026, 13, 1), {}), ((2026, 1, 0), {}), ((2026, 1, 1, 25), {})]),
    C(sun.sun_position_N, 2451545.0),
    C(sun.sun_direction_N, 2451545.0),
    C(sun.shadow_fraction, R_N, sun.sun_position_N(2451545.0)),
    C(sun.SunModel().jd, 0.0), C(sun.SunModel().position_N, 0.0),
    C(sun.SunModel().direction_N, 0.0), C(sun.SunModel().illumination, 0.0, R_N),
    # ---------------------------------------------------------------------- actuators
    C(cmg.cmg_part, CMG, nonfinite_ok=True),  # infinite bounds = unbounded states
    C(cmg.steer_pinv, CMG, np.full(4, 0.3), np.array([0.1, 0.0, 0.0]),
      bad=[((CMG, np.zeros(3), np.zeros(3)), {})]),
    C(cmg.steer_sr, CMG, np.full(4, 0.3), np.array([0.1, 0.0, 0.0]),
      bad=[((CMG, np.full(4, 0.3), np.zeros(3)), {"lambda0": -1.0})]),
    C(cmg.steer_null_motion, CMG, np.full(4, 0.3), np.array([0.1, 0.0, 0.0])),
    C(CMG.momentum, np.full(4, 0.3)), C(CMG.jacobian, np.full(4, 0.3)),
    C(CMG.momentum_columns, np.full(4, 0.3)),
    C(CMG.singularity_measure, np.full(4, 0.3)), C(CMG.singular_direction, np.full(4, 0.3)),
    C(CMG.momentum_envelope, np.array([[1.0, 0.0, 0.0]]), bad=[((np.zeros((1, 3)),), {})]),
    C(CMG.saturation_gimbal_angles, np.array([1.0, 0.0, 0.0]), bad=[((np.zeros(3),), {})]),
    C(mtq.magnetorquer_part, MTQ, ORBIT),
    C(mtq.cross_product_law, np.array([1e-4, 0, 0]), np.array([0.0, 2e-5, 0.0]),
      bad=[((np.array([1e-4, 0, 0]), np.zeros(3)), {})]),
    C(mtq.two_axis_law, np.array([1e-4, 0, 0]), np.array([1e-5, 2e-5, 1e-5]), nonfinite_ok=False,
      bad=[((np.array([1e-4, 0, 0]), np.array([1e-5, 2e-5, 1e-5])), {"unused_axis": 3})]),
    C(mtq.hybrid_law, np.array([1e-4, 0, 0]), np.array([1e-5, 2e-5, 1e-5])),
    C(mtq.bdot_law, np.array([1e-7, 0, 0]), 1e4, bad=[((np.array([1e-7, 0, 0]), -1.0), {})]),
    C(mtq.bdot_bang_bang, np.array([1e-7, 0, 0]), MTQ),
    C(mtq.dumping_sign_law, np.array([0.1, 0, 0]), np.eye(3), np.array([1e-5, 2e-5, 1e-5]),
      1e-3, MTQ),
    C(mtq.dumping_proportional_law, np.array([0.1, 0, 0]), np.eye(3),
      np.array([1e-5, 2e-5, 1e-5]), 0.01, MTQ),
    C(mtq.field_body, Q, 0.0, ORBIT),
    C(MTQ.dipole_B, np.ones(3)), C(MTQ.torque_B, np.ones(3), np.array([1e-5, 2e-5, 1e-5])),
    C(MTQ.saturate, np.full(3, 2.0)), C(MTQ.coil_dipoles, np.ones(3)),
    C(thr.thruster_part, THR),
    C(thr.generalized_inverse, THR.torque_matrix, np.array([0.1, 0.0, 0.0]),
      bad=[((THR.torque_matrix, np.array([0.1, 0.0, 0.0]), np.arange(1.0, 13.0)), {})]),
    C(thr.positive_null_vector, THR.torque_matrix),
    C(thr.pwm_on_times, np.array([0.5, 1.0]), 1.0, 0.1,
      bad=[((np.array([0.5]), 1.0, 0.1), {"min_on_time_s": 0.15}),
           ]),
    C(PWPF.simulate, np.full(20, 0.5), 0.01, bad=[((np.full(5, -0.5), 0.01), {})]),
    C(thr.firing_arc_efficiency, 0.5, bad=[((4.0,), {}), ((-0.5,), {})]),
    C(thr.spin_pulse_impulse, 10.0, 1.0, 0.3, 1.0),
    C(THR.generalized_inverse, np.array([0.1, 0.0, 0.0])),
    C(THR.propellant_rate, np.ones(12), bad=[((-np.ones(12),), {})]),
    C(wheels.wheel_part, RW),
    C(wheels.zonotope_radius, RW.axes_B, np.full(4, 0.1), np.array([1.0, 0.0, 0.0]),
      bad=[((RW.axes_B, -np.full(4, 0.1), np.array([1.0, 0, 0])), {}),
           ((RW.axes_B, np.full(4, 0.1), np.zeros(3)), {})]),
    C(RW.pinv), C(RW.controllability),
    C(RW.max_torque_along, np.array([1.0, 0.0, 0.0])),
    C(RW.max_momentum_along, np.array([1.0, 0.0, 0.0])),
    C(RW.torque_support, np.array([1.0, 0.0, 0.0])),
    C(RW.momentum_support, np.array([1.0, 0.0, 0.0])),
    C(RW.relative_speed, np.full(4, 0.1), np.zeros(3)),
    C(RW.friction_torque, np.full(4, 10.0)),
    C(RW.torque_bounds, np.full(4, 0.1), np.zeros(3)),
    C(RW.saturate, np.full(4, 0.2), np.full(4, 0.1), np.zeros(3)),
    # ---------------------------------------------------------------------- estimation
    C(analytic.farrenkopf_steady_state, 1e-4, 1e-5, 1e-8, 0.1,
      bad=[((1e-4, 1e-5, 1e-8, 0.0), {}), ((-1e-4, 1e-5, 1e-8, 0.1), {})]),
    C(geometric.cone_intersection, np.array([1.0, 0, 0]), 1.0, np.array([0.0, 1, 0]), 1.2,
      bad=[((np.zeros(3), 1.0, np.array([0.0, 1, 0]), 1.2), {}),
           ((np.array([1.0, 0, 0]), 4.0, np.array([0.0, 1, 0]), 1.2), {})],
      nonfinite_ok=True),
    C(geometric.resolve_ambiguity, IC1, IC2),
    C(mekf.rotation_vector, Q),
    C(lambda w, dt: _mekf().propagate(w, dt), np.array([0.0, 0.0, 0.01]), 0.1,
      bad=[((np.zeros(3), -0.1), {})]),
    # NaN / zero measurements are "missing" by the MEKF's design (status MISSING, nis NaN)
    C(lambda b, r, s: _mekf().update_vector(b, r, s), np.array([1.0, 0, 0]),
      np.array([1.0, 0, 0]), 1e-3, missing_ok=True,
      bad=[((np.array([1.0, 0, 0]), np.array([1.0, 0, 0]), 0.0), {}),
           ((np.array([1.0, 0, 0]), np.zeros(3), 1e-3), {})]),
    C(lambda q, s: _mekf().update_quaternion(q, s), Q, 1e-3, missing_ok=True,
      bad=[((Q, -1e-3), {}), ((np.zeros(4), 1e-3), {})]),
    C(lambda q: _mekf().reset_attitude(q), Q, bad=[((np.zeros(4),), {})]),
    C(lambda P: _mekf().reset_covariance(P), np.eye(6) * 1e-4,
      bad=[((-np.eye(6),), {}), ((np.eye(5),), {})]),
    C(synthetic.constant_rate_run, 1.0, 0.1, np.array([0.0, 0.0, 0.01]), 1e-5, 1e-8, rng(0),
      bad=[((1.0, 0.0, np.zeros(3), 1e-5, 1e-8, rng(0)), {}),
           ((1.0, 0.1, np.zeros(3), -1e-5, 1e-8, rng(0)), {})]),
    C(synthetic.star_tracker_quaternions, Q2, 1e-4, rng(0), bad=[((Q2, -1e-4, rng(0)), {})]),
    C(synthetic.vector_measurements, Q2, np.array([1.0, 0, 0]), 1e-3, rng(0),
      bad=[((Q2, np.zeros(3), 1e-3, rng(0)), {}), ((Q2, np.array([1.0, 0, 0]), -1.0, rng(0)),
                                                   {})]),
]

CASES += [
    # ---------------------------------------------------------------------- Wahba
    C(wahba.solve_wahba, WB, WR, WW,
      bad=[((WB, WR, WW), {"method": "nope"}), ((WB, WR, -WW), {}), ((WB[:, :1], WR[:, :1]), {}),
           ((WB, WR, WW), {"unit_tol": -1.0}), ((WB, WR, WW), {"min_angle_rad": 4.0}),
           ((WB, WR[:1]), {}), ((WB, WR, WW[:, :2]), {}), ((WB * 2, WR, WW), {})]),
    C(wahba.solve_wahba, WB, WR, WW, on_invalid="flag", flagged_ok=True,
      bad=[((WB, WR, WW), {"on_invalid": "flag", "unit_tol": np.nan}),
           ((WB, WR[:1]), {"on_invalid": "flag"})]),
    *[C(getattr(wahba, m), WB, WR, WW, bad=[((WB, WR, WW[:, :2]), {}),
                                            ((WB, WR, WW), {"min_angle_rad": np.nan})])
      for m in ("wahba_svd", "q_method", "quest", "quest_gibbs", "triad", "triad_symmetric",
                "algebraic")],
    C(wahba.attitude_profile_matrix, WB, WR, WW,
      bad=[((WB, WR, -WW), {}), ((WB, WR[:1], WW), {}), ((WB, WR, WW[:, :2]), {}),
           ((WB[..., :2], WR[..., :2], WW), {})]),
    C(wahba.davenport_matrix, WBM, bad=[((WBM[:, :2],), {}), ((np.ones(3),), {})]),
    C(wahba.wahba_covariance, WB, WW,
      bad=[((WB, -WW), {}), ((WB, WW[:, :2]), {}), ((WB, WW), {"on_invalid": "x"}),
           ((WB * np.nan, WW), {})]),
    C(wahba.wahba_loss, WQ, WB, WR, WW,
      bad=[((np.zeros((2, 4)), WB, WR, WW), {}), ((WQ[:1], WB, WR, WW), {}),
           ((WQ, WB, WR, -WW), {}), ((WQ, WB, WR[:1], WW), {})]),
    # ---------------------------------------------------------------------- allocation
    C(ageo.weighted_pinv, PYR_M, np.ones(4),
      bad=[((PYR_M, -np.ones(4)), {}), ((PYR_M, np.zeros(4)), {}), ((PYR_M, np.ones(1)), {}),
           ((PYR_M[0],), {})]),
    C(ageo.facet_normals, PYR_M, bad=[((PYR_M[:1],), {}), ((PYR_M[0],), {}),
                                      ((PYR_M, (np.array([0]), np.array([7]))), {})]),
    C(ageo.support, PYR_C, PYR_M, PYR_LO, PYR_HI, inf_ok=(2, 3),
      bad=[((PYR_C, PYR_M, PYR_HI, PYR_LO), {}), ((PYR_C[:, :2], PYR_M, PYR_LO, PYR_HI), {}),
           ((PYR_C, PYR_M, PYR_LO[:3], PYR_HI), {})]),
    C(ageo.ray_scale, PYR_C, PYR_H, T3, inf_ok=(1,),
      bad=[((PYR_C, PYR_H[:-1], T3), {}), ((PYR_C, PYR_H, T3[:2]), {})]),
    C(ageo.lp_scale, T3, PYR_M, PYR_LO, PYR_HI, inf_ok=(2, 3),
      bad=[((T3, PYR_M, PYR_LO, PYR_HI, -1.0), {}), ((T3, PYR_M, -PYR_LO, PYR_HI), {}),
           ((T3[:2], PYR_M, PYR_LO, PYR_HI), {})]),
    C(ashort.active_set, PYR_M, np.ones(4), np.zeros(4), T3, PYR_LO, PYR_HI, 0.2, inf_ok=(4, 5),
      bad=[((PYR_M, -np.ones(4), np.zeros(4), T3, PYR_LO, PYR_HI, 0.2), {}),
           ((PYR_M, np.ones(4), -np.ones(4), T3, PYR_LO, PYR_HI, 0.2), {}),
           ((PYR_M, np.ones(4), np.zeros(4), T3, PYR_LO, PYR_HI, 0.0), {}),
           ((PYR_M, np.ones(4), np.zeros(4), T3, PYR_LO, PYR_HI, 0.2, 0), {}),
           ((PYR_M, np.ones(3), np.zeros(4), T3, PYR_LO, PYR_HI, 0.2), {})]),
    C(ashort.facet_vertex, PYR_M, PYR_C[0], PYR_H[0] * PYR_C[0], PYR_LO, PYR_HI, inf_ok=(3, 4),
      bad=[((PYR_M, np.zeros(3), T3, PYR_LO, PYR_HI), {}),
           ((PYR_M, PYR_C[0], T3, PYR_HI, PYR_LO), {})]),
    C(ashort.refine_least_squares, PYR_M, np.full(4, 0.1), T3 * 10, PYR_LO, PYR_HI, inf_ok=(3, 4),
      bad=[((PYR_M, np.full(4, 0.5), T3, PYR_LO, PYR_HI), {}),
           ((PYR_M, np.full(3, 0.1), T3, PYR_LO, PYR_HI), {})]),
    C(ares.vector_norm, np.array([3.0, 4.0]), bad=[((np.ones((2, 2)),), {})]),
    C(aqp.available_backends),
    C(aqp.make_backend, "daqp", fixed=[0],
      bad=[(("daqp",), {"eps": 0.0}), (("daqp",), {"max_iter": 0}), (("nope",), {}),
           (("daqp",), {"max_iter": 1.5})]),
    # the allocators' public methods (inline checks: allocate() is the timed hot path)
    C(QPA.allocate, T3, bad=[((T3[:2],), {}), ((T3,), {"lower": PYR_LO[:3]}),
                             ((T3,), {"M": PYR_M[:, :3]})]),
    C(QPA.max_scale, T3, bad=[((T3[:2],), {})]),
    C(QPA.pinv_clipped, T3, bad=[((T3[:2],), {}), ((T3,), {"lower": PYR_LO[:3]})]),
    C(WA.allocate, T3, np.zeros(4), np.zeros(3), bad=[((T3[:2],), {})]),
    C(WA.limits, np.zeros(4), np.zeros(3)),
    C(WA.pinv_clipped, T3, np.zeros(4), np.zeros(3)),
    C(CA.allocate, T3, np.full(4, 0.3), bad=[((T3, np.full(3, 0.3)), {})]),
    C(MA.allocate, T3 * 1e-3, B_FIELD, bad=[((T3, B_FIELD[:2]), {})]),
    C(lambda r: MA.split(r), MA.allocate(T3 * 1e-3, B_FIELD)),
    C(TA.allocate, T3, bad=[((T3, T3), {}), ((T3[:2],), {})]),
    C(TA6.allocate, T3, np.array([0.1, 0.0, 0.0]), bad=[((T3, T3[:2]), {})]),
    C(TA.propellant_rate, TA.allocate(T3)),
]

# public functions deliberately without an entry (and why)
EXEMPT = {}


def _public_functions():
    out = {}
    for pkg in (attopt.sensors, attopt.environment, attopt.actuators, attopt.estimation,
                attopt.mpc.allocation):
        for m in pkgutil.iter_modules(pkg.__path__):
            name = f"{pkg.__name__}.{m.name}"
            if m.name.startswith("_") or name in SKIP_MODULES:
                continue
            mod = importlib.import_module(name)
            for n in getattr(mod, "__all__", ()):
                obj = getattr(mod, n)
                if inspect.isfunction(obj) and obj.__module__ == name:
                    out[f"{name}.{n}"] = obj
    return out


def test_every_public_function_is_covered():
    covered = {c.fn for c in CASES}
    missing = [k for k, f in _public_functions().items() if f not in covered and k not in EXEMPT]
    assert not missing, f"public functions without a contract entry: {missing}"


def _finite(x, path="result"):
    """Raise AssertionError naming the first non-finite float in a result."""
    if isinstance(x, Measurement) or x is None or isinstance(x, (str, bytes, bool)):
        return
    if isinstance(x, np.ndarray):
        if x.dtype.kind in "fc":
            assert np.all(np.isfinite(x)), f"{path} has non-finite values"
        return
    if isinstance(x, (float, np.floating)):
        assert np.isfinite(x), f"{path} is {x}"
        return
    if isinstance(x, (tuple, list)):
        for i, v in enumerate(x):
            _finite(v, f"{path}[{i}]")
        return
    if isinstance(x, dict):
        for k, v in x.items():
            _finite(v, f"{path}[{k!r}]")
        return
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        for f in dataclasses.fields(x):
            _finite(getattr(x, f.name), f"{path}.{f.name}")


def _no_nan(x, label, failures):
    if isinstance(x, (tuple, list)):
        for v in x:
            _no_nan(v, label, failures)
    elif isinstance(x, (np.ndarray, float, np.floating)) and np.any(np.isnan(x)):
        failures.append(f"{label}: NaN result")


def _is_numeric(v):
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float, np.integer, np.floating)):
        return True
    if isinstance(v, (list, tuple)) and v and all(isinstance(e, (int, float)) for e in v):
        return True
    return isinstance(v, np.ndarray) and v.dtype.kind in "fi" and v.size > 0


def _variants(case):
    """(label, args, kwargs) of hostile calls derived from the valid one."""
    slots = [(i, v) for i, v in enumerate(case.args) if i not in case.fixed]
    slots += [(k, v) for k, v in case.kwargs.items()]
    for key, v in slots:
        if not _is_numeric(v):
            continue
        a = np.asarray(v, dtype=float)
        changes = [("nan", np.full(a.shape, np.nan) if a.ndim else float("nan")),
                   ("inf", np.full(a.shape, np.inf) if a.ndim else float("inf"))]
        if a.ndim:
            changes.append(("shape", np.concatenate([a, a[..., :1]], axis=-1)))
        for label, new in changes:
            args, kwargs = list(case.args), dict(case.kwargs)
            if isinstance(key, int):
                args[key] = new
            else:
                kwargs[key] = new
            yield f"{label}@{key}", tuple(args), kwargs


def _call(fn, args, kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(all="raise"):
            return fn(*args, **kwargs)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_valid_call_is_finite(case):
    out = _call(case.fn, case.args, case.kwargs)
    if not case.nonfinite_ok:
        _finite(out)


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_hostile_arguments_are_refused_or_give_finite_results(case):
    failures = []
    for label, args, kwargs in _variants(case):
        try:
            out = _call(case.fn, args, kwargs)
        except AttoptError:
            continue
        except Exception as exc:  # noqa: BLE001 - the point of the test
            failures.append(f"{label}: {type(exc).__name__}: {str(exc)[:120]}")
            continue
        if label.startswith("inf@") and label[4:] in {str(k) for k in case.inf_ok}:
            _no_nan(out, label, failures)
            continue
        if label.startswith(("nan", "inf")) and case.flagged_ok:
            nan_q = np.isnan(np.atleast_2d(out.q_BN)).any(-1)
            if np.any(nan_q & np.atleast_1d(out.valid)):
                failures.append(f"{label}: NaN attitude marked valid")
            elif np.all(np.atleast_1d(out.valid)):
                failures.append(f"{label}: accepted and flagged valid")
            continue
        if label.startswith(("nan", "inf")) and case.missing_ok:
            assert getattr(getattr(out, "status", None), "name", "") == "MISSING", out
            continue
        if label.startswith(("nan", "inf")) and case.nonfinite_ok:
            # documented non-finite outputs: a non-finite input must still be refused
            failures.append(f"{label}: accepted")
            continue
        try:
            _finite(out)
        except AssertionError as exc:
            failures.append(f"{label}: {exc}")
    assert not failures, "; ".join(failures)


@pytest.mark.parametrize("case", [c for c in CASES if c.bad], ids=[c.name for c in CASES if c.bad])
def test_out_of_domain_arguments_are_refused(case):
    failures = []
    for args, kwargs in case.bad:
        try:
            out = _call(case.fn, args, kwargs)
        except AttoptError:
            continue
        except Exception as exc:  # noqa: BLE001
            failures.append(f"{args!r:.60} {kwargs}: {type(exc).__name__}: {str(exc)[:100]}")
            continue
        failures.append(f"{args!r:.80} {kwargs}: accepted, returned {out!r:.60}")
    assert not failures, "; ".join(failures)


# ----------------------------------------------------------------------------- the issue's cases

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from attopt.errors import DimensionError, NonFiniteError, SpecError  # noqa: E402


def test_issue_examples_are_refused_with_the_argument_named():
    cases = [
        (lambda: DIP.field_N([0.0, 0.0, 0.0], 0.0), SpecError, "r_N"),
        (lambda: DIP.field_N([7e6, 0.0], 0.0), DimensionError, "r_N"),
        (lambda: DIP.field_N([np.nan, 0.0, 7e6], 0.0), NonFiniteError, "r_N"),
        (lambda: gyro.simulate_gyro(GSPEC, np.arange(5) * 0.1, np.zeros((4, 3)), rng(0)),
         DimensionError, None),
        (lambda: gps.resolve_baseline(np.tile(S_N[:1], (5, 1)), FRAC, 1.0), SpecError, "S_N"),
        (lambda: gps.resolve_baseline(S_N[:2], FRAC[:2], 1.0), SpecError, "S_N"),
        (lambda: gps.resolve_baseline(S_N, FRAC, 1.0, wavelength_m=-0.19), SpecError,
         "wavelength_m"),
        (lambda: ssun.sun_elevation_from_delay_with_errors(0.3, 2.0, 1.0), SpecError, "theta_rad"),
        (lambda: gyro.allan_deviation(np.full(100, np.nan), 0.1, [1]), NonFiniteError, "rate"),
        (lambda: gyro.allan_deviation(np.ones(100), 0.0, [1]), SpecError, "dt_s"),
        (lambda: stt.focal_plane_to_unit(0.001, 0.002, 0.0), SpecError, "focal_length_m"),
        (lambda: horizon.horizon_angles([0.0, 0.0, 0.0]), SpecError, "h_S"),
        (lambda: thr.firing_arc_efficiency(4.0), SpecError, "half_arc_rad"),
        (lambda: thr.generalized_inverse(THR.torque_matrix, [0.1, 0.0, 0.0],
                                         np.arange(1.0, 13.0)), SpecError, "w"),
        (lambda: PWPF.simulate([0.5, -0.5], 0.01), SpecError, "command"),
        (lambda: thr.pwm_on_times([2.0, 1.8, 1.2], 2.0, 0.1, min_on_time_s=0.15), SpecError,
         "min_on_time_s"),
    ]
    for call, kind, field in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(kind) as ei:
                call()
        if field is not None:
            assert getattr(ei.value, "field", None) == field, str(ei.value)


def test_firing_arc_efficiency_closed_forms_and_spin_pulse_agree():
    assert thr.firing_arc_efficiency(0.0) == 1.0
    assert thr.firing_arc_efficiency(np.pi / 2) == pytest.approx(2 / np.pi, rel=1e-15)
    assert abs(thr.firing_arc_efficiency(np.pi)) < 1e-15
    # the impulse of a pulse over +-phi is F R 2 phi / omega times the efficiency
    phi, F, R, w = 0.7, 10.0, 1.5, 2.0
    imp = np.linalg.norm(thr.spin_pulse_impulse(F, R, phi, w))
    assert imp == pytest.approx(F * R * 2 * phi / w * thr.firing_arc_efficiency(phi), rel=1e-14)


def test_generalized_inverse_with_a_true_null_vector_reproduces_the_torque():
    R = THR.torque_matrix
    w = THR.positive_null_vector()
    for T in ([0.1, 0.0, 0.0], [0.0, -0.2, 0.05], [0.3, 0.3, -0.3]):
        F = thr.generalized_inverse(R, T, w)
        assert np.all(F >= 0) and np.allclose(R @ F, T, atol=1e-12)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(F=st.lists(st.floats(-1.0, 3.0), min_size=1, max_size=6),
       period=st.floats(0.01, 1.0), frac=st.floats(0.0, 1.0))
def test_pwm_on_times_never_exceed_the_period(F, period, frac):
    """With a minimum on-time within the period, every on-time is in [0, period], equals the
    exact duty cycle where that is at least t_min, and is 0 or t_min below it."""
    tmin = frac * period
    ton = thr.pwm_on_times(np.array(F), 2.0, period, min_on_time_s=tmin)
    exact = np.clip(np.array(F) / 2.0, 0, 1) * period
    assert np.all((ton >= 0) & (ton <= period * (1 + 1e-12)))
    long = exact >= tmin
    assert np.allclose(ton[long], exact[long], rtol=0, atol=1e-15)
    assert np.all(np.isin(ton[~long], [0.0, tmin]))


def test_wahba_and_allocation_examples_of_the_issue_are_refused_with_the_argument_named():
    """The defects found in wahba.py and attopt.mpc.allocation (silent NaN, raw numpy errors,
    negative weights accepted) now end in named errors."""
    M = PYR_M
    cases = [
        (lambda: wahba.attitude_profile_matrix(WB * np.nan, WR, WW), NonFiniteError, "b_B"),
        (lambda: wahba.attitude_profile_matrix(WB, WR, WW[:, :2]), DimensionError, "weights"),
        (lambda: wahba.attitude_profile_matrix(WB, WR[:1], WW), DimensionError, "r_N"),
        (lambda: wahba.davenport_matrix(WBM * np.nan), NonFiniteError, "B"),
        (lambda: wahba.davenport_matrix(WBM[:, :2]), DimensionError, "B"),
        (lambda: wahba.wahba_loss(WQ, WB, WR[:1], WW), DimensionError, "r_N"),
        (lambda: wahba.wahba_loss(WQ[:1], WB, WR, WW), DimensionError, "q_BN"),
        (lambda: wahba.wahba_loss(WQ * np.nan, WB, WR, WW), NonFiniteError, "q_BN"),
        (lambda: wahba.wahba_loss(WQ, WB * np.nan, WR, WW), NonFiniteError, "b_B"),
        (lambda: wahba.solve_wahba(WB, WR, WW, unit_tol=np.nan), SpecError, "unit_tol"),
        (lambda: wahba.solve_wahba(WB, WR, WW, on_invalid="flag", min_angle_rad=-1.0),
         SpecError, "min_angle_rad"),
        (lambda: ageo.weighted_pinv(M * np.nan), NonFiniteError, "M"),
        (lambda: ageo.weighted_pinv(M, np.ones(3)), DimensionError, "weights"),
        (lambda: ageo.weighted_pinv(M, np.ones(1)), DimensionError, "weights"),  # no broadcast
        (lambda: ageo.weighted_pinv(M, -np.ones(4)), SpecError, "weights"),
        (lambda: ageo.ray_scale(PYR_C, PYR_H[:3], T3), DimensionError, "h"),  # no zip truncation
    ]
    for call, kind, field in cases:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(kind) as ei:
                call()
        assert getattr(ei.value, "field", None) == field, str(ei.value)


def test_wahba_flag_mode_still_flags_per_problem_defects_instead_of_raising():
    b = WB.copy()
    b[1, 0] = np.nan
    sol = wahba.solve_wahba(b, WR, WW, on_invalid="flag")
    assert sol.valid.tolist() == [True, False]
    assert sol.flags[1] & wahba.WahbaFlag.NONFINITE and np.all(np.isnan(sol.q_BN[1]))
    # the good problem is solved exactly (noise-free: b = A r)
    assert np.allclose(wahba.wahba_loss(sol.q_BN[:1], WB[:1], WR[:1], WW[:1]), 0.0, atol=1e-12)


def test_checked_weighted_pinv_agrees_with_numpy_pinv_and_the_kkt_closed_form():
    """Independent implementations: numpy's SVD pseudo-inverse for unit weights, and the
    minimum-effort KKT solution W^-1 M^T (M W^-1 M^T)^-1 for positive weights."""
    w = np.array([1.0, 2.0, 0.5, 4.0])
    np.testing.assert_allclose(ageo.weighted_pinv(PYR_M), np.linalg.pinv(PYR_M), atol=1e-14)
    Wi = np.diag(1 / w)
    ref = Wi @ PYR_M.T @ np.linalg.inv(PYR_M @ Wi @ PYR_M.T)
    np.testing.assert_allclose(ageo.weighted_pinv(PYR_M, w), ref, atol=1e-13)
    # the allocator's hot path uses the same (unchecked) function: same answer
    r = WheelAllocator(RW, weights=w).allocate(T3)
    np.testing.assert_allclose(r.u, ref @ T3, atol=1e-14)

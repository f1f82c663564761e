"""NMPC references: no unwinding at 170 deg and back (and the long-way representative),
tracking a slew Solution with its feed-forward, inertial/nadir pointing."""
import dataclasses

import numpy as np
import pytest

from attopt.dynamics.integrators import rk4_step_function
from attopt.dynamics.quaternion import (quat_angle, quat_error, quat_from_axis_angle,
                                        quat_rotate_to_inertial)
from attopt.mpc.nmpc import (AttitudeReference, NMPC, NMPCSolver, PointingReference,
                             TrajectoryReference)
from attopt.mpc.nmpc.b2 import b2_plant, b2_spec

AXIS = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])


def _fly(ctl, plant, x, t0, steps, dt=0.5, sub=10):
    sim = rk4_step_function(plant.ode, 1)
    xs = [x]
    for k in range(steps):
        t = t0 + k * dt
        r = ctl.step(t, x)
        assert r.ok, r.detail
        for m in range(sub):
            x = np.asarray(sim(x, r.u, t + m * dt / sub, dt / sub)).ravel()
            xs.append(x)
    return x, np.array(xs)


def test_170_deg_and_back_never_unwinds():
    """Regulate identity -> 170 deg -> identity: the angle to the current target never exceeds
    the initial error (170 deg), in both directions, whatever the quaternion sign handed in."""
    plant = b2_plant()
    spec = dataclasses.replace(b2_spec(), horizon_intervals=12)
    q170 = quat_from_axis_angle(AXIS, np.deg2rad(170.0))
    ctl = NMPC(plant, spec, AttitudeReference(q170))
    x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    x, xs = _fly(ctl, plant, x, 0.0, 110)
    err = np.degrees(quat_angle(quat_error(q170, xs[:, :4])))
    assert err[0] == pytest.approx(170.0)
    assert np.all(err <= 170.0 + 1e-6)
    assert err[-1] < 0.5  # it got there
    # and back, with the state handed over with the opposite quaternion sign
    ctl.set_reference(AttitudeReference(np.array([0, 0, 0, 1.0])))
    x = x.copy()
    x[:4] = -x[:4]
    x, xs2 = _fly(ctl, plant, x, 55.0, 110)
    back = np.degrees(quat_angle(xs2[:, :4]))
    assert back[0] > 169.0
    assert np.all(back <= back[0] + 1e-6)
    assert back[-1] < 0.5


def test_190_deg_reference_goes_the_short_way():
    """A 190 deg reference about AXIS is 170 deg about -AXIS: the rotation taken is the short
    one (the path never passes 170 deg from the start and never rotates the long way)."""
    plant = b2_plant()
    spec = dataclasses.replace(b2_spec(), horizon_intervals=12)
    q190 = quat_from_axis_angle(AXIS, np.deg2rad(190.0))
    ctl = NMPC(plant, spec, AttitudeReference(q190))
    _, xs = _fly(ctl, plant, np.r_[0, 0, 0, 1.0, np.zeros(7)], 0.0, 40)
    ang = np.degrees(quat_angle(xs[:, :4]))
    assert np.all(ang <= 170.0 + 1e-6)
    # rotation sense: the body rotates about -AXIS (the short way to 190 deg about +AXIS)
    w_mean = xs[:, 4:7].mean(axis=0)
    assert w_mean @ AXIS < 0


@pytest.fixture(scope="module")
def slew_solution():
    from attopt.actuators.body_torque import BodyTorqueSpec
    from attopt.dynamics.rigid_body import RigidBodySpec
    from attopt.mpc.nmpc.b2 import B2_INERTIA
    from attopt.mpc.slew import solve
    from attopt.problem.spec import (Attitude, BoundaryCondition, Objective, ObjectiveKind,
                                     SlewProblem, SolverOptions)
    prob = SlewProblem(
        body=RigidBodySpec(B2_INERTIA), actuators=(BodyTorqueSpec((0.05, 0.05, 0.05)),),
        initial=BoundaryCondition.rest(Attitude.identity()),
        final=BoundaryCondition.rest(Attitude.from_axis_angle([1, 1, 1], np.deg2rad(40.0))),
        objective=Objective(ObjectiveKind.MINIMUM_ENERGY, final_time_s=40.0),
        solver=SolverOptions(intervals=40, multistart=1), name="nmpc_track")
    return prob, solve(prob)


def test_tracking_a_slew_solution_reproduces_it(slew_solution):
    """Perfect knowledge, feed-forward from the Solution, plant = the same model (finer RK4):
    the attitude stays within 0.01 deg of the solution all along."""
    from attopt.problem.build import build_plant
    prob, sol = slew_solution
    plant = build_plant(prob)
    dt = float(sol.t[1] - sol.t[0])
    spec = dataclasses.replace(b2_spec(), horizon_intervals=10, dt_s=dt,
                               rk4_substeps=int(prob.solver.substeps))
    ref = TrajectoryReference.from_solution(sol, t0_s=0.0)
    ctl = NMPC(plant, spec, ref)
    x = sol.X[0].copy()
    sim = rk4_step_function(plant.ode, 1)
    worst = 0.0
    K = len(sol.t) - 1
    for k in range(K + 5):
        t = k * dt
        r = ctl.step(t, x)
        assert r.ok
        if k < K:  # feed-forward reproduced: the correction stays small
            assert np.max(np.abs(r.u - sol.U[k])) < 2e-3
        for m in range(10):
            tm = t + (m + 1) * dt / 10
            x = np.asarray(sim(x, r.u, t + m * dt / 10, dt / 10)).ravel()
            Xr, _ = ref.sample(np.array([tm]), plant)
            worst = max(worst, float(np.degrees(quat_angle(quat_error(Xr[0, :4], x[:4])))))
    assert worst <= 0.01


def test_nadir_pointing_reference_geometry():
    """The nadir reference puts the boresight on -r/|r| and turns at the orbit rate."""
    from attopt.environment.orbit import KeplerOrbit
    orbit = KeplerOrbit.circular(500e3, np.deg2rad(51.6))
    ref = PointingReference.nadir(orbit, boresight_B=[0, 0, 1], along_track_B=[1, 0, 0])
    t = np.linspace(0, 600, 7)
    X, U = ref.sample(t, b2_plant())
    r, v = orbit.state(t)
    b_N = quat_rotate_to_inertial(X[:, :4], np.array([0, 0, 1.0]))
    np.testing.assert_allclose(np.sum(b_N * -r / np.linalg.norm(r, axis=1)[:, None], 1), 1,
                               atol=1e-12)
    x_N = quat_rotate_to_inertial(X[:, :4], np.array([1.0, 0, 0]))
    assert np.all(np.sum(x_N * v, 1) > 0)
    # LVLH turns about the orbit normal at the mean motion: |omega| = n, about body -y
    np.testing.assert_allclose(np.linalg.norm(X[:, 4:7], axis=1), orbit.mean_motion_rad_s,
                               rtol=1e-5)
    np.testing.assert_allclose(X[:, 4:7] / orbit.mean_motion_rad_s,
                               np.tile([0, -1.0, 0], (t.size, 1)), atol=1e-5)
    assert np.all(U == 0)


def test_nadir_pointing_closed_loop_holds():
    from attopt.environment.orbit import KeplerOrbit
    orbit = KeplerOrbit.circular(500e3, np.deg2rad(51.6))
    ref = PointingReference.nadir(orbit, boresight_B=[0, 0, 1], along_track_B=[1, 0, 0])
    plant = b2_plant()
    X0, _ = ref.sample(np.zeros(1), plant)
    q0 = X0[0, :4]
    x = np.r_[q0, np.zeros(3), np.zeros(4)]  # starts at the attitude, at rest
    spec = dataclasses.replace(b2_spec(), horizon_intervals=10, solver=NMPCSolver.RTI)
    ctl = NMPC(plant, spec, ref)
    x, xs = _fly(ctl, plant, x, 0.0, 60)
    Xr, _ = ref.sample(np.array([30.0]), plant)
    assert np.degrees(quat_angle(quat_error(Xr[0, :4], x[:4]))) < 0.01


def test_ground_station_pointing_geometry():
    """The boresight of the reference attitude points from the spacecraft at a station turning
    with the Earth (checked against the station position written out here)."""
    from attopt.environment.orbit import OMEGA_EARTH, R_EARTH, KeplerOrbit
    orbit = KeplerOrbit.circular(600e3, np.deg2rad(60.0))
    lat, lon = np.deg2rad(40.0), np.deg2rad(10.0)
    ref = PointingReference.ground_station(orbit, lat, lon, boresight_B=[0, 0, 1])
    t = np.array([0.0, 100.0, 200.0])
    X, _ = ref.sample(t, b2_plant())
    th = OMEGA_EARTH * t
    gs = R_EARTH * np.stack([np.cos(lat) * np.cos(lon + th), np.cos(lat) * np.sin(lon + th),
                             np.full(3, np.sin(lat))], 1)
    los = gs - orbit.state(t)[0]
    los /= np.linalg.norm(los, axis=1, keepdims=True)
    b_N = quat_rotate_to_inertial(X[:, :4], np.array([0, 0, 1.0]))
    np.testing.assert_allclose(np.sum(b_N * los, 1), 1.0, atol=1e-12)

"""NMPC constraints in closed loop, checked on the plant's dense trajectory: soft keep-out cones,
hard body-rate limits, a CMG pyramid's singularity bound; a magnetorquer + wheel controller from
the same code."""
import dataclasses

import numpy as np
import pytest

from attopt.actuators import magnetorquers as mtq
from attopt.actuators.cmg import CMGArraySpec, cmg_part
from attopt.actuators.wheels import WheelArraySpec, wheel_part
from attopt.dynamics.integrators import rk4_step_function
from attopt.dynamics.plant import assemble_plant
from attopt.dynamics.quaternion import (quat_angle, quat_error, quat_from_axis_angle,
                                        quat_rotate_to_inertial)
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.environment.orbit import KeplerOrbit
from attopt.mpc.nmpc import AttitudeReference, KeepOutCone, NMPC, NMPCSolver, NMPCWeights
from attopt.mpc.nmpc.b2 import b2_plant, b2_spec, b2_target

SUB = 20  # plant substeps per control interval for the dense check


def _fly(ctl, plant, x, steps, dt):
    sim = rk4_step_function(plant.ode, 1)
    xs, res = [x], []
    for k in range(steps):
        r = ctl.step(k * dt, x)
        res.append(r)
        lo, up = plant.u_layout.lower, plant.u_layout.upper
        assert np.all(r.u >= lo - 1e-12) and np.all(r.u <= up + 1e-12)
        for m in range(SUB):
            x = np.asarray(sim(x, r.u, k * dt + m * dt / SUB, dt / SUB)).ravel()
            xs.append(x)
    return np.array(xs), res


def _boresight_angles(xs, b_B, d_N):
    b_N = quat_rotate_to_inertial(xs[:, :4], np.asarray(b_B, float))
    return np.degrees(np.arccos(np.clip(b_N @ d_N, -1, 1)))


def test_keep_out_cone_holds_on_the_dense_trajectory():
    plant = b2_plant()
    b_B = np.array([0.0, 0.0, 1.0])
    # the free manoeuvre's boresight path, and a Sun direction a little off its middle
    free, _ = _fly(NMPC(plant, b2_spec(), AttitudeReference(b2_target())), plant,
                   np.r_[0, 0, 0, 1.0, np.zeros(7)], 60, 0.5)
    b_path = quat_rotate_to_inertial(free[:, :4], b_B)
    b0, bf = b_path[0], b_path[-1]
    mid = b_path[np.argmax(np.minimum(b_path @ b0 * -1, b_path @ bf * -1))]
    off = np.cross(mid, b_path[-1])
    sun = mid + 0.08 * off / np.linalg.norm(off)
    sun /= np.linalg.norm(sun)
    half = 12.0
    assert np.min(_boresight_angles(free, b_B, sun)) < half - 5  # the free path goes through
    cone = KeepOutCone(b_B, sun, np.deg2rad(half), margin_rad=np.deg2rad(1.5), name="sun")
    spec = dataclasses.replace(b2_spec(), keep_out=(cone,))
    ctl = NMPC(plant, spec, AttitudeReference(b2_target()))
    xs, res = _fly(ctl, plant, np.r_[0, 0, 0, 1.0, np.zeros(7)], 80, 0.5)
    ang = _boresight_angles(xs, b_B, sun)
    assert np.min(ang) >= half
    assert all(r.ok for r in res)
    assert max(r.max_slack for r in res) < 1e-6  # cone feasible: no slack left in the plans
    err = np.degrees(quat_angle(quat_error(b2_target(), xs[-1, :4])))
    assert err < 0.1


def test_rate_limit_holds_and_binds():
    plant = b2_plant()
    wmax = 0.03
    free, _ = _fly(NMPC(plant, dataclasses.replace(b2_spec(), horizon_intervals=10),
                        AttitudeReference(b2_target())), plant,
                   np.r_[0, 0, 0, 1.0, np.zeros(7)], 30, 0.5)
    assert np.max(np.abs(free[:, 4:7])) > 1.5 * wmax
    spec = dataclasses.replace(b2_spec(), horizon_intervals=10, max_rate_rad_s=wmax)
    xs, res = _fly(NMPC(plant, spec, AttitudeReference(b2_target())), plant,
                   np.r_[0, 0, 0, 1.0, np.zeros(7)], 30, 0.5)
    assert all(r.ok for r in res)
    peak = np.max(np.abs(xs[:, 4:7]))
    assert peak <= wmax * (1 + 1e-3)  # between nodes too (the bang is at the node)
    assert peak >= wmax * 0.99


def test_cmg_pyramid_singularity_bound_respected():
    cmg = CMGArraySpec.pyramid4(rotor_momentum_Nms=5.0, max_gimbal_rate_rad_s=np.deg2rad(30))
    plant = assemble_plant(RigidBodySpec(np.diag([100.0, 120.0, 80.0])), [cmg_part(cmg)])
    m0 = cmg.singularity_measure(np.zeros(4))
    bound = 0.9 * m0
    spec = dataclasses.replace(b2_spec(), horizon_intervals=10, cmg_min_singularity=bound,
                               weights=NMPCWeights(attitude=100, rate=1000, input=10,
                                                   terminal_attitude=1000, terminal_rate=1000))
    q_ref = quat_from_axis_angle([0, 0, 1], np.deg2rad(30))
    ctl = NMPC(plant, spec, AttitudeReference(q_ref))
    xs, res = _fly(ctl, plant, np.r_[0, 0, 0, 1.0, np.zeros(7)], 40, 0.5)
    assert all(r.ok for r in res)
    meas = np.array([cmg.singularity_measure(x[7:11]) for x in xs])  # independent numpy twin
    assert np.min(meas) >= bound * (1 - 1e-3)
    assert np.min(meas) <= bound * 1.02  # the bound binds
    assert np.degrees(quat_angle(quat_error(q_ref, xs[0, :4]))) > 29
    assert np.degrees(quat_angle(quat_error(q_ref, xs[-1, :4]))) < 29  # and it still slews


def test_magnetorquers_and_wheels_controller():
    spec_cls = mtq.MagnetorquerArraySpec
    orbit = KeplerOrbit.circular(500e3, np.deg2rad(97.4))
    wheels = WheelArraySpec.orthogonal3(spin_inertia_kg_m2=1e-3, max_torque_Nm=0.005,
                                        max_momentum_Nms=0.05)
    body = RigidBodySpec(np.diag([0.35, 0.35, 0.08]))
    plant = assemble_plant(body, [wheel_part(wheels), mtq.magnetorquer_part(
        spec_cls(max_dipole_Am2=0.2), orbit)])
    assert plant.u_layout.names == ("tau_w", "m")
    spec = dataclasses.replace(b2_spec(), horizon_intervals=10, dt_s=2.0,
                               weights=NMPCWeights(attitude=100, rate=100, input=1,
                                                   terminal_attitude=1000, terminal_rate=100,
                                                   states={"h_w": 1e3},
                                                   terminal_states={"h_w": 1e3}))
    q_ref = quat_from_axis_angle([1, 0, 0], np.deg2rad(5))
    ctl = NMPC(plant, spec, AttitudeReference(q_ref))
    x0 = np.r_[0, 0, 0, 1.0, np.zeros(3), 0.02, -0.01, 0.015]
    xs, res = _fly(ctl, plant, x0, 30, 2.0)
    assert all(r.ok for r in res)
    U = np.array([r.u for r in res])
    assert np.max(np.abs(U[:, 3:])) > 1e-3  # the coils are used (momentum dumping)
    assert np.linalg.norm(xs[-1, 7:]) < np.linalg.norm(x0[7:])
    assert np.degrees(quat_angle(quat_error(q_ref, xs[-1, :4]))) < 0.5


def test_keep_out_is_soft_when_infeasible():
    """Starting inside the cone, the QP stays feasible (slack > 0 reported) and leaves it."""
    plant = b2_plant()
    b_B = np.array([0.0, 0.0, 1.0])
    sun = np.array([0.0, 0.05, 1.0]) / np.linalg.norm([0.0, 0.05, 1.0])  # 2.9 deg from +z
    cone = KeepOutCone(b_B, sun, np.deg2rad(10.0), name="sun")
    spec = dataclasses.replace(b2_spec(), horizon_intervals=10, keep_out=(cone,),
                               solver=NMPCSolver.RTI)
    ctl = NMPC(plant, spec, AttitudeReference(b2_target()))
    xs, res = _fly(ctl, plant, np.r_[0, 0, 0, 1.0, np.zeros(7)], 30, 0.5)
    assert all(r.ok for r in res)
    assert res[0].max_slack > 1e-3
    ang = _boresight_angles(xs, b_B, sun)
    assert ang[-1] > 10.0
    assert res[-1].max_slack < 1e-9


@pytest.mark.parametrize("solver", [NMPCSolver.IPOPT])
def test_keep_out_slack_nlp_and_rti_agree(solver):
    """The exact-penalty NLP (IPOPT) and the RTI's QP give the same first input with a cone."""
    plant = b2_plant()
    cone = KeepOutCone([0, 0, 1], [0.3, 0.1, 1.0], np.deg2rad(20.0), name="sun")
    base = dataclasses.replace(b2_spec(), horizon_intervals=8, keep_out=(cone,),
                               tolerance=1e-9, max_iterations=100)
    x0 = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    a = NMPC(plant, dataclasses.replace(base, solver=solver), AttitudeReference(b2_target()))
    b = NMPC(plant, dataclasses.replace(base, solver=NMPCSolver.SQP_GAUSS_NEWTON),
             AttitudeReference(b2_target()))
    ra, rb = a.step(0.0, x0), b.step(0.0, x0)
    assert ra.ok and rb.ok
    np.testing.assert_allclose(ra.u, rb.u, atol=1e-6)
    assert ra.max_slack == pytest.approx(rb.max_slack, abs=1e-6)
    assert ra.max_slack > 1e-4

"""Closed-loop simulation: integrators, truth fold, hardware, control laws (fast unit tests).

Independent references: closed forms (torque-free axisymmetric gyrostat, single-axis rotation
under piecewise-constant torque, PWM impulse), the adaptive Dormand-Prince integrator against
the fixed-step RK4 fold and vice versa, and hand-evaluated control laws.
"""
import numpy as np
import pytest

from attopt.actuators.body_torque import BodyTorqueSpec, body_torque_part
from attopt.actuators.thrusters import PWPFModulator, ThrusterSetSpec
from attopt.actuators.wheels import WheelArraySpec, wheel_part
from attopt.dynamics.integrators import simulate_zoh
from attopt.dynamics.plant import assemble_plant
from attopt.dynamics.quaternion import (quat_conj, quat_from_axis_angle, quat_mul,
                                        quat_rotate_to_inertial)
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.dynamics.torques import (gravity_gradient, gravity_gradient_numeric,
                                     rotor_spin_inertia_B)
from attopt.environment.orbit import KeplerOrbit
from attopt.dynamics.torques import aerodynamic_drag, solar_pressure
from attopt.errors import SpecError
from attopt.simulation.controllers import Estimate, HoldGuidance, MRPFeedback, NadirGuidance
from attopt.simulation.hardware import ActuatorHardware
from attopt.simulation.truth import TruthSimulator

J1, J3 = 10.0, 6.0
HW = 0.3                                     # wheel momentum along the symmetry axis, N m s


def _angle(qa, qb):
    d = quat_mul(quat_conj(qa), qb)
    return 2 * np.arctan2(np.linalg.norm(d[..., :3], axis=-1), np.abs(d[..., 3]))


def _gyrostat():
    """Axisymmetric body J = diag(J1, J1, J3) with a wheel on its symmetry axis (no friction,
    zero motor torque): a closed-form solution exists (below)."""
    spec = WheelArraySpec(axes_B=np.array([[0.0], [0.0], [1.0]]), spin_inertia_kg_m2=0.05,
                          max_torque_Nm=0.1, max_momentum_Nms=5.0, require_three_axis=False)
    plant = assemble_plant(RigidBodySpec(np.diag([J1, J1, J3])), [wheel_part(spec)])
    w0 = np.array([0.05, -0.03, 0.2])
    return plant, np.r_[0, 0, 0, 1, w0, HW]


def _gyrostat_exact(t, w0):
    """H_B = J w + h e3 is constant in N; w = |H|/J1 h_hat + Omega_s e3 with
    Omega_s = (1/J3 - 1/J1) H3 - h/J3, so B turns about the inertial H at |H|/J1 composed with
    a body spin Omega_s about e3: q(t) = q_H(|H| t / J1) (x) q0 (x) q_e3(Omega_s t)."""
    H_B = np.diag([J1, J1, J3]) @ w0 + HW * np.array([0, 0, 1.0])
    H_N = quat_rotate_to_inertial(np.array([0, 0, 0, 1.0]), H_B)
    Hn = np.linalg.norm(H_B)
    ws = (1 / J3 - 1 / J1) * H_B[2] - HW / J3
    q = [quat_mul(quat_from_axis_angle(H_N / Hn, Hn / J1 * tk),
                  quat_from_axis_angle([0, 0, 1.0], ws * tk)) for tk in np.atleast_1d(t)]
    return np.array(q)


def test_gyrostat_closed_form_is_a_solution():
    # the reference itself, independently of any integrator: the body rate implied by the
    # closed-form q(t) (2 q^-1 qdot, central differences) starts at w0 and obeys Euler's
    # equation (its derivative equals the plant's wdot)
    plant, x0 = _gyrostat()
    h = 1e-4

    def rate(t):
        q = _gyrostat_exact(np.array([t - h, t, t + h]), x0[4:7])
        return q[1], 2 * quat_mul(quat_conj(q[1]), (q[2] - q[0]) / (2 * h))[:3]

    np.testing.assert_allclose(rate(0.0)[1], x0[4:7], atol=1e-9)
    t = 7.0
    q, w = rate(t)
    wdot = (rate(t + 1e-3)[1] - rate(t - 1e-3)[1]) / 2e-3
    xdot = np.asarray(plant.ode(np.r_[q, w, HW], 0.0, 0.0)).ravel()
    np.testing.assert_allclose(wdot, xdot[4:7], atol=1e-7)
    assert np.abs(wdot).max() > 1e-4          # a real precession, not a trivial spin


@pytest.mark.parametrize("n_intervals", [10, 100, 1000, 10000])
def test_adaptive_reintegration_error_does_not_grow_with_intervals(n_intervals):
    # 100 s of the same motion cut into 10 ... 10,000 hold intervals: the continuous
    # Dormand-Prince integration stays at the tolerance level against the closed form (the
    # former CVODES restart per interval grew linearly with the number of intervals)
    plant, x0 = _gyrostat()
    T = 100.0
    t = np.linspace(0, T, n_intervals + 1)
    X, _, _ = simulate_zoh(plant.ode, x0, t, np.zeros((n_intervals, 1)),
                           samples_per_interval=1)
    err = _angle(_gyrostat_exact(T, x0[4:7])[0], X[-1, :4])
    assert err < 2e-10, err


def test_adaptive_reintegration_piecewise_constant_torque_closed_form():
    # single-axis rotation from rest, torque switching every interval: theta piecewise quadratic
    plant = assemble_plant(RigidBodySpec(np.diag([4.0, 5.0, 2.0])),
                           [body_torque_part(BodyTorqueSpec(max_torque_Nm=1.0))])
    rng = np.random.default_rng(3)
    N = 500
    t = np.linspace(0, 50, N + 1)
    tau = rng.uniform(-0.02, 0.02, N)
    U = np.zeros((N, 3))
    U[:, 2] = tau
    X, _, _ = simulate_zoh(plant.ode, np.r_[0, 0, 0, 1, 0, 0, 0], t, U, samples_per_interval=1)
    dt = np.diff(t)
    w = np.r_[0, np.cumsum(tau / 2.0 * dt)]
    th = np.r_[0, np.cumsum(w[:-1] * dt + 0.5 * tau / 2.0 * dt ** 2)]
    np.testing.assert_allclose(X[:, 6], w, atol=1e-13)
    np.testing.assert_allclose(2 * np.arctan2(X[:, 2], X[:, 3]), th, atol=1e-10)


def _wheel_plant():
    J = np.array([[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]])
    spec = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.02, max_torque_Nm=0.2,
                                   max_momentum_Nms=5.0, viscous_friction_Nms=1e-4)
    plant = assemble_plant(RigidBodySpec(J), [wheel_part(spec)])
    x0 = np.r_[0, 0, 0, 1, np.deg2rad([10.0, -5.0, 7.0]), 1.0, -0.5, 0.3, 0.2]
    return plant, x0


def test_truth_rk4_fold_converges_at_fourth_order_and_default_step_is_accurate():
    # the default step (0.02 s) is justified here: tumbling at 13 deg/s with wheels, 60 s
    plant, x0 = _wheel_plant()
    K = 600
    rng = np.random.default_rng(0)
    U = rng.uniform(-0.02, 0.02, (K, 4))
    ref = TruthSimulator(plant, 0.1, 1).reference(x0, U)
    errs = []
    for m in (1, 2, 4):
        X = TruthSimulator(plant, 0.1, m).run_open_loop(x0, U)
        errs.append(np.abs(X - ref).max())
    assert 12 < errs[0] / errs[1] < 20 and 12 < errs[1] / errs[2] < 20     # 2^4 = 16
    sim = TruthSimulator(plant, 0.1)                                         # default step
    assert sim.h_s <= 0.02 + 1e-15
    X = sim.run_open_loop(x0, U)
    assert _angle(X[-1, :4], ref[-1, :4]) < 1e-10
    assert sim.max_norm_defect < 1e-12


def test_truth_error_does_not_grow_with_control_periods():
    # the same 60 s flown as 6, 60 or 600 control periods at the same RK4 step: one continuous
    # fixed-step integration, identical to round-off whatever the period
    plant, x0 = _wheel_plant()
    u = np.array([0.01, -0.02, 0.005, 0.0])
    ends = []
    for dt, m in ((10.0, 500), (1.0, 50), (0.1, 5)):
        sim = TruthSimulator(plant, dt, m, renormalise=False)
        ends.append(sim.run_open_loop(x0, np.tile(u, (int(round(60 / dt)), 1)))[-1])
    np.testing.assert_allclose(ends[1], ends[0], atol=1e-12)
    np.testing.assert_allclose(ends[2], ends[0], atol=1e-12)


def test_quaternion_renormalisation_policy():
    plant, x0 = _wheel_plant()
    U = np.zeros((300, 4))
    a = TruthSimulator(plant, 0.5, 5)                    # h = 0.1 s: a visible defect
    b = TruthSimulator(plant, 0.5, 5, renormalise=False)
    Xa, Xb = a.run_open_loop(x0, U), b.run_open_loop(x0, U)
    assert np.all(np.abs(np.linalg.norm(Xa[:, :4], axis=1) - 1) < 1e-15)
    drift = abs(np.linalg.norm(Xb[-1, :4]) - 1)
    # RK4's norm error does not accumulate here (it stays at the per-period defect level)
    assert 0 < a.max_norm_defect < 1e-10 and drift < 1e-10
    # the projection only rescales: the attitude is the same rotation either way
    assert _angle(Xa[-1, :4], Xb[-1, :4] / np.linalg.norm(Xb[-1, :4])) < 1e-9


# ------------------------------------------------------------------ gravity gradient (issue 11)
def test_gravity_gradient_uses_total_inertia_with_a_skew_wheel():
    J = np.diag([10.0, 12.0, 8.0])
    body = RigidBodySpec(J)
    wheels = WheelArraySpec.orthogonal3_skew1(spin_inertia_kg_m2=0.05, max_torque_Nm=0.1,
                                              max_momentum_Nms=1.0)
    R = rotor_spin_inertia_B([wheels])
    a = np.full(3, 1 / np.sqrt(3))
    np.testing.assert_allclose(R, 0.05 * (np.eye(3) + np.outer(a, a)), atol=1e-15)
    orbit = KeplerOrbit.circular(500e3, 0.7)
    gg = gravity_gradient(body, orbit, R)
    q = quat_from_axis_angle([0.3, -0.5, 0.8], 0.9)
    t = 123.0
    r_N = orbit.state(t)[0]
    T = np.asarray(gg.fn(q, np.zeros(3), t)).ravel()
    np.testing.assert_allclose(T, gravity_gradient_numeric(J + R, q, r_N), rtol=1e-10)
    T0 = np.asarray(gravity_gradient(body, orbit).fn(q, np.zeros(3), t)).ravel()
    assert 1e-3 < np.linalg.norm(T - T0) / np.linalg.norm(T) < 0.05   # the ~1 % of the issue
    # the isotropic part of a pyramid of equal rotors changes nothing
    pyr = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.05, max_torque_Nm=0.1,
                                  max_momentum_Nms=1.0)
    Tp = np.asarray(gravity_gradient(body, orbit, rotor_spin_inertia_B([pyr])).fn(
        q, np.zeros(3), t)).ravel()
    np.testing.assert_allclose(Tp, T0, rtol=1e-12)


# ------------------------------------------------------------------ hardware
def _hw(**kw):
    return ActuatorHardware("thrusters", "F", kw.pop("spec", None), np.zeros(2),
                            np.array([1.0, 2.0]), **kw)


def test_hardware_delay_quantisation_failure_and_saturation():
    hw = ActuatorHardware("torque", "tau_B", None, -np.ones(3), np.ones(3), delay_samples=2,
                          lsb=0.01, failures={1: 5.0})
    outs = [hw.apply([0.123, 0.5, 3.0], t, None, np.zeros(3), 1.0, 2)[:, 0] for t in range(7)]
    np.testing.assert_array_equal(outs[0], 0.0)
    np.testing.assert_array_equal(outs[1], 0.0)                    # two samples of delay
    np.testing.assert_allclose(outs[2], [0.12, 0.5, 1.0])          # quantised, saturated
    np.testing.assert_allclose(outs[6], [0.12, 0.0, 1.0])          # actuator 1 failed at 5 s
    assert hw.n_saturated >= 5


def test_hardware_wheel_torque_speed_line():
    spec = WheelArraySpec.orthogonal3(spin_inertia_kg_m2=0.01, max_torque_Nm=0.1,
                                      max_momentum_Nms=2.0, saturation_speed_rad_s=150.0)
    hw = ActuatorHardware("wheels", "tau_w", spec, -spec.max_torque_Nm, spec.max_torque_Nm)
    h = np.array([1.2, 0.0, -1.45])             # 120, 0, -145 rad/s
    u = hw.apply([0.1, 0.1, -0.1], 0.0, h, np.zeros(3), 0.1, 1)[:, 0]
    # k = 0.1 / 150; available accelerating torque k (150 - |Omega|)
    np.testing.assert_allclose(u, [0.1 / 150 * 30, 0.1, -0.1 / 150 * 5], rtol=1e-12)


def test_pwm_impulse_and_minimum_impulse_bit():
    spec = ThrusterSetSpec(np.array([[1.0, -1.0], [0.0, 0.0], [0.0, 0.0]]),
                           np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]]), max_thrust_N=1.0,
                           min_impulse_bit_Ns=0.02, require_three_axis=False)
    hw = ActuatorHardware("thrusters", "F", spec, np.zeros(2), np.ones(2), modulation="pwm")
    U = hw.apply([0.3, 0.004], 0.0, None, None, 1.0, 100)
    h = 0.01
    assert U[0].sum() * h == pytest.approx(0.3)          # mean thrust x period
    assert U[1].sum() * h == pytest.approx(0.0)          # below half the MIB: off
    U = hw.apply([0.3, 0.015], 0.0, None, None, 1.0, 100)
    assert U[1].sum() * h == pytest.approx(0.02)         # rounded up to the MIB
    # a MIB that the sub-step rounding alone cannot mimic (0.025 N s, 0.005 s sub-steps):
    # 0.010 N s (>= 2 sub-steps of pulse) is below half the MIB -> off; 0.015 -> the full MIB
    spec = ThrusterSetSpec(np.array([[1.0, -1.0], [0.0, 0.0], [0.0, 0.0]]),
                           np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]]), max_thrust_N=1.0,
                           min_impulse_bit_Ns=0.025, require_three_axis=False)
    hw = ActuatorHardware("thrusters", "F", spec, np.zeros(2), np.ones(2), modulation="pwm")
    U = hw.apply([0.010, 0.015], 0.0, None, None, 1.0, 200)
    assert U[0].sum() * 0.005 == pytest.approx(0.0)
    assert U[1].sum() * 0.005 == pytest.approx(0.025)


def test_pwpf_state_carries_across_periods():
    # the loop's PWPF, called period by period, gives the modulator's own sequence
    p = PWPFModulator()
    hw = _hw(modulation="pwpf", pwpf=p)
    seq = np.hstack([hw.apply([0.4, 1.0], k * 0.5, None, None, 0.5, 25)[0] for k in range(40)])
    ref = p.simulate(np.full(1000, 0.4), 0.02)
    np.testing.assert_array_equal(seq > 0, ref > 0)
    duty = seq.mean()
    assert 0.25 < duty < 0.45


# ------------------------------------------------------------------ control laws
def test_mrp_feedback_terms_by_hand():
    J = np.diag([10.0, 12.0, 8.0])
    A = np.eye(3)
    q = quat_from_axis_angle([0, 0, 1.0], np.deg2rad(20))
    g = HoldGuidance([0, 0, 0, 1.0])
    c = MRPFeedback(2.0, 5.0, inertia_B=J, guidance=g, rate_hz=10, wheel_axes_B=A)
    w = np.array([0.01, -0.02, 0.03])
    h = np.array([0.1, 0.2, -0.1])
    T = c.torque(0.0, q, w, h)
    sigma = np.array([0, 0, np.tan(np.deg2rad(20) / 4)])
    # omega_RN = 0: Lr = K sigma + P w - 0 x H + J (w x 0 - 0); torque = -Lr
    np.testing.assert_allclose(T, -(2.0 * sigma + 5.0 * w), atol=1e-15)
    # short way: q and -q give the same torque
    c.reset()
    np.testing.assert_allclose(c.torque(0.0, -q, w, h), T, atol=1e-15)
    # with a rotating reference the gyroscopic and feed-forward terms appear
    orbit = KeplerOrbit.circular(500e3, 1.0)
    ng = NadirGuidance(orbit)
    c = MRPFeedback(2.0, 5.0, inertia_B=J, guidance=ng, rate_hz=10, wheel_axes_B=A)
    qr, wr, dwr = ng.at(0.0)
    wr_B = np.asarray(np.linalg.inv(quat_to_R(qr)) @ wr)
    T = c.torque(0.0, qr, wr_B, h)
    H = J @ wr_B + A @ h
    np.testing.assert_allclose(T, -(-np.cross(wr_B, H)), atol=1e-12)


def quat_to_R(q):
    from scipy.spatial.transform import Rotation
    return Rotation.from_quat(q).as_matrix()


def test_mrp_feedback_integral_matches_basilisk_timing():
    # Basilisk's dt is 0 at the first call and, when that was at t = 0, at the second too
    J = np.eye(3)
    g = HoldGuidance(quat_from_axis_angle([1.0, 0, 0], 0.1))
    c = MRPFeedback(1.0, 2.0, Ki=0.01, inertia_B=J, guidance=g, rate_hz=10)
    q0 = np.array([0, 0, 0, 1.0])
    for t in (0.0, 0.1, 0.2):
        c.torque(t, q0, np.zeros(3))
    sigma = -np.array([np.tan(0.1 / 4), 0, 0])
    np.testing.assert_allclose(c.int_sigma, 1.0 * 0.1 * sigma, atol=1e-15)


def test_controller_rate_must_divide_the_loop():
    from attopt.simulation.loop import ClosedLoop
    from attopt.simulation.navigation import TruthNavigation
    plant, x0 = _wheel_plant()
    c = MRPFeedback(1.0, 1.0, inertia_B=np.eye(3), guidance=HoldGuidance([0, 0, 0, 1.0]),
                    rate_hz=3.0)
    with pytest.raises(SpecError, match="must divide the loop rate"):
        ClosedLoop(plant, x0, 0.1, controllers=[c], navigation=TruthNavigation(plant))
    assert isinstance(Estimate(0.0, x0[:4], x0[4:7]).actuator_states, dict)


def test_slew_solution_tracked_in_closed_loop():
    # a minimum-time slew solved by the slew solver, flown by feed-forward of its inputs plus
    # mrpFeedback about its reference trajectory
    from attopt.mpc.slew import solve
    from attopt.problem import (Attitude, BoundaryCondition, Objective, ObjectiveKind,
                                SlewProblem, SolverOptions)
    from attopt.simulation.controllers import SlewTracking
    from attopt.simulation.loop import ClosedLoop, TorqueAllocation
    from attopt.simulation.navigation import TruthNavigation
    J = np.diag([10.0, 12.0, 8.0])
    prob = SlewProblem(body=RigidBodySpec(J), actuators=(BodyTorqueSpec(max_torque_Nm=0.1),),
                       initial=BoundaryCondition.rest(Attitude.identity()),
                       final=BoundaryCondition.rest(Attitude.from_axis_angle([0, 0, 1],
                                                                             np.deg2rad(30))),
                       objective=Objective(ObjectiveKind.MINIMUM_TIME),
                       solver=SolverOptions(intervals=40, multistart=1, refine=False))
    sol = solve(prob)
    plant = prob.plant()
    tr = SlewTracking(sol, 2.0, 5.0, rate_hz=10)
    x0 = np.r_[0, 0, 0, 1, 0, 0, 0.0]
    b = plant.u_layout.blocks[0]
    hw = {"torque": ActuatorHardware("torque", "tau_B", None, np.array(b.lower) * 1.5,
                                     np.array(b.upper) * 1.5)}
    T = float(sol.final_time_s)
    run = ClosedLoop(plant, x0, 0.1, controllers=[tr], navigation=TruthNavigation(plant),
                     allocation=TorqueAllocation("body_torque", None), hardware=hw,
                     guidance=tr.reference).run(np.ceil(T) + 60)
    # tracking error along the slew (reference: slerp of the solution's nodes)
    during = run.t_s <= T
    assert np.rad2deg(run.err_point_rad[during]).max() < 0.2
    assert np.rad2deg(run.err_point_rad[-1]) < 1e-3
    qf = prob.final.attitude.q_BN
    assert np.rad2deg(_angle(qf, run.block("q_BN")[-1])) < 1e-3
    # the feed-forward carried the manoeuvre: the applied torque follows the solution's
    k = np.searchsorted(sol.t, run.t_s[during & (run.t_s > 1)], side="right") - 1
    ff = sol.u["tau_B"][np.clip(k, 0, len(sol.u["tau_B"]) - 1)]
    applied = run.input_block("tau_B")[during & (run.t_s > 1)]
    assert np.median(np.abs(applied - ff)) < 0.02


def test_thrusters_through_pwpf_in_the_loop():
    # 12 thrusters (couples) on/off through PWPF at the truth sub-step, PD via the thruster
    # allocator: the attitude converges into the PWPF dead band (commands below u_on / Km of
    # full thrust do not fire: K sigma = 0.05 N m, ~0.1 deg) and the thrust is on/off
    from attopt.actuators.thrusters import thruster_part
    from attopt.simulation.loop import ClosedLoop, TorqueAllocation
    from attopt.simulation.navigation import TruthNavigation
    J = np.diag([10.0, 12.0, 8.0])
    spec = ThrusterSetSpec.couples12(0.5, max_thrust_N=0.5)
    plant = assemble_plant(RigidBodySpec(J), [thruster_part(spec)])
    g = HoldGuidance(quat_from_axis_angle([0, 1.0, 0], np.deg2rad(10)))
    c = MRPFeedback(100.0, 60.0, inertia_B=J, guidance=g, rate_hz=5)
    b = plant.u_layout.blocks[0]
    hw = {"thrusters": ActuatorHardware("thrusters", "F", spec, np.array(b.lower),
                                        np.array(b.upper), modulation="pwpf",
                                        pwpf=PWPFModulator())}
    run = ClosedLoop(plant, np.r_[0, 0, 0, 1, 0, 0, 0.0], 0.2, controllers=[c],
                     navigation=TruthNavigation(plant),
                     allocation=TorqueAllocation("thrusters", spec), hardware=hw, guidance=g,
                     substeps=20).run(120)
    assert np.rad2deg(run.err_point_rad[0]) == pytest.approx(10)
    assert np.rad2deg(run.err_point_rad[run.t_s > 90]).max() < 0.5
    U = run.input_block("F")
    assert np.any(U > 0)
    # per period the mean thrust is a whole number of sub-steps at full thrust
    n_on = U / 0.5 * 20
    np.testing.assert_allclose(n_on, np.round(n_on), atol=1e-9)


def test_environment_torques_closed_forms():
    from attopt.dynamics.torques import aerodynamic_drag, residual_dipole, solar_pressure
    from attopt.environment.magnetic_field import TiltedDipole
    orbit = KeplerOrbit.circular(500e3, 0.9)
    q = quat_from_axis_angle([0.2, 0.5, -0.3], 1.1)
    t = 321.0
    r_N, v_N = orbit.state(t)
    from attopt.dynamics.quaternion import quat_rotate_to_body
    # residual dipole: m x B_B with the field model
    m = np.array([0.1, -0.2, 0.05])
    B_B = quat_rotate_to_body(q, TiltedDipole().field_N(r_N, t))
    T = np.asarray(residual_dipole(m, orbit).fn(q, np.zeros(3), t)).ravel()
    np.testing.assert_allclose(T, np.cross(m, B_B), rtol=1e-10)
    # solar pressure: r_cp x (-P A (1 + rho) s_B)
    s_N = np.array([1.0, 2.0, -0.5])
    s_B = quat_rotate_to_body(q, s_N / np.linalg.norm(s_N))
    rcp = np.array([0.1, 0.0, -0.05])
    T = np.asarray(solar_pressure(s_N, 2.0, rcp, 0.4).fn(q, np.zeros(3), t)).ravel()
    P = 1361.0 / 299792458.0          # solar constant / c (N/m^2), the model's stated value
    np.testing.assert_allclose(T, np.cross(rcp, -P * 2.0 * 1.4 * s_B), rtol=1e-10)
    # aerodynamic: r_cp x (-1/2 rho Cd A |v| v_B)
    T = np.asarray(aerodynamic_drag(orbit, 1.5, rcp, 2.2, density_kg_m3=1e-12).fn(
        q, np.zeros(3), t)).ravel()
    v_B = quat_rotate_to_body(q, v_N)
    np.testing.assert_allclose(T, np.cross(rcp, -0.5e-12 * 2.2 * 1.5 * np.linalg.norm(v_N) *
                                           v_B), rtol=1e-10)
    with pytest.raises(SpecError, match="reflectivity"):
        solar_pressure(s_N, 1.0, rcp, 1.5)


@pytest.mark.parametrize("make, field", [
    (lambda o: aerodynamic_drag(o, 1.0, [0, 0, 0.1], scale_height_m=0.0), "scale_height_m"),
    (lambda o: aerodynamic_drag(o, 1.0, [0, 0, 0.1], rho0_kg_m3=np.nan), "rho0_kg_m3"),
    (lambda o: aerodynamic_drag(o, "2", [0, 0, 0.1]), "area_m2"),
    (lambda o: solar_pressure([1, 0, 0], 2.0, [0, 0, 0.1], pressure_N_m2=np.nan),
     "pressure_N_m2"),
    (lambda o: solar_pressure([1, 0, 0], None, [0, 0, 0.1]), "area_m2"),
    (lambda o: solar_pressure([1, 0, 0], 2.0, [0, 0, 0.1], reflectivity=1.5), "reflectivity"),
])
def test_environment_torque_inputs_are_checked(make, field):
    """Bad numbers give a SpecError naming the argument, never a NaN/Inf torque or a
    TypeError (a zero scale height used to give an infinite drag torque)."""
    orbit = KeplerOrbit.circular(500e3, np.deg2rad(97.4))
    with pytest.raises(SpecError) as e:
        make(orbit)
    assert e.value.field == field

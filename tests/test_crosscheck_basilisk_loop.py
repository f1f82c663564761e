"""attopt's closed loop against Basilisk's (a trusted spacecraft simulator): same spacecraft,
wheels, control rate and PD law, to round-off.

Conventions mapping (as in tests/test_crosscheck_basilisk.py): Basilisk's hub inertia includes
the rotors' spin inertia and its wheel state is the speed relative to the body, so
``J_attopt = J_hub - Js A A^T`` and ``h_w = Js (A^T w + Omega)``; MRPs ``sigma_BN`` <->
scalar-last ``q_BN`` (:func:`attopt.dynamics.quaternion.quat_from_mrp`). Timing: Basilisk's
dynamics task (RK4 at 0.01 s) runs before its flight-software task (0.1 s) at every tick, so
the motor torques computed from the state at ``t_k`` act on ``[t_k, t_k+1)``, the sample-and-
hold of attopt's loop (whose RK4 fold takes the same 0.01 s steps).

The flight software: ``inertial3D`` + ``attTrackingError`` (guidance), ``mrpFeedback`` (the PD
law, integral off, ``ISCPntB_B = J_attopt``), ``rwMotorTorque`` (minimum-norm motor torques,
all three axes) <-> attopt's :class:`~attopt.simulation.controllers.MRPFeedback` and the
``"pinv"`` allocation; perfect navigation (``simpleNav`` without noise) on both sides.
"""
import warnings

import numpy as np
import pytest

pytest.importorskip("Basilisk")

from Basilisk.architecture import messaging  # noqa: E402
from Basilisk.fswAlgorithms import mrpFeedback  # noqa: E402
from Basilisk.simulation import (GravityGradientEffector, reactionWheelStateEffector,  # noqa: E402
                                 spacecraft)
from Basilisk.utilities import (SimulationBaseClass, fswSetupRW, macros, simHelpers,  # noqa: E402
                                simIncludeGravBody, simIncludeRW)

from attopt.actuators.wheels import WheelArraySpec, wheel_part  # noqa: E402
from attopt.dynamics.plant import assemble_plant  # noqa: E402
from attopt.dynamics.quaternion import (mrp_from_quat, mrp_shadow, quat_conj,  # noqa: E402
                                        quat_from_axis_angle, quat_from_mrp, quat_mul)
from attopt.dynamics.rigid_body import RigidBodySpec  # noqa: E402
from attopt.dynamics.torques import gravity_gradient, rotor_spin_inertia_B  # noqa: E402
from attopt.environment.orbit import KeplerOrbit  # noqa: E402
from attopt.simulation.controllers import HoldGuidance, MRPFeedback  # noqa: E402
from attopt.simulation.hardware import ActuatorHardware  # noqa: E402
from attopt.simulation.loop import ClosedLoop, TorqueAllocation  # noqa: E402
from attopt.simulation.navigation import TruthNavigation  # noqa: E402
from attopt.simulation.truth import TruthSimulator  # noqa: E402

J_HUB = np.array([[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]])
a = 1 / np.sqrt(3)
A_PYR = np.array([[-a, a, a, -a], [-a, -a, a, a], [a, a, a, a]])
A_SKEW = np.hstack([np.eye(3), np.full((3, 1), a)])
JS = 0.02
OMEGA0 = np.array([100.0, -50.0, 30.0, 0.0])      # wheel speeds relative to the body, rad/s
K, P, U_MAX = 2.0, 8.0, 0.2
DT_FSW, DT_DYN, T_END = 0.1, 0.01, 120.0
Q_TARGET = quat_from_axis_angle(np.ones(3) / np.sqrt(3), np.deg2rad(60.0))


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _angle(qa, qb):
    d = quat_mul(quat_conj(qa), qb)
    return 2 * np.arctan2(np.linalg.norm(d[..., :3], axis=-1), np.abs(d[..., 3]))


def _add_wheels(sim, sc, A, Js, omega0, task):
    fac = simIncludeRW.rwFactory()
    for i in range(A.shape[1]):
        fac.create("custom", A[:, i].tolist(), Omega=omega0[i] * 60 / (2 * np.pi), Js=Js,
                   Jt=1e-12, Jg=1e-12, u_max=U_MAX, maxMomentum=100.0,
                   rWB_B=[0.0, 0.0, 0.0], RWModel=messaging.BalancedWheels)
    rws = reactionWheelStateEffector.ReactionWheelStateEffector()
    fac.addToSpacecraft("rws", rws, sc)
    sim.AddModelToTask(task, rws, 2)
    return rws


def _basilisk_slew():
    from attopt.simulation.basilisk import basilisk_wheel_pd
    _, sig, om, speeds, _ = basilisk_wheel_pd(
        J_HUB - JS * A_PYR @ A_PYR.T, A_PYR, JS, K, P, Q_TARGET, omega0_wheels=OMEGA0,
        u_max=U_MAX, dt_dyn=DT_DYN, dt_fsw=DT_FSW, t_end=T_END)
    return sig, om, speeds


def _attopt_slew(fast_path=True):
    J = J_HUB - JS * A_PYR @ A_PYR.T
    spec = WheelArraySpec(axes_B=A_PYR, spin_inertia_kg_m2=JS, max_torque_Nm=U_MAX,
                          max_momentum_Nms=100.0)
    plant = assemble_plant(RigidBodySpec(J), [wheel_part(spec)])
    x0 = np.r_[0, 0, 0, 1, 0, 0, 0, JS * OMEGA0]
    g = HoldGuidance(Q_TARGET)
    c = MRPFeedback(K, P, inertia_B=J, guidance=g, rate_hz=1 / DT_FSW, wheel_axes_B=A_PYR)
    b = plant.u_layout.blocks[0]
    hw = {"wheels": ActuatorHardware("wheels", "tau_w", spec, np.array(b.lower),
                                     np.array(b.upper))}
    loop = ClosedLoop(plant, x0, DT_FSW, controllers=[c], navigation=TruthNavigation(plant),
                      allocation=TorqueAllocation("pinv", spec), hardware=hw, guidance=g,
                      substeps=int(round(DT_FSW / DT_DYN)), fast_path=fast_path)
    return loop.run(T_END)


def test_mrp_feedback_law_equals_basilisk_module():
    # the law alone, on one guidance message, against Basilisk's compiled module
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("t", macros.sec2nano(DT_FSW)))
    J = np.array([[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]])
    q_BN = quat_from_axis_angle([0.2, -0.4, 0.9], 0.7)
    q_RN = quat_from_axis_angle([0.5, 0.1, -0.3], 0.2)
    w_BN = np.array([0.02, -0.01, 0.03])
    w_RN_N = np.array([0.001, 0.002, -0.0015])
    dw_RN_N = np.array([1e-5, -2e-5, 3e-5])
    Om = np.array([100.0, -50.0, 30.0, 10.0])

    class G:
        def at(self, t):
            return q_RN, w_RN_N, dw_RN_N

    from attopt.simulation.controllers import attitude_error
    sigma, w_BR, w_RN, dw_RN = attitude_error(q_BN, w_BN, G(), 0.0)
    guid = messaging.AttGuidMsgPayload()
    guid.sigma_BR, guid.omega_BR_B = sigma.tolist(), w_BR.tolist()
    guid.omega_RN_B, guid.domega_RN_B = w_RN.tolist(), dw_RN.tolist()
    gmsg = messaging.AttGuidMsg().write(guid)
    veh = messaging.VehicleConfigMsgPayload()
    veh.ISCPntB_B = J.flatten().tolist()
    vmsg = messaging.VehicleConfigMsg().write(veh)
    fswSetupRW.clearSetup()
    for i in range(4):
        fswSetupRW.create(A_PYR[:, i].tolist(), JS, U_MAX)
    rmsg = fswSetupRW.writeConfigMessage()
    sp = messaging.RWSpeedMsgPayload()
    sp.wheelSpeeds = Om.tolist()
    smsg = messaging.RWSpeedMsg().write(sp)
    ctl = mrpFeedback.mrpFeedback()
    ctl.K, ctl.P, ctl.Ki, ctl.integralLimit = 1.5, 7.0, 0.02, 0.5
    ctl.guidInMsg.subscribeTo(gmsg)
    ctl.vehConfigInMsg.subscribeTo(vmsg)
    ctl.rwParamsInMsg.subscribeTo(rmsg)
    ctl.rwSpeedsInMsg.subscribeTo(smsg)
    sim.AddModelToTask("t", ctl)
    rec = ctl.cmdTorqueOutMsg.recorder()
    sim.AddModelToTask("t", rec)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(0.3))
    sim.ExecuteSimulation()
    bsk = np.array(rec.torqueRequestBody)
    ours = MRPFeedback(1.5, 7.0, Ki=0.02, integral_limit=0.5, inertia_B=J, guidance=G(),
                       rate_hz=10, wheel_axes_B=A_PYR)
    h_w = JS * (A_PYR.T @ w_BN + Om)
    mine = np.array([ours.torque(t, q_BN, w_BN, h_w) for t in (0.0, 0.1, 0.2, 0.3)])
    np.testing.assert_allclose(mine, bsk[: len(mine)], rtol=1e-12, atol=1e-15)
    assert np.abs(mine[-1] - mine[0]).max() > 1e-6           # the integral term did act


@pytest.mark.parametrize("fast_path", [True, False], ids=["fast_path", "python_loop"])
def test_closed_loop_slew_matches_basilisk(fast_path):
    sig, om, speeds = _basilisk_slew()
    run = _attopt_slew(fast_path)
    # the fast path (attopt.simulation.fastpath) flies every period here (pinv allocation)
    assert run.counters["fast_path"]["periods"] == (run.counters["loop_periods"]
                                                    if fast_path else 0)
    n = min(len(sig), len(run.t_s))
    q_b = quat_from_mrp(sig[:n])
    ang = _angle(q_b, run.block("q_BN")[:n])
    assert np.rad2deg(ang).max() < 1e-6                               # deg
    np.testing.assert_allclose(run.block("omega_B")[:n], om[:n], atol=1e-9)
    Om = run.block("h_w")[:n] / JS - run.block("omega_B")[:n] @ A_PYR
    np.testing.assert_allclose(Om, speeds[:n], atol=1e-9 * 100)       # rad/s, of ~100 rad/s
    # the slew itself happened: 60 deg, settled
    assert np.rad2deg(_angle(Q_TARGET, run.block("q_BN")[-1])) < 0.1
    assert np.rad2deg(_angle(Q_TARGET, run.block("q_BN")[0])) == pytest.approx(60.0)


def _basilisk_gg_orbit(orbit, mu, q0, w0, t_end, dt):
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("dyn", macros.sec2nano(dt)))
    sc = spacecraft.Spacecraft()
    sc.hub.mHub = 100.0
    sc.hub.r_BcB_B = [[0.0], [0.0], [0.0]]
    sc.hub.IHubPntBc_B = simHelpers.np2EigenMatrix3d(J_HUB.flatten())
    sc.hub.sigma_BNInit = [[v] for v in mrp_shadow(mrp_from_quat(q0))]
    sc.hub.omega_BN_BInit = [[v] for v in w0]
    r0, v0 = orbit.state(0.0)
    sc.hub.r_CN_NInit = [[v] for v in r0]
    sc.hub.v_CN_NInit = [[v] for v in v0]
    grav = simIncludeGravBody.gravBodyFactory()
    earth = grav.createEarth()
    earth.isCentralBody = True
    earth.mu = mu
    sc.gravField.gravBodies = spacecraft.GravBodyVector(list(grav.gravBodies.values()))
    sim.AddModelToTask("dyn", sc, 1)
    _add_wheels(sim, sc, A_SKEW, 0.05, np.array([50.0, -30.0, 20.0, 40.0]), "dyn")
    gg = GravityGradientEffector.GravityGradientEffector()
    gg.addPlanetName(earth.planetName)
    sc.addDynamicEffector(gg)
    sim.AddModelToTask("dyn", gg, 3)
    rec = sc.scStateOutMsg.recorder(macros.sec2nano(t_end / 10))
    sim.AddModelToTask("dyn", rec)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(t_end))
    sim.ExecuteSimulation()
    return (np.array(rec.times()) * 1e-9, np.array(rec.sigma_BN), np.array(rec.omega_BN_B),
            np.array(rec.r_BN_N))


def test_gravity_gradient_with_skew_wheels_matches_basilisk_over_one_orbit():
    # 3+1 skew set with 0.05 kg m^2 rotors spinning, no motor torque, one orbit: attopt's
    # gravity gradient with the total inertia J + sum Js a a^T equals Basilisk's
    # GravityGradientEffector; with the plant's J alone it does not
    mu = 3.98600436e14                       # Basilisk's Earth
    orbit = KeplerOrbit(a_m=6.921e6, e=0.01, i_rad=0.9, raan_rad=0.3, argp_rad=0.5, M0_rad=0.2,
                        mu_m3_s2=mu)
    T = 10 * round(orbit.period_s / 10)          # one orbit, in whole 10 s periods
    q0 = quat_from_axis_angle([0.3, 0.2, -0.9], 0.8)
    w0 = np.array([1e-3, -5e-4, 8e-4])
    Om0 = np.array([50.0, -30.0, 20.0, 40.0])
    tb, sig, om, r = _basilisk_gg_orbit(orbit, mu, q0, w0, T, 0.1)
    k = len(tb) - 1
    assert tb[k] == pytest.approx(k * T / 10, abs=1e-6) and k >= 9
    np.testing.assert_allclose(r[k], orbit.state(tb[k])[0], rtol=1e-8)      # same orbit
    spec = WheelArraySpec(axes_B=A_SKEW, spin_inertia_kg_m2=0.05, max_torque_Nm=1.0,
                          max_momentum_Nms=100.0)
    body = RigidBodySpec(J_HUB - rotor_spin_inertia_B([spec]))
    x0 = np.r_[q0, w0, 0.05 * (A_SKEW.T @ w0 + Om0)]
    out = {}
    for name, R in (("total", rotor_spin_inertia_B([spec])), ("plant_J_only", None)):
        plant = assemble_plant(body, [wheel_part(spec)], [gravity_gradient(body, orbit, R)])
        X = TruthSimulator(plant, T / 10, int(round(T / 10 / 0.1))).run_open_loop(
            x0, np.zeros((10, 4)))
        out[name] = X
    qb = quat_from_mrp(sig)
    err_total = np.rad2deg(_angle(qb[k], out["total"][k, :4]))
    err_old = np.rad2deg(_angle(qb[k], out["plant_J_only"][k, :4]))
    assert err_total < 1e-6, err_total
    np.testing.assert_allclose(out["total"][k, 4:7], om[k], atol=1e-9)
    assert err_old > 100 * err_total                       # the defect of issue 11 item 10

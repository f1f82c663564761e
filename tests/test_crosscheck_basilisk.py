"""attopt's symbolic plant against Basilisk (a trusted spacecraft simulator), to round-off.

Basilisk integrates its spacecraft hub + reaction-wheel effectors with fixed-step RK4; attopt's
CasADi plant is integrated by CVODES at rtol 1e-12. Both start from the same state and hold the
same motor and external torques. Mapping of conventions (checked by the momentum test below):
Basilisk's hub inertia includes the rotors' spin inertia and its wheel state is the speed
relative to the body, so ``J_attopt = J_hub - Js A A^T`` and ``h_w = Js (A^T w + Omega)``.
"""
import warnings

import numpy as np
import pytest

bsk = pytest.importorskip("Basilisk")

from Basilisk.architecture import messaging  # noqa: E402
from Basilisk.simulation import extForceTorque, reactionWheelStateEffector, spacecraft  # noqa: E402
from Basilisk.utilities import SimulationBaseClass, macros, simHelpers, simIncludeRW  # noqa: E402

from attopt.actuators.body_torque import BodyTorqueSpec, body_torque_part  # noqa: E402
from attopt.actuators.wheels import WheelArraySpec, wheel_part  # noqa: E402
from attopt.dynamics.integrators import simulate_zoh  # noqa: E402
from attopt.dynamics.plant import assemble_plant  # noqa: E402
from attopt.dynamics.quaternion import mrp_from_quat, mrp_shadow, quat_from_mrp  # noqa: E402
from attopt.dynamics.rigid_body import RigidBodySpec  # noqa: E402

J = np.array([[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]])  # B2 inertia, kg m^2
a = 1 / np.sqrt(3)
A = np.array([[-a, a, a, -a], [-a, -a, a, a], [a, a, a, a]])  # B2 pyramid
JS = 0.02                      # rotor spin inertia, kg m^2
SIGMA0 = np.array([0.1, -0.2, 0.05])
W0 = np.array([0.01, -0.02, 0.015])
OMEGA0 = np.array([100.0, -50.0, 30.0, 0.0])   # wheel speeds relative to the body, rad/s
T_END, DT = 60.0, 0.01


def _basilisk(motor_torque, ext_torque_B, wheels=True):
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("t", macros.sec2nano(DT)))
    sc = spacecraft.Spacecraft()
    sc.hub.mHub = 100.0
    sc.hub.r_BcB_B = [[0.0], [0.0], [0.0]]
    sc.hub.IHubPntBc_B = simHelpers.np2EigenMatrix3d(J.flatten())
    sc.hub.sigma_BNInit = [[v] for v in SIGMA0]
    sc.hub.omega_BN_BInit = [[v] for v in W0]
    rrec = None
    if wheels:
        fac = simIncludeRW.rwFactory()
        for i in range(4):
            fac.create("custom", A[:, i].tolist(), Omega=OMEGA0[i] * 60 / (2 * np.pi), Js=JS,
                       Jt=1e-12, Jg=1e-12, u_max=1.0, maxMomentum=100.0, rWB_B=[0.0, 0.0, 0.0],
                       RWModel=messaging.BalancedWheels)
        rws = reactionWheelStateEffector.ReactionWheelStateEffector()
        fac.addToSpacecraft("rws", rws, sc)
        payload = messaging.ArrayMotorTorqueMsgPayload()
        payload.motorTorque = list(motor_torque) + [0.0] * 32
        cmd = messaging.ArrayMotorTorqueMsg().write(payload)
        rws.rwMotorCmdInMsg.subscribeTo(cmd)
        sim.AddModelToTask("t", rws, 2)
        rrec = rws.rwSpeedOutMsg.recorder()
        sim.AddModelToTask("t", rrec)
    ext = extForceTorque.ExtForceTorque()
    ext.extTorquePntB_B = [[v] for v in ext_torque_B]
    sc.addDynamicEffector(ext)
    sim.AddModelToTask("t", ext, 3)
    sim.AddModelToTask("t", sc, 1)
    rec = sc.scStateOutMsg.recorder()
    sim.AddModelToTask("t", rec)
    log = sc.logger(["totRotAngMomPntC_N"])
    sim.AddModelToTask("t", log)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(T_END))
    sim.ExecuteSimulation()
    speeds = None if rrec is None else np.array(rrec.wheelSpeeds)[:, :4]
    return (np.array(rec.sigma_BN), np.array(rec.omega_BN_B), speeds,
            np.array(log.totRotAngMomPntC_N))


def _attopt(motor_torque, ext_torque_B, wheels=True):
    parts = [body_torque_part(BodyTorqueSpec(1.0))]
    J_ours = J
    x0 = np.concatenate([quat_from_mrp(SIGMA0), W0])
    u = np.asarray(ext_torque_B, dtype=float)
    if wheels:
        spec = WheelArraySpec(axes_B=A, spin_inertia_kg_m2=JS, max_torque_Nm=1.0,
                              max_momentum_Nms=100.0)
        parts.append(wheel_part(spec))
        J_ours = J - JS * A @ A.T
        x0 = np.concatenate([x0, JS * (A.T @ W0 + OMEGA0)])
        u = np.concatenate([u, motor_torque])
    plant = assemble_plant(RigidBodySpec(J_ours), parts)
    X, _, _ = simulate_zoh(plant.ode, x0, [0.0, T_END], u[None, :], samples_per_interval=1)
    return plant, X[-1]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def test_torque_free_rigid_body_matches_basilisk():
    sig, om, _, _ = _basilisk(np.zeros(4), np.zeros(3), wheels=False)
    _, x = _attopt(np.zeros(4), np.zeros(3), wheels=False)
    np.testing.assert_allclose(mrp_shadow(mrp_from_quat(x[:4])), mrp_shadow(sig[-1]), atol=1e-9)
    np.testing.assert_allclose(x[4:7], om[-1], atol=1e-10)


@pytest.mark.parametrize("motor, ext", [
    (np.zeros(4), np.zeros(3)),
    (np.array([0.01, -0.005, 0.002, 0.008]), np.zeros(3)),
    (np.array([0.01, -0.005, 0.002, 0.008]), np.array([1e-3, -2e-3, 5e-4])),
])
def test_wheels_and_external_torque_match_basilisk(motor, ext):
    sig, om, speeds, _ = _basilisk(motor, ext)
    _, x = _attopt(motor, ext)
    np.testing.assert_allclose(mrp_shadow(mrp_from_quat(x[:4])), mrp_shadow(sig[-1]), atol=2e-9)
    np.testing.assert_allclose(x[4:7], om[-1], atol=1e-9)
    wheel_speed = x[7:] / JS - A.T @ x[4:7]
    np.testing.assert_allclose(wheel_speed, speeds[-1], atol=1e-8)  # rad/s, of ~100 rad/s


def test_angular_momentum_mapping_matches_basilisk():
    """Basilisk's own total angular momentum equals attopt's H_N for the mapped state."""
    sig, om, speeds, H = _basilisk(np.array([0.01, -0.005, 0.002, 0.008]), np.zeros(3))
    plant, _ = _attopt(np.zeros(4), np.zeros(3))
    for k in (1, len(H) // 2, len(H) - 1):
        x = np.concatenate([quat_from_mrp(sig[k]), om[k], JS * (A.T @ om[k] + speeds[k])])
        np.testing.assert_allclose(np.asarray(plant.momentum(x)[1]).ravel(), H[k], atol=1e-12)

"""Basilisk's counterpart of attopt's perfect-knowledge wheel PD loop, for cross-checks and the
benchmark (optional: needs the ``bsk`` package).

Conventions mapping (tests/test_crosscheck_basilisk.py): Basilisk's hub inertia includes the
rotors' spin inertia and its wheel state is the speed relative to the body, so
``J_hub = J_attopt + Js A A^T`` and ``h_w = Js (A^T w + Omega)``; ``sigma_BN`` MRPs <->
scalar-last ``q_BN``. The dynamics task (spacecraft + reactionWheelStateEffector, RK4) runs
before the flight-software task (inertial3D + attTrackingError + mrpFeedback +
rwMotorTorque) at every tick, so the motor torques computed at ``t_k`` act on
``[t_k, t_k+1)``, as in :class:`attopt.simulation.loop.ClosedLoop`.
"""
from __future__ import annotations

import time

import numpy as np

__all__ = ["basilisk_wheel_pd"]


def basilisk_wheel_pd(J_attopt, A, Js, K, P, q_target_BN, *, omega0_wheels=None,
                      u_max=0.1, h_max=100.0, dt_dyn=0.01, dt_fsw=0.1, t_end=120.0,
                      record_dt=None, ISC=None):
    """Fly the PD slew in Basilisk; returns ``(t_s, sigma_BN, omega_BN_B, wheel_speeds,
    wall_s)`` recorded every ``record_dt`` (default ``dt_fsw``), ``wall_s`` the time of
    ``ExecuteSimulation``. ``ISC``: the flight software's inertia (default ``J_attopt``).
    Units: ``u_max`` wheel torque limit (N m), ``h_max`` wheel momentum limit (N m s),
    ``dt_dyn``, ``dt_fsw``, ``t_end``, ``record_dt`` in s."""
    from Basilisk.architecture import messaging
    from Basilisk.fswAlgorithms import attTrackingError, inertial3D, mrpFeedback, rwMotorTorque
    from Basilisk.simulation import reactionWheelStateEffector, simpleNav, spacecraft
    from Basilisk.utilities import (SimulationBaseClass, fswSetupRW, macros, simHelpers,
                                    simIncludeRW)

    from attopt.dynamics.quaternion import mrp_from_quat, mrp_shadow
    J = np.asarray(J_attopt, dtype=float)
    A = np.asarray(A, dtype=float)
    n = A.shape[1]
    om0 = np.zeros(n) if omega0_wheels is None else np.asarray(omega0_wheels, dtype=float)
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("dyn", macros.sec2nano(dt_dyn)), 100)
    proc.addTask(sim.CreateNewTask("fsw", macros.sec2nano(dt_fsw)), 50)
    sc = spacecraft.Spacecraft()
    sc.hub.mHub = 100.0
    sc.hub.r_BcB_B = [[0.0], [0.0], [0.0]]
    sc.hub.IHubPntBc_B = simHelpers.np2EigenMatrix3d((J + Js * A @ A.T).flatten())
    sc.hub.sigma_BNInit = [[0.0], [0.0], [0.0]]
    sc.hub.omega_BN_BInit = [[0.0], [0.0], [0.0]]
    sim.AddModelToTask("dyn", sc, 1)
    fac = simIncludeRW.rwFactory()
    for i in range(n):
        fac.create("custom", A[:, i].tolist(), Omega=om0[i] * 60 / (2 * np.pi), Js=Js,
                   Jt=1e-12, Jg=1e-12, u_max=u_max, maxMomentum=h_max,
                   rWB_B=[0.0, 0.0, 0.0], RWModel=messaging.BalancedWheels)
    rws = reactionWheelStateEffector.ReactionWheelStateEffector()
    fac.addToSpacecraft("rws", rws, sc)
    sim.AddModelToTask("dyn", rws, 2)
    nav = simpleNav.SimpleNav()
    nav.scStateInMsg.subscribeTo(sc.scStateOutMsg)
    sim.AddModelToTask("dyn", nav, 0)
    ref = inertial3D.inertial3D()
    ref.sigma_R0N = mrp_shadow(mrp_from_quat(np.asarray(q_target_BN, dtype=float))).tolist()
    sim.AddModelToTask("fsw", ref, 10)
    err = attTrackingError.attTrackingError()
    err.attNavInMsg.subscribeTo(nav.attOutMsg)
    err.attRefInMsg.subscribeTo(ref.attRefOutMsg)
    sim.AddModelToTask("fsw", err, 9)
    veh = messaging.VehicleConfigMsgPayload()
    veh.ISCPntB_B = (J if ISC is None else np.asarray(ISC, dtype=float)).flatten().tolist()
    vmsg = messaging.VehicleConfigMsg().write(veh)
    fswSetupRW.clearSetup()
    for i in range(n):
        fswSetupRW.create(A[:, i].tolist(), Js, u_max)
    rmsg = fswSetupRW.writeConfigMessage()
    ctl = mrpFeedback.mrpFeedback()
    ctl.K, ctl.P, ctl.Ki, ctl.integralLimit = K, P, -1.0, 1.0
    ctl.guidInMsg.subscribeTo(err.attGuidOutMsg)
    ctl.vehConfigInMsg.subscribeTo(vmsg)
    ctl.rwParamsInMsg.subscribeTo(rmsg)
    ctl.rwSpeedsInMsg.subscribeTo(rws.rwSpeedOutMsg)
    sim.AddModelToTask("fsw", ctl, 8)
    mot = rwMotorTorque.rwMotorTorque()
    mot.controlAxes_B = [1, 0, 0, 0, 1, 0, 0, 0, 1]
    mot.vehControlInMsg.subscribeTo(ctl.cmdTorqueOutMsg)
    mot.rwParamsInMsg.subscribeTo(rmsg)
    sim.AddModelToTask("fsw", mot, 7)
    rws.rwMotorCmdInMsg.subscribeTo(mot.rwMotorTorqueOutMsg)
    rdt = dt_fsw if record_dt is None else record_dt
    rec = sc.scStateOutMsg.recorder(macros.sec2nano(rdt))
    wrec = rws.rwSpeedOutMsg.recorder(macros.sec2nano(rdt))
    sim.AddModelToTask("dyn", rec)
    sim.AddModelToTask("dyn", wrec)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(t_end))
    t0 = time.perf_counter()
    sim.ExecuteSimulation()
    wall = time.perf_counter() - t0
    return (np.array(rec.times()) * 1e-9, np.array(rec.sigma_BN), np.array(rec.omega_BN_B),
            np.array(wrec.wheelSpeeds)[:, :n], wall)

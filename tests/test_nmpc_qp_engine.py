"""The default RTI QP engine (``qp.DenseEngine``, DAQP) solves the QP it is given, checked
against an independent cold DAQP solve of the same condensed QP at every step of the B2 closed
loop. (The engine once keyed its DAQP model by ``id(data)``; CPython reuses the id of a freed
preparation, so now and then a new QP was solved with the previous one's Hessian and rows.)"""
import daqp
import numpy as np

from attopt.dynamics.integrators import rk4_step_function
from attopt.mpc.nmpc import NMPC, AttitudeReference, NMPCSolver, QPBackend
from attopt.mpc.nmpc.b2 import B2_PLANT_SUBSTEPS, b2_plant, b2_spec, b2_target


def _independent(data, dx0):
    """The condensed QP of ``data`` for ``dx0`` solved cold by DAQP: bounds on ``v`` then the
    rows ``lb0 - E dx0 <= L v <= ub0 - E dx0`` (:mod:`attopt.mpc.nmpc.rti`)."""
    Edx = data.E @ dx0
    n_v = data.H.shape[0]
    bu = np.concatenate([data.ubv, data.ub0 - Edx])
    bl = np.concatenate([data.lbv, data.lb0 - Edx])
    big = 1e30  # DAQP's "no bound"
    bu, bl = np.minimum(bu, big), np.maximum(bl, -big)
    v, _, flag, _ = daqp.solve(data.H, data.g0 + data.Gx @ dx0, np.ascontiguousarray(data.L),
                               bu, bl, np.zeros(bu.size, dtype=np.int32), primal_tol=1e-10)
    assert flag >= 1, flag
    return v[:n_v]


def test_every_qp_step_is_the_solution_of_its_own_qp():
    plant, spec = b2_plant(), b2_spec(solver=NMPCSolver.RTI, qp_backend=QPBackend.DAQP)
    ctl = NMPC(plant, spec, AttitudeReference(b2_target()))
    eng = ctl.backend
    N, nu = spec.horizon_intervals, plant.n_u
    feedback, checked = eng.feedback, []

    def spy(data, dx0):  # the engine's public feedback, checked while its data is alive
        step = feedback(data, dx0)
        if step.ok:
            v = _independent(data, dx0)
            err = float(np.max(np.abs(step.dU.ravel() - v[:N * nu])))
            checked.append(err)
            assert err <= 1e-6, f"QP step {len(checked)} off by {err:.3g} ({step.detail})"
        return step

    eng.feedback = spy
    sim = rk4_step_function(plant.ode, B2_PLANT_SUBSTEPS)
    dt = spec.dt_s
    for _ in range(3):  # three closed loops: the freed preparations' ids get reused
        ctl.reset()
        x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
        for k in range(60):
            u = ctl.step(k * dt, x).u
            x = np.asarray(sim(x, u, k * dt, dt)).ravel()
    assert len(checked) == 180


def test_solver_call_counter_counts_the_qps_the_guess_did_not_settle():
    plant = b2_plant()
    ctl = NMPC(plant, b2_spec(qp_backend=QPBackend.DAQP), AttitudeReference(b2_target()))
    sim = rk4_step_function(plant.ode, B2_PLANT_SUBSTEPS)
    x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    details = []
    for k in range(30):
        r = ctl.step(0.5 * k, x)
        details.append(r.detail)
        x = np.asarray(sim(x, r.u, 0.5 * k, 0.5)).ravel()
    eng = ctl.backend
    assert eng.n_qps == 30
    assert eng.n_solver_calls == sum(d.startswith("daqp") for d in details) > 0
    ctl.reset()
    assert eng.n_qps == eng.n_solver_calls == 0

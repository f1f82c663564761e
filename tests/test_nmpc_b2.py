"""NMPC on benchmark B2 (docs/benchmarks.md): the converged controller against an independent
IPOPT solve of the same open-loop OCP written here by hand, RTI against converged, every QP
backend against DAQP, bounds of the applied input."""
import casadi as ca
import numpy as np
import pytest

from attopt.dynamics.integrators import rk4_step_function
from attopt.dynamics.quaternion import quat_angle, quat_error
from attopt.mpc.nmpc import AttitudeReference, NMPC, NMPCSolver, QPBackend
from attopt.mpc.nmpc.b2 import B2_AXES, B2_INERTIA, b2_plant, b2_spec, b2_target
from attopt.mpc.nmpc.qp import make_engine


def _independent_ocp_first_input(x0, q_ref, N=20, dt=0.5):
    """B2's open-loop OCP written from the benchmark text alone (own dynamics, own RK4, own
    error quaternion), solved by IPOPT to 1e-12: the optimal inputs (N, 4)."""
    J, A = ca.DM(B2_INERTIA), ca.DM(B2_AXES)

    def f(x, u):
        q, w, h = x[0:4], x[4:7], x[7:11]
        qv, q4 = q[0:3], q[3]
        qdot = ca.vertcat(0.5 * (q4 * w + ca.cross(qv, w)), -0.5 * ca.dot(qv, w))
        wdot = ca.solve(J, -ca.cross(w, J @ w + A @ h) - A @ u)
        return ca.vertcat(qdot, wdot, u)

    def rk4(x, u):
        k1 = f(x, u)
        k2 = f(x + dt / 2 * k1, u)
        k3 = f(x + dt / 2 * k2, u)
        k4 = f(x + dt * k3, u)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def qe_vec(q):  # vector part of conj(q_ref) (x) q, scalar last, written out
        r = ca.DM(q_ref)
        rv, r4 = -r[0:3], r[3]
        return r4 * q[0:3] + q[3] * rv + ca.cross(rv, q[0:3])

    opti = ca.Opti()
    X = opti.variable(11, N + 1)
    U = opti.variable(4, N)
    cost = 0
    for k in range(N):
        if k > 0:
            cost += 100 * ca.sumsqr(qe_vec(X[0:4, k])) + 10 * ca.sumsqr(X[4:7, k])
        cost += ca.sumsqr(U[:, k])
        opti.subject_to(X[:, k + 1] == rk4(X[:, k], U[:, k]))
        opti.subject_to(opti.bounded(-0.1, U[:, k], 0.1))
        opti.subject_to(opti.bounded(-2.0, X[7:11, k + 1], 2.0))
    cost += 1000 * ca.sumsqr(qe_vec(X[0:4, N])) + 100 * ca.sumsqr(X[4:7, N])
    opti.subject_to(X[:, 0] == x0)
    opti.minimize(cost)
    opti.set_initial(X, np.repeat(np.asarray(x0)[:, None], N + 1, 1))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "tol": 1e-12,
                                                 "acceptable_tol": 1e-12, "sb": "yes"})
    sol = opti.solve()
    return np.asarray(sol.value(U)).T  # (N, 4)


def _x0_mid_manoeuvre():
    """A state partway through the B2 slew (rates and wheel momenta non-zero)."""
    q = np.array([0.1, 0.12, 0.08, 1.0])
    return np.concatenate([q / np.linalg.norm(q), [0.01, -0.02, 0.015], [0.1, -0.2, 0.05, 0.3]])


@pytest.mark.parametrize("solver", [NMPCSolver.SQP_GAUSS_NEWTON, NMPCSolver.IPOPT,
                                    NMPCSolver.SQP_EXACT, NMPCSolver.SQPMETHOD_GAUSS_NEWTON])
@pytest.mark.parametrize("start", ["rest", "moving"])
def test_converged_first_step_equals_independent_ipopt(solver, start):
    x0 = np.r_[0, 0, 0, 1.0, np.zeros(7)] if start == "rest" else _x0_mid_manoeuvre()
    U_ref = _independent_ocp_first_input(x0, b2_target())
    # sqpmethod with the Gauss-Newton Hessian stalls near KKT 1e-9 (its line search: "search
    # direction becomes too small"), so it is held to the default 1e-8, the others to 1e-11
    tol = 1e-8 if solver is NMPCSolver.SQPMETHOD_GAUSS_NEWTON else 1e-11
    ctl = NMPC(b2_plant(), b2_spec(solver=solver, tolerance=tol, max_iterations=200),
               AttitudeReference(b2_target()))
    res = ctl.step(0.0, x0)
    assert res.ok, res.detail
    np.testing.assert_allclose(res.u, U_ref[0], atol=1e-6)
    # the whole planned input sequence, including the unsaturated tail (not only the box)
    np.testing.assert_allclose(res.u_pred, U_ref, atol=1e-6)
    # not only the box: the sequence switches sign (bang-bang from rest) or leaves the bounds
    assert np.any(np.diff(np.sign(U_ref), axis=0) != 0)
    if start == "moving":
        assert np.sum(np.abs(U_ref) < 0.099) >= 10, np.abs(U_ref).round(3)


def _closed_loop(spec, steps=120):
    plant = b2_plant()
    ctl = NMPC(plant, spec, AttitudeReference(b2_target()))
    x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    errs, us = [], []
    fine = rk4_step_function(plant.ode, 1)
    for k in range(steps):
        r = ctl.step(0.5 * k, x)
        assert np.all(r.u <= 0.1 + 1e-12) and np.all(r.u >= -0.1 - 1e-12)
        us.append(r.u)
        for m in range(10):  # the plant: RK4 in 10 sub-steps of 0.05 s, dense for the checks
            x = np.asarray(fine(x, r.u, 0.5 * k + 0.05 * m, 0.05)).ravel()
            errs.append(np.degrees(quat_angle(quat_error(b2_target(), x[:4]))))
    errs = np.array(errs)
    t = 0.05 * np.arange(1, errs.size + 1)
    above = np.flatnonzero(errs >= 0.1)
    settle = t[above[-1] + 1] if above.size else 0.0
    us = np.array(us)
    return settle, float(np.sum(us**2) * 0.5), us, ctl


def test_rti_closed_loop_matches_converged():
    """Issue 7 item 4: same settle time (+-0.1 s) and sum|u|^2 dt within 0.1 %, and both at
    the issue's reference figures for B2 (settle ~20.15 s, sum|u|^2 dt ~0.578, stated to three
    digits there)."""
    s_c, e_c, u_c, ctl_c = _closed_loop(b2_spec(solver=NMPCSolver.SQP_GAUSS_NEWTON))
    s_r, e_r, u_r, ctl_r = _closed_loop(b2_spec(solver=NMPCSolver.RTI))
    assert ctl_c.n_fallbacks == 0 and ctl_r.n_fallbacks == 0
    assert abs(s_c - s_r) <= 0.1 + 1e-9
    assert abs(e_r - e_c) <= 1e-3 * e_c
    assert abs(s_c - 20.15) <= 0.1 + 1e-9
    assert abs(e_c - 0.578) <= 5e-4
    # the loops differ where they should: the RTI is one iteration per step, so during the
    # unsaturated manoeuvre its inputs are close to, not equal to, the converged ones
    mid = slice(12, 40)
    assert np.max(np.abs(u_r[mid] - u_c[mid])) < 1e-3
    assert np.max(np.abs(u_c[mid])) > 1e-2


def test_rti_iterated_at_one_state_converges_to_ipopt():
    """'RTI and converged agree at convergence': the RTI step repeated at the same time and
    state (each repetition re-linearises at the previous step's full step, no shift) reaches
    IPOPT's solution of the NLP (a different algorithm on the same OCP)."""
    x0 = _x0_mid_manoeuvre()
    ctl = NMPC(b2_plant(), b2_spec(), AttitudeReference(b2_target()))
    first = ctl.step(0.0, x0)
    for _ in range(15):
        r = ctl.step(0.0, x0)
    ipopt = NMPC(b2_plant(), b2_spec(solver=NMPCSolver.IPOPT, tolerance=1e-11,
                                     max_iterations=200), AttitudeReference(b2_target()))
    ref = ipopt.step(0.0, x0)
    assert r.ok and ref.ok
    # 1e-6 as in the issue: IPOPT relaxes the input bounds by 1e-8 (bound_relax_factor), which
    # moves the unsaturated inputs by ~2.5e-7 on this problem
    np.testing.assert_allclose(r.u_pred, ref.u_pred, atol=1e-6)
    np.testing.assert_allclose(r.x_pred, ref.x_pred, atol=1e-6)
    assert r.kkt_residual < 1e-8
    assert np.max(np.abs(first.u_pred - ref.u_pred)) > 1e-5  # one iteration is not enough


@pytest.mark.parametrize("backend", [QPBackend.QPSOLVERS, QPBackend.HPIPM, QPBackend.OSQP])
def test_qp_backends_agree_with_daqp(backend):
    """The same RTI QP through the condensed (DAQP) and the sparse (HPIPM, OSQP) forms."""
    plant = b2_plant()
    spec = b2_spec()
    ctl = NMPC(plant, spec, AttitudeReference(b2_target()))
    x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    for k in range(5):
        r = ctl.step(0.5 * k, x)
        x = r.x_pred[1]
    X, U = ctl._Xbar, ctl._Ubar
    P = ctl._params(2.5)
    dx0 = np.random.default_rng(1).normal(size=11) * 1e-4
    ref_eng = make_engine(ctl.formulation, spec, QPBackend.DAQP)
    ref = ref_eng.feedback(ref_eng.prepare(X, U, P), dx0)
    eng = make_engine(ctl.formulation, spec, backend)
    got = eng.feedback(eng.prepare(X, U, P), dx0)
    assert ref.ok
    tol = 1e-4 if backend is QPBackend.OSQP else 1e-5
    np.testing.assert_allclose(got.dU, ref.dU, atol=tol)
    np.testing.assert_allclose(got.dX, ref.dX, atol=tol)


def test_h_w_bound_binds_and_holds():
    """With a 0.25 N m s wheel limit the momentum bound is active; the plan respects it and
    the applied inputs stay in their box."""
    import dataclasses
    from attopt.actuators.wheels import WheelArraySpec, wheel_part
    from attopt.dynamics.plant import assemble_plant
    from attopt.dynamics.rigid_body import RigidBodySpec
    wheels = WheelArraySpec(axes_B=B2_AXES, spin_inertia_kg_m2=0.01, max_torque_Nm=0.1,
                            max_momentum_Nms=0.25)
    plant = assemble_plant(RigidBodySpec(B2_INERTIA), [wheel_part(wheels)])
    spec = dataclasses.replace(b2_spec(), horizon_intervals=10)
    ctl = NMPC(plant, spec, AttitudeReference(b2_target()))
    sim = rk4_step_function(plant.ode, 10)
    x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    hmax = 0.0
    for k in range(60):
        r = ctl.step(0.5 * k, x)
        assert r.ok
        assert np.all(np.abs(r.u) <= 0.1 + 1e-12)
        assert np.all(np.abs(r.x_pred[1:, 7:]) <= 0.25 + 1e-6)
        x = np.asarray(sim(x, r.u, 0.5 * k, 0.5)).ravel()
        hmax = max(hmax, np.max(np.abs(x[7:])))
    assert hmax > 0.24  # the bound was reached (it binds), and held up to RK4 mismatch
    assert hmax <= 0.25 + 1e-3


def test_screened_rows_are_added_back_when_violated(monkeypatch):
    """With every two-sided row screened out of the DAQP set-up, the binding wheel-momentum
    rows are found violated after the solve and added back: same QP solution as qpsolvers'."""
    import dataclasses
    import attopt.mpc.nmpc.qp as qp
    from attopt.actuators.wheels import WheelArraySpec, wheel_part
    from attopt.dynamics.plant import assemble_plant
    from attopt.dynamics.rigid_body import RigidBodySpec
    wheels = WheelArraySpec(axes_B=B2_AXES, spin_inertia_kg_m2=0.01, max_torque_Nm=0.1,
                            max_momentum_Nms=0.25)
    plant = assemble_plant(RigidBodySpec(B2_INERTIA), [wheel_part(wheels)])
    spec = dataclasses.replace(b2_spec(), horizon_intervals=10)
    ctl = NMPC(plant, spec, AttitudeReference(b2_target()))
    x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    ctl._init_guess(0.0, x)
    X, U, P = ctl._Xbar, ctl._Ubar, ctl._params(0.0)
    monkeypatch.setattr(qp, "SCREEN", -1.0)
    eng = make_engine(ctl.formulation, spec, QPBackend.DAQP)
    data = eng.prepare(X, U, P)
    assert eng._model[1].size == 0  # nothing set up but the boxes
    got = eng.feedback(data, np.zeros(11))
    ref_eng = make_engine(ctl.formulation, spec, QPBackend.QPSOLVERS)
    ref = ref_eng.feedback(ref_eng.prepare(X, U, P), np.zeros(11))
    assert got.ok and ref.ok
    assert eng._model[1].size > 0  # rows were added back
    np.testing.assert_allclose(got.dU, ref.dU, atol=1e-7)
    assert np.max(np.abs(got.dX[:, 7:])) > 0.249  # the momentum bound binds


def _qp_objective_and_violation(data, dx0, dU, s):
    v = np.r_[dU.ravel(), s.ravel()]
    g = data.g0 + data.Gx @ dx0
    Lv, Edx = data.L @ v, data.E @ dx0
    viol = max(np.max(v - data.ubv, initial=0.0), np.max(data.lbv - v, initial=0.0),
               np.max(Lv - (data.ub0 - Edx), initial=0.0),
               np.max((data.lb0 - Edx) - Lv, initial=0.0))
    return 0.5 * v @ data.H @ v + g @ v, viol


def test_working_set_guess_solves_the_qp_or_is_refused():
    """The DAQP engine's closed-form solve on the shifted working set, along a closed loop whose
    QPs have saturated inputs and binding wheel-momentum rows (0.25 N m s): every accepted
    solution is feasible and no worse than qpsolvers' DAQP on the same QP (an independent
    solve); the guess is used with active bounds, with active rows, and, when the working set
    changes, is refused and corrected (working-set changes, or DAQP)."""
    import dataclasses
    import attopt.mpc.nmpc.qp as qp
    from attopt.actuators.wheels import WheelArraySpec, wheel_part
    from attopt.dynamics.plant import assemble_plant
    from attopt.dynamics.rigid_body import RigidBodySpec
    wheels = WheelArraySpec(axes_B=B2_AXES, spin_inertia_kg_m2=0.01, max_torque_Nm=0.1,
                            max_momentum_Nms=0.25)
    plant = assemble_plant(RigidBodySpec(B2_INERTIA), [wheel_part(wheels)])
    spec = dataclasses.replace(b2_spec(), horizon_intervals=10, qp_backend=QPBackend.DAQP)
    ctl = NMPC(plant, spec, AttitudeReference(b2_target()))
    ref_eng = make_engine(ctl.formulation, spec, QPBackend.QPSOLVERS)
    eng = ctl.backend
    seen = {"bounds": 0, "rows": 0, "changed": 0, "refused": 0}
    orig = qp.DenseEngine.feedback

    def checked(self, data, dx0):
        res = orig(self, data, dx0)
        if self is not eng:
            return res
        if res.detail.startswith("working set"):
            sense = self._sense  # the accepted working set
            n_v = self.condenser.n_v
            seen["changed"] += "change" in res.detail
            seen["bounds"] += bool(np.any(sense[:n_v] & 1))
            seen["rows"] += bool(np.any(sense[n_v:] & 1))
            ref = ref_eng._solve(data, data.g0 + data.Gx @ dx0, data.lb0 - data.E @ dx0,
                                 data.ub0 - data.E @ dx0)
            assert ref[1]
            N, nu = self.form.N, self.form.n_u
            f_ref, v_ref = _qp_objective_and_violation(data, dx0, ref[0][:N * nu],
                                                       ref[0][N * nu:])
            f, viol = _qp_objective_and_violation(data, dx0, res.dU, res.s)
            assert viol <= 1e-11
            assert f <= f_ref + 1e-10 * (1 + abs(f_ref))
            np.testing.assert_allclose(res.dU.ravel(), ref[0][:N * nu], atol=1e-5)
        elif res.ok:
            seen["refused"] += data.fast is not None
        return res

    sim = rk4_step_function(plant.ode, 10)
    x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    try:
        qp.DenseEngine.feedback = checked
        for k in range(50):
            r = ctl.step(0.5 * k, x)
            assert r.ok
            x = np.asarray(sim(x, r.u, 0.5 * k, 0.5)).ravel()
    finally:
        qp.DenseEngine.feedback = orig
    assert seen["bounds"] >= 3 and seen["rows"] >= 3, seen
    assert seen["changed"] + seen["refused"] >= 2, seen


def test_wrong_working_set_is_refused():
    """A working set that is wrong (every input at its upper bound) fails the KKT check: the
    QP goes to DAQP and the solution is the same as from a cold start."""
    ctl = NMPC(b2_plant(), b2_spec(), AttitudeReference(b2_target()))
    x = _x0_mid_manoeuvre()
    ctl._init_guess(0.0, x)
    X, U, P = ctl._Xbar, ctl._Ubar, ctl._params(0.0)
    eng = make_engine(ctl.formulation, b2_spec(), QPBackend.DAQP)
    cold = eng.feedback(eng.prepare(X, U, P), np.zeros(11))
    eng.reset_warm_start()
    eng._sense = np.zeros_like(eng._cold)
    eng._sense[:80] = 1  # all 80 input steps "at the upper bound"
    data = eng.prepare(X, U, P)
    assert data.fast is not None
    got = eng.feedback(data, np.zeros(11))
    assert got.ok and got.detail.startswith("daqp")
    np.testing.assert_allclose(got.dU, cold.dU, atol=1e-9)


def test_working_set_one_change_short_is_corrected():
    """The saturated first QP from rest: its solution's working set with one active bound
    removed is refused, corrected by one working-set change, and gives the same solution."""
    ctl = NMPC(b2_plant(), b2_spec(), AttitudeReference(b2_target()))
    x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    ctl._init_guess(0.0, x)
    X, U, P = ctl._Xbar, ctl._Ubar, ctl._params(0.0)
    eng = make_engine(ctl.formulation, b2_spec(), QPBackend.DAQP)
    ref = eng.feedback(eng.prepare(X, U, P), np.zeros(11))
    active = np.flatnonzero(eng._sense[:80] & 1)
    assert ref.ok and active.size >= 40
    sense = eng._sense.copy()
    sense[active[active.size // 2]] = 0
    eng._sense = sense
    got = eng.feedback(eng.prepare(X, U, P), np.zeros(11))
    assert got.ok and "1 change(s)" in got.detail, got.detail
    np.testing.assert_allclose(got.dU, ref.dU, atol=1e-9)

"""The generated C QP solver (Goldfarb-Idnani, ``attopt/codegen/csrc/aqp.c``) against DAQP."""

import numpy as np
import pytest

from attopt.mpc.nmpc.compiled import have_compiler
import qpsolvers

pytestmark = pytest.mark.skipif(not have_compiler(),
                                reason="no C compiler (apt-get install gcc)")


@pytest.fixture(scope="module")
def solver():
    from attopt.codegen.qp import CQPSolver
    return CQPSolver()


def _random_qp(rng, n, m, meq, degenerate=False):
    M = rng.normal(size=(n, n))
    H = M @ M.T + 0.05 * np.eye(n)
    g = rng.normal(size=n) * 3
    lb, ub = -rng.uniform(0.1, 1, n), rng.uniform(0.1, 1, n)
    A = rng.normal(size=(m, n))
    lbA, ubA = -rng.uniform(0, 1, m), rng.uniform(0, 1, m)
    Aeq = rng.normal(size=(meq, n))
    beq = Aeq @ rng.uniform(-0.05, 0.05, n)
    if degenerate and m >= 2:
        A[1] = A[0]                       # duplicated row: dependent active constraints
        lbA[1], ubA[1] = lbA[0], ubA[0]
        lb[0] = ub[0] = 0.3 * ub[0]       # a variable fixed by its bounds
        if meq >= 1:                      # a redundant (consistent) equality
            Aeq = np.vstack([Aeq, 2 * Aeq[0]])
            beq = np.r_[beq, 2 * beq[0]]
    return H, g, Aeq, beq, lb, ub, A, lbA, ubA


def _daqp(H, g, Aeq, beq, lb, ub, A, lbA, ubA):
    m = A.shape[0]
    G = np.vstack([A, -A]) if m else None
    h = np.r_[ubA, -lbA] if m else None
    return qpsolvers.solve_qp(H, g, G, h, Aeq if len(beq) else None, beq if len(beq) else None,
                              lb, ub, solver="daqp")


@pytest.mark.parametrize("degenerate", [False, True])
def test_random_qps_equal_daqp(solver, degenerate):
    from attopt.codegen.qp import QPStatus
    rng = np.random.default_rng(11 + degenerate)
    worst, compared = 0.0, 0
    for _ in range(150):
        n = int(rng.integers(3, 40))
        m, meq = int(rng.integers(2, 30)), int(rng.integers(0, 4))
        H, g, Aeq, beq, lb, ub, A, lbA, ubA = _random_qp(rng, n, m, meq, degenerate)
        ref = _daqp(H, g, Aeq, beq, lb, ub, A, lbA, ubA)
        r = solver.solve(H, g, Aeq=Aeq if len(beq) else None, beq=beq if len(beq) else None,
                         lbx=lb, ubx=ub, A=A, lbA=lbA, ubA=ubA)
        if ref is None:   # DAQP says infeasible: so must we
            assert r.status & QPStatus.INFEASIBLE
            continue
        assert r.status == QPStatus.OK, r
        assert r.max_violation <= 1e-9
        worst = max(worst, float(np.max(np.abs(r.x - ref))))
        compared += 1
    assert compared > 100
    assert worst < 1e-8


def test_nmpc_sized_qp_box_and_rows(solver):
    """80 variables with box bounds and 40 general rows (the condensed NMPC QP's shape)."""
    rng = np.random.default_rng(3)
    H, g, Aeq, beq, lb, ub, A, lbA, ubA = _random_qp(rng, 80, 40, 0)
    g *= 10                                       # many active bounds
    ref = _daqp(H, g, Aeq, beq, lb, ub, A, lbA, ubA)
    r = solver.solve(H, g, lbx=lb, ubx=ub, A=A, lbA=lbA, ubA=ubA)
    assert r.ok and r.n_active > 10
    np.testing.assert_allclose(r.x, ref, atol=1e-9)


def test_infeasible_problems_are_reported(solver):
    from attopt.codegen.qp import QPStatus
    H, g = np.eye(2), np.zeros(2)
    # x0 + x1 >= 1 and x0 + x1 <= -1 written as two rows
    r = solver.solve(H, g, A=[[1, 1], [1, 1]], lbA=[1, -1e30], ubA=[1e30, -1])
    assert r.status & QPStatus.INFEASIBLE
    # box bounds crossing
    r = solver.solve(H, g, lbx=[0, 1], ubx=[1, 0])
    assert r.status & QPStatus.INFEASIBLE
    # inconsistent equalities
    r = solver.solve(H, g, Aeq=[[1, 0], [2, 0]], beq=[1, 3])
    assert r.status & QPStatus.INFEASIBLE
    # equality outside the box
    r = solver.solve(H, g, Aeq=[[1, 1]], beq=[5], lbx=[-1, -1], ubx=[1, 1])
    assert r.status & QPStatus.INFEASIBLE


def test_bad_inputs_have_their_bits(solver):
    from attopt.codegen.qp import QPStatus
    r = solver.solve(np.eye(2), [np.nan, 0.0])
    assert r.status == QPStatus.NONFINITE_INPUT and np.all(r.x == 0)
    r = solver.solve([[1.0, 0], [0, np.inf]], [0.0, 0.0])
    assert r.status == QPStatus.NONFINITE_INPUT
    r = solver.solve(np.eye(2), [0.0, 0.0], lbx=[np.nan, 0.0])
    assert r.status == QPStatus.NONFINITE_INPUT
    r = solver.solve([[1.0, 2.0], [2.0, 1.0]], [0.0, 0.0])       # indefinite
    assert r.status == QPStatus.NOT_CONVEX
    # overflow inside the iteration: huge but finite data
    r = solver.solve(np.eye(2) * 1e-300, [1e300, 1e300], lbx=[0, 0], ubx=[1, 1])
    assert r.status & (QPStatus.NONFINITE_OUTPUT | QPStatus.NOT_CONVEX)


def test_iteration_cap_is_reported():
    from attopt.codegen.qp import CQPSolver, QPStatus
    rng = np.random.default_rng(5)
    H, g, Aeq, beq, lb, ub, A, lbA, ubA = _random_qp(rng, 30, 20, 0)
    g *= 20
    r = CQPSolver(max_iter=2).solve(H, g, lbx=lb, ubx=ub, A=A, lbA=lbA, ubA=ubA)
    assert r.status & QPStatus.MAX_ITER and r.iterations == 2


def test_float_build_close_to_double():
    from attopt.codegen.qp import CQPSolver
    rng = np.random.default_rng(8)
    H, g, Aeq, beq, lb, ub, A, lbA, ubA = _random_qp(rng, 20, 10, 1)
    d = CQPSolver().solve(H, g, Aeq=Aeq, beq=beq, lbx=lb, ubx=ub, A=A, lbA=lbA, ubA=ubA)
    f = CQPSolver(float32=True).solve(H, g, Aeq=Aeq, beq=beq, lbx=lb, ubx=ub, A=A, lbA=lbA,
                                      ubA=ubA)
    assert d.ok and f.ok
    np.testing.assert_allclose(f.x, d.x, atol=2e-4)


def test_c_qp_workspace_is_sized_by_the_c_macros_and_bad_shapes_are_named():
    """The Python wrapper sizes the C workspace with aqp.h's own macros (exported as
    functions), and a constraint matrix with the wrong number of columns is a named error."""
    from attopt.codegen.qp import CQPSolver
    from attopt.errors import DimensionError
    s = CQPSolver()
    for n, meq, m in ((1, 0, 0), (5, 2, 7), (40, 0, 30)):
        assert s._lib.aqp_work_size(n, meq, m) == 3 * n * n + 10 * n + 2 * m + meq + 8
        assert s._lib.aqp_iwork_size(n, meq, m) == 5 * n + 4 * m + meq + 8
    with pytest.raises(DimensionError) as e:
        s.solve(np.eye(2), [1.0, 1.0], Aeq=np.ones(3), beq=[1.0])
    assert e.value.field == "Aeq"

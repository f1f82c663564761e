"""Magnetorquer (+ wheel) allocation: the QP reproduces the notes' cross-product law and hybrid
law where those are optimal, respects the dipole limits, and is exact with wheels."""
import numpy as np
import pytest
from scipy.optimize import linprog, minimize

from attopt.actuators.magnetorquers import MagnetorquerArraySpec, cross_product_law, hybrid_law
from attopt.actuators.wheels import WheelArraySpec
from attopt.mpc.allocation import MagneticAllocator

RNG = np.random.default_rng(11)


def test_magnetorquers_alone_give_the_cross_product_law():
    alloc = MagneticAllocator(MagnetorquerArraySpec(50.0))
    for _ in range(15):
        B, T = RNG.normal(size=3) * 3e-5, RNG.normal(size=3) * 2e-4
        r = alloc.allocate(T, B)
        m_law = cross_product_law(T, B)
        assert np.abs(m_law).max() < 50.0
        assert r.status == "saturated: least torque error" and not r.feasible
        np.testing.assert_allclose(r.u, m_law, rtol=1e-5, atol=1e-6 * np.abs(m_law).max())
        # the error is exactly the torque component along B
        assert r.error == pytest.approx(abs(T @ B) / np.linalg.norm(B), rel=1e-6)
    # a command normal to B is feasible and exact
    B = np.array([1e-5, -2e-5, 3e-5])
    T = np.cross(B, [1.0, 2.0, 0.5]) * 3.0
    r = alloc.allocate(T, B)
    assert r.feasible
    np.testing.assert_allclose(r.u, cross_product_law(T, B), rtol=1e-6)


def test_dipole_limits_respected_and_better_than_scaling_the_law():
    spec = MagnetorquerArraySpec(1.0)
    alloc = MagneticAllocator(spec)
    for _ in range(15):
        B, T = RNG.normal(size=3) * 3e-5, RNG.normal(size=3) * 2e-4
        r = alloc.allocate(T, B)
        assert np.all(np.abs(r.u) <= 1.0 + 1e-12)
        m_sat = spec.saturate(cross_product_law(T, B))
        assert r.error <= np.linalg.norm(np.cross(m_sat, B) - T) + 1e-12


def test_two_coils_plus_z_wheel_is_the_notes_hybrid_law():
    mtq = MagnetorquerArraySpec(100.0, axes_B=[[1, 0], [0, 1], [0, 0]], require_three_axis=False)
    wheel = WheelArraySpec(axes_B=[0, 0, 1], spin_inertia_kg_m2=0.01, max_torque_Nm=1.0,
                           max_momentum_Nms=1.0, require_three_axis=False)
    alloc = MagneticAllocator(mtq, wheel)
    used = 0
    for _ in range(15):
        B, T = RNG.normal(size=3) * 3e-5, RNG.normal(size=3) * 1e-4
        r = alloc.allocate(T, B)
        m, tau = hybrid_law(T, B)
        if np.abs(m).max() > 100 or abs(tau) > 1:
            continue
        used += 1
        assert r.feasible
        d, m_B, tau_w = alloc.split(r)
        np.testing.assert_allclose(m_B, m, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(tau_w, [tau], rtol=1e-6, atol=1e-12)
    assert used >= 10


def test_coils_with_a_pyramid_are_exact_and_within_limits():
    """Against independent references: SLSQP for the weighted minimum effort when feasible,
    an LP for the largest feasible scale when not."""
    mtq = MagnetorquerArraySpec(5.0)
    wheels = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.01, max_torque_Nm=0.01,
                                     max_momentum_Nms=1.0)
    alloc = MagneticAllocator(mtq, wheels)
    lim = np.r_[np.full(3, 5.0), np.full(4, 0.01)]
    w = 1.0 / lim**2  # the documented default weights
    n_feas = n_inf = 0
    for _ in range(30):
        B, T = RNG.normal(size=3) * 3e-5, RNG.uniform(-0.03, 0.03, 3)
        r = alloc.allocate(T, B)
        d, m_B, tau = alloc.split(r)
        assert np.all(np.abs(d) <= 5.0 + 1e-12) and np.all(np.abs(tau) <= 0.01 + 1e-12)
        # columns: body torque per unit command (coil i: e_i x B; wheel j: -a_j)
        M = np.column_stack([np.cross(e, B) for e in np.eye(3)] + list(-wheels.axes_B.T))
        achieved = np.cross(m_B, B) - wheels.axes_B @ tau  # m x B plus the wheels' reaction
        np.testing.assert_allclose(r.achieved, achieved, atol=1e-15)
        lp = linprog(np.r_[np.zeros(7), -1.0], A_eq=np.hstack([M, -T[:, None]]),
                     b_eq=np.zeros(3), bounds=[(-v, v) for v in lim] + [(0, 1)],
                     method="highs")
        assert r.feasible == (-lp.fun >= 1 - 1e-9)
        if r.feasible:
            n_feas += 1
            np.testing.assert_allclose(achieved, T, atol=1e-9)
            nlp = minimize(lambda u: 0.5 * np.sum(w * u**2), np.zeros(7),
                           jac=lambda u: w * u, method="SLSQP", bounds=[(-v, v) for v in lim],
                           constraints=[{"type": "eq", "fun": lambda u: (M @ u - T) * 1e3,
                                         "jac": lambda u: M * 1e3}],
                           options={"ftol": 1e-16, "maxiter": 500})
            assert 0.5 * np.sum(w * r.u**2) <= nlp.fun * (1 + 1e-6) + 1e-12
        else:
            n_inf += 1
            assert r.angle_rad < 1e-6
            assert r.scale == pytest.approx(-lp.fun, abs=1e-6)
    assert n_feas >= 5 and n_inf >= 5

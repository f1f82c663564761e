"""Thruster allocation: non-negative limited thrusts reproducing the torque, never worse in
propellant than the notes' generalized inverse, checked against an independent LP."""
import numpy as np
import pytest
from scipy.optimize import linprog

from attopt.actuators.thrusters import G0
from attopt.mpc.allocation import Saturation, ThrusterAllocator, ThrusterEffort
from attopt.actuators.thrusters import ThrusterArraySpec
from attopt.errors import DimensionError, SpecError


def couples12(L=0.5, fmax=1.0):
    return ThrusterArraySpec.couples12(L, fmax, isp_s=70.0)


def test_non_negative_thrusts_reproduce_torque_with_min_propellant():
    spec = couples12(fmax=1.0)
    alloc = ThrusterAllocator(spec)
    R = spec.torque_matrix
    c = 1.0 / (spec.isp_s * G0)
    rng = np.random.default_rng(4)
    for T in rng.uniform(-0.6, 0.6, (40, 3)):
        r = alloc.allocate(T)
        assert np.all(r.u >= 0) and np.all(r.u <= 1.0 + 1e-12)
        lp = linprog(c, A_eq=R, b_eq=T, bounds=[(0, 1.0)] * 12, method="highs")
        assert r.feasible == (lp.status == 0)
        if r.feasible:
            np.testing.assert_allclose(R @ r.u, T, atol=1e-9)
            assert alloc.propellant_rate(r) == pytest.approx(lp.fun, rel=1e-6)
            F_gi = spec.generalized_inverse(T)
            assert alloc.propellant_rate(r) <= spec.propellant_rate(F_gi) + 1e-15
        else:
            assert r.angle_rad < 1e-6 and r.scale < 1


def test_generalized_inverse_wastes_propellant_on_unbalanced_commands():
    spec = couples12()
    T = np.array([0.3, -0.2, 0.1])
    F_qp = ThrusterAllocator(spec).allocate(T).u
    F_gi = spec.generalized_inverse(T)
    # by hand: each axis needs |T_j| / (2 * 0.5) N on one couple: 0.3 + 0.2 + 0.1 = 0.6 N each
    # side -> 1.2 N in total; the common shift of the generalized inverse adds to every couple
    assert F_qp.sum() == pytest.approx(1.2, rel=1e-6)
    assert F_gi.sum() > F_qp.sum() + 0.1


def test_torque_and_force_together():
    spec = couples12()
    alloc = ThrusterAllocator(spec, include_force=True, effort=ThrusterEffort.QUADRATIC)
    r = alloc.allocate([0.1, 0.0, -0.05], force_B=[0.3, 0.0, 0.0])
    assert r.feasible and np.all(r.u >= 0)
    np.testing.assert_allclose(spec.torque_matrix @ r.u, [0.1, 0.0, -0.05], atol=1e-9)
    np.testing.assert_allclose(spec.force_matrix @ r.u, [0.3, 0.0, 0.0], atol=1e-9)


def test_least_error_mode_and_limits():
    spec = couples12(fmax=0.2)
    alloc = ThrusterAllocator(spec, saturation=Saturation.LEAST_ERROR)
    r = alloc.allocate([1.0, 0.0, 0.05])
    assert not r.feasible and np.all(r.u >= 0) and np.all(r.u <= 0.2 + 1e-12)
    # in couples12 each thruster only torques its own axis; the x+ couple at its limit gives
    # 2 * 0.2 N * 0.5 m = 0.2 N m, the rest of x is out of reach; z is met exactly
    np.testing.assert_allclose(r.achieved, [0.2, 0.0, 0.05], atol=1e-6)


def test_bad_commands_and_settings_refused():
    alloc = ThrusterAllocator(couples12())
    with pytest.raises(DimensionError) as e:
        alloc.allocate([0.1, 0.0, 0.0], force_B=[1.0, 0, 0])  # built without the force rows
    assert e.value.field == "force_B"
    with pytest.raises(DimensionError):
        alloc.allocate("0.1")
    both = ThrusterAllocator(couples12(), include_force=True)
    with pytest.raises(DimensionError):
        both.allocate([0.1, 0.0, 0.0, 0.0], force_B=[1.0, 0.0])  # 4 + 2 is not 3 + 3
    with pytest.raises(SpecError) as e:
        ThrusterAllocator(couples12(), effort="propellant")
    assert e.value.field == "effort"
    # zero force when none is asked: pure couples, F_B = D F = 0
    r = both.allocate([0.1, -0.05, 0.02])
    assert r.feasible
    np.testing.assert_allclose(couples12().force_matrix @ r.u, 0, atol=1e-9)

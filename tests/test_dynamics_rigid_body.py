"""Rigid-body physics: invariants, twins, integrator order, external torques, orbits."""
import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from attopt.actuators.body_torque import BodyTorqueSpec, body_torque_part
from attopt.dynamics.integrators import rk4_step_function, simulate_zoh
from attopt.dynamics.plant import assemble_plant
from attopt.dynamics.rigid_body import RigidBodySpec, euler_function, euler_rhs, kinetic_energy
from attopt.dynamics.torques import (constant_disturbance, gravity_gradient,
                                     gravity_gradient_numeric)
from attopt.environment.magnetic_field import TiltedDipole
from attopt.environment.orbit import MU_EARTH, KeplerOrbit
from attopt.errors import DimensionError, SpecError

J_ASYM = np.array([[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]])


def _torque_free_plant(J):
    return assemble_plant(RigidBodySpec(J), [body_torque_part(BodyTorqueSpec((1, 1, 1)))])


@st.composite
def inertias(draw):
    """Random physical inertias: positive principal moments obeying the triangle inequality,
    in a random orientation."""
    a = draw(st.floats(1.0, 10.0))
    b = draw(st.floats(1.0, 10.0))
    c = draw(st.floats(abs(a - b) + 0.1, a + b - 0.1))
    R = Rotation.random(random_state=draw(st.integers(0, 10**6))).as_matrix()
    return R @ np.diag([a, b, c]) @ R.T


@settings(max_examples=8, deadline=None)
@given(inertias(), st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3))
def test_torque_free_conserves_momentum_in_N_energy_and_norm(J, w0):
    plant = _torque_free_plant(J)
    x0 = np.concatenate([Rotation.random(random_state=3).as_quat(), w0])
    t = np.linspace(0, 60, 61)
    X, _, _ = simulate_zoh(plant.ode, x0, t, np.zeros((60, 3)), samples_per_interval=1)
    H = np.array([np.ravel(plant.momentum(x)[1]) for x in X])
    E = kinetic_energy(J, X[:, 4:7])
    scale = max(np.linalg.norm(H[0]), 1e-9)
    assert np.max(np.abs(H - H[0])) / scale < 1e-9
    assert np.max(np.abs(E - E[0])) <= 1e-9 * max(E[0], 1e-12)
    # the ODE conserves |q| exactly; CVODES (rtol 1e-12) keeps it to its own accuracy
    assert np.max(np.abs(np.linalg.norm(X[:, 0:4], axis=1) - 1)) < 1e-9


def test_rest_without_torque_stays_at_rest():
    plant = _torque_free_plant(J_ASYM)
    x0 = np.array([0.1, -0.2, 0.3, 0.0])
    x0 = np.concatenate([x0 / np.linalg.norm(x0), np.zeros(3)])
    np.testing.assert_array_equal(np.ravel(plant.ode(x0, np.zeros(3), 0.0))[4:], 0.0)
    np.testing.assert_array_equal(np.ravel(plant.ode(x0, np.zeros(3), 0.0))[:4], 0.0)


def test_casadi_euler_equals_numpy_twin():
    rng = np.random.default_rng(0)
    f = euler_function(RigidBodySpec(J_ASYM))
    assert f.name_in() == ["omega_B", "h_B", "hdot_B", "torque_B"]
    for _ in range(20):
        w, h, hd, tq = rng.normal(size=(4, 3))
        np.testing.assert_allclose(np.ravel(f(w, h, hd, tq)),
                                   euler_rhs(J_ASYM, w, h, tq, hd), rtol=1e-13, atol=1e-15)


def test_plant_ode_equals_numpy_rigid_body_with_torque():
    rng = np.random.default_rng(1)
    plant = _torque_free_plant(J_ASYM)
    from attopt.dynamics.quaternion import quat_kinematics
    for _ in range(10):
        q = Rotation.random(random_state=rng.integers(1e6)).as_quat()
        w, u = rng.normal(size=3), rng.uniform(-1, 1, 3)
        xd = np.ravel(plant.ode(np.concatenate([q, w]), u, 0.0))
        np.testing.assert_allclose(xd[:4], quat_kinematics(q, w), atol=1e-15)
        np.testing.assert_allclose(xd[4:], euler_rhs(J_ASYM, w, torque_B=u), rtol=1e-12)


def test_rk4_converges_with_fourth_order():
    plant = _torque_free_plant(J_ASYM)
    x0 = np.array([0, 0, 0, 1.0, 0.3, -0.2, 0.25])
    u = np.array([0.2, -0.1, 0.05])
    T = 10.0
    ref, _, _ = simulate_zoh(plant.ode, x0, [0, T], u[None, :], samples_per_interval=1)
    errs = []
    for n in (20, 40, 80):
        F = rk4_step_function(plant.ode, substeps=n)
        errs.append(np.linalg.norm(np.ravel(F(x0, u, 0.0, T)) - ref[-1]))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.7), orders


def test_gravity_gradient_twins_and_physics():
    body = RigidBodySpec(J_ASYM)
    orbit = KeplerOrbit(a_m=7.0e6, e=0.05, i_rad=0.9, raan_rad=0.3, argp_rad=1.0, M0_rad=0.2)
    gg = gravity_gradient(body, orbit)
    rng = np.random.default_rng(3)
    for t in (0.0, 1234.5, 4000.0):
        q = Rotation.random(random_state=rng.integers(1e6)).as_quat()
        r, _ = orbit.state(t)
        np.testing.assert_allclose(np.ravel(gg.fn(q, np.zeros(3), t)),
                                   gravity_gradient_numeric(J_ASYM, q, r), rtol=1e-10,
                                   atol=1e-18)
    # a principal axis along nadir gives no torque; 45 deg pitch gives 3 mu/(2 r^3) (Iz - Ix)
    Jd = np.diag([10.0, 12.0, 8.0])
    circ = KeplerOrbit.circular(500e3)
    r, _ = circ.state(0.0)
    rr = np.linalg.norm(r)
    T0 = gravity_gradient_numeric(Jd, [0, 0, 0, 1.0], r)
    np.testing.assert_allclose(T0, 0, atol=1e-20)
    q45 = Rotation.from_rotvec([0, np.pi / 4, 0]).as_quat()
    T45 = gravity_gradient_numeric(Jd, q45, r)
    assert abs(T45[1]) == pytest.approx(1.5 * MU_EARTH / rr**3 * abs(8.0 - 10.0), rel=1e-12)


def test_constant_disturbance_frames():
    d = constant_disturbance([1e-4, 0, 0], "N")
    q = Rotation.from_rotvec([0, 0, np.pi / 2]).as_quat()
    np.testing.assert_allclose(np.ravel(d.fn(q, np.zeros(3), 0.0)), [0, -1e-4, 0], atol=1e-18)
    np.testing.assert_allclose(np.ravel(constant_disturbance([0, 2e-5, 0]).fn(q, [0, 0, 0], 0)),
                               [0, 2e-5, 0])
    with pytest.raises(DimensionError):
        constant_disturbance([1, 2])
    with pytest.raises(SpecError, match="frame"):
        constant_disturbance([1, 2, 3], "O")


def test_orbit_invariants_and_twin():
    orbit = KeplerOrbit(a_m=8.0e6, e=0.2, i_rad=1.0, raan_rad=0.5, argp_rad=2.0, M0_rad=0.1)
    t = np.linspace(0, orbit.period_s, 50)
    r, v = orbit.state(t)
    energy = 0.5 * np.sum(v**2, 1) - MU_EARTH / np.linalg.norm(r, axis=1)
    np.testing.assert_allclose(energy, -MU_EARTH / (2 * orbit.a_m), rtol=1e-12)
    h = np.cross(r, v)
    np.testing.assert_allclose(h, np.broadcast_to(h[0], h.shape), rtol=1e-10, atol=1e-3)
    np.testing.assert_allclose(r[-1], r[0], atol=1e-3)  # one period later
    fn = orbit.state_function()
    rs, vs = fn(t[7])
    np.testing.assert_allclose(np.ravel(rs), r[7], rtol=1e-12)
    np.testing.assert_allclose(np.ravel(vs), v[7], rtol=1e-12)
    with pytest.raises(SpecError, match="eccentricity"):
        KeplerOrbit(a_m=8e6, e=1.2)
    with pytest.raises(SpecError, match="inside the Earth"):
        KeplerOrbit(a_m=2e6)


def test_tilted_dipole_field_strength_and_twin():
    f = TiltedDipole()
    g = 1e-9 * np.linalg.norm([f.g10_nT, f.g11_nT, f.h11_nT])
    m_hat = -np.array([f.g11_nT, f.h11_nT, f.g10_nT]) / np.linalg.norm(
        [f.g11_nT, f.h11_nT, f.g10_nT])
    R = 6371200.0
    # at the dipole pole the field is 2 g (radial), at the dipole equator g
    np.testing.assert_allclose(np.linalg.norm(f.field_N(R * m_hat, 0.0)), 2 * g, rtol=1e-12)
    e = np.cross(m_hat, [1.0, 0, 0])
    e /= np.linalg.norm(e)
    np.testing.assert_allclose(np.linalg.norm(f.field_N(R * e, 0.0)), g, rtol=1e-12)
    # the inverse-cube law
    np.testing.assert_allclose(np.linalg.norm(f.field_N(2 * R * e, 0.0)), g / 8, rtol=1e-12)
    fn = f.field_function()
    r = np.array([6.9e6, 1.0e5, -2.0e6])
    np.testing.assert_allclose(np.ravel(fn(r, 777.0)), f.field_N(r, 777.0), rtol=1e-13)


@pytest.mark.parametrize("J, match", [
    ([[1, 0, 0], [0, 1, 0], [0, 0, -1]], "positive definite"),
    ([[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], "symmetric"),
    (np.diag([1, 1, 3]), "triangle inequality"),
    (np.ones((2, 2)), "3x3"),
    ([[np.nan, 0, 0], [0, 1, 0], [0, 0, 1]], "non-finite"),
])
def test_rigid_body_spec_refuses_bad_inertia(J, match):
    with pytest.raises(SpecError, match=match):
        RigidBodySpec(J)


def test_rigid_body_spec_is_immutable():
    spec = RigidBodySpec(np.diag([1.0, 2.0, 2.5]))
    with pytest.raises(ValueError):
        spec.inertia_kg_m2[0, 0] = 5.0
    with pytest.raises(AttributeError):
        spec.inertia_kg_m2 = np.eye(3)
    assert isinstance(euler_function(spec), ca.Function)


def test_rk4_fold_equals_inlined_rk4():
    from attopt.dynamics.integrators import rk4_fold_function
    plant = _torque_free_plant(J_ASYM)
    x0 = np.array([0.1, 0.2, -0.1, 0.97, 0.3, -0.2, 0.25])
    u = np.array([0.2, -0.1, 0.05])
    a = rk4_step_function(plant.ode, substeps=17)(x0, u, 1.5, 7.0)
    b = rk4_fold_function(plant.ode, 17)(x0, u, 1.5, 7.0)
    np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-14, atol=1e-15)

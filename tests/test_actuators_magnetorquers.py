"""Magnetorquers: torque physics, the notes' cross-product / two-axis / hybrid laws, B-dot
detumbling by simulation, and the two momentum-dumping laws."""
import numpy as np
import pytest

from attopt.actuators.magnetorquers import (MagnetorquerArraySpec, bdot_bang_bang, bdot_law,
                                            cross_product_law, dumping_proportional_law,
                                            dumping_sign_law, field_body, hybrid_law,
                                            magnetorquer_part, two_axis_law)
from attopt.actuators.wheels import WheelArraySpec
from attopt.dynamics.quaternion import quat_kinematics, quat_normalize, quat_rotate_to_body
from attopt.environment.magnetic_field import TiltedDipole
from attopt.environment.orbit import KeplerOrbit
from attopt.errors import InfeasibleError, SpecError

ORBIT = KeplerOrbit.circular(550e3, np.deg2rad(97.6), np.deg2rad(30))
RNG = np.random.default_rng(7)


def _rand_q():
    return quat_normalize(RNG.normal(size=4))


def test_part_matches_numeric_twin_along_the_orbit():
    spec = MagnetorquerArraySpec([1.0, 1.5, 2.0])
    part = magnetorquer_part(spec, ORBIT)
    assert part.inputs[0].upper == (1.0, 1.5, 2.0)
    for _ in range(10):
        q, t, d = _rand_q(), RNG.uniform(0, 6000), RNG.uniform(-1, 1, 3)
        sym = np.array(part.dynamics(q, np.zeros(3), [], d, t)[0]).ravel()
        num = spec.dynamics(q, None, None, d, t, ORBIT)[0]
        np.testing.assert_allclose(sym, num, rtol=1e-10, atol=1e-16)
        B = field_body(q, t, ORBIT)
        assert 1.5e-5 < np.linalg.norm(B) < 6e-5  # LEO field strength
        assert abs(num @ B) < 1e-12 * np.linalg.norm(num) * np.linalg.norm(B)  # T normal to B


def test_torque_is_m_cross_B_with_the_field_in_body_axes():
    """Independent of the code's own helpers: the torque on a dipole turns it toward the field
    (m along x, B along y: torque +z, which rotates x toward y), and the body field is
    R^T B_N with R = scipy's Rotation.from_quat(q_BN) (CONVENTIONS.md)."""
    from scipy.spatial.transform import Rotation

    spec = MagnetorquerArraySpec(2.0)
    np.testing.assert_allclose(spec.torque_B([1.0, 0, 0], [0, 3e-5, 0]), [0, 0, 3e-5])
    # a skewed coil set: m_B = C d
    skewed = MagnetorquerArraySpec(2.0, axes_B=[[1, 0, 0], [0, 1, 1], [0, 0, 1]])
    np.testing.assert_allclose(skewed.dipole_B([0, 0, 1.0]), [0, 1 / np.sqrt(2), 1 / np.sqrt(2)])
    part = magnetorquer_part(spec, ORBIT)
    field = TiltedDipole()
    for _ in range(5):
        q, t, d = _rand_q(), RNG.uniform(0, 6000), RNG.uniform(-1, 1, 3)
        B_N = field.field_N(ORBIT.state(t)[0], t)
        B_B = Rotation.from_quat(q).as_matrix().T @ B_N
        tq = np.array(part.dynamics(q, np.zeros(3), [], d, t)[0]).ravel()
        np.testing.assert_allclose(tq, np.cross(d, B_B), rtol=1e-9, atol=1e-18)
        np.testing.assert_allclose(field_body(q, t, ORBIT), B_B, rtol=1e-12, atol=1e-20)


def test_field_model_without_symbolic_form_refused_for_the_part():
    from attopt.environment.magnetic_field import IGRFField

    with pytest.raises(SpecError, match="field_function") as e:
        magnetorquer_part(MagnetorquerArraySpec(1.0), ORBIT, IGRFField())
    assert e.value.field == "field"


def test_bad_law_inputs_refused():
    with pytest.raises(SpecError) as e:
        bdot_law([1e-6, 0, 0], np.nan)
    assert e.value.field == "gain"
    with pytest.raises(SpecError) as e:
        bdot_law([1e-6, 0, 0], -1.0)  # a negative gain would spin the body up
    assert e.value.field == "gain"


def test_bad_specs():
    with pytest.raises(SpecError) as e:
        MagnetorquerArraySpec([1.0, -1.0, 1.0])
    assert e.value.field == "max_dipole_Am2"
    with pytest.raises(SpecError) as e:
        MagnetorquerArraySpec(1.0, axes_B=[[1, 0], [0, 1], [0, 0]])
    assert e.value.field == "axes_B"
    with pytest.raises(SpecError) as e:
        MagnetorquerArraySpec([1.0, np.nan, 1.0])
    assert e.value.field == "max_dipole_Am2"
    with pytest.raises(SpecError) as e:
        MagnetorquerArraySpec(1.0, axes_B=[[1, 0, 0], [0, 1, 0], [0, 0, 0]])  # zero-length coil axis
    assert e.value.field == "axes_B"
    two = MagnetorquerArraySpec(1.0, axes_B=[[1, 0], [0, 1], [0, 0]], require_three_axis=False)
    assert two.n == 2


def test_cross_product_law_gives_the_part_normal_to_B():
    for _ in range(20):
        B, M = RNG.normal(size=3) * 3e-5, RNG.normal(size=3) * 1e-4
        m = cross_product_law(M, B)
        achieved = np.cross(m, B)
        Mperp = M - (M @ B) / (B @ B) * B
        np.testing.assert_allclose(achieved, Mperp, rtol=1e-10, atol=1e-18)
        # the notes' "effective control" (B x M) x B / B^2
        np.testing.assert_allclose(achieved, np.cross(np.cross(B, M), B) / (B @ B), rtol=1e-10)
    with pytest.raises(InfeasibleError):
        cross_product_law([1e-4, 0, 0], [0, 0, 0])


def test_two_axis_law_notes_formulas():
    B, M = np.array([2e-5, -1e-5, 3e-5]), np.array([1e-5, 4e-5, -2e-5])
    m, res = two_axis_law(M, B, unused_axis=0)
    assert m[0] == 0 and m[2] == pytest.approx(M[1] / B[0]) and m[1] == pytest.approx(-M[2] / B[0])
    T = np.cross(m, B)
    np.testing.assert_allclose(T[1:], M[1:], rtol=1e-12)
    # notes: M_xr = -M_z B_z / B_x - M_y B_y / B_x
    assert res == pytest.approx(-M[2] * B[2] / B[0] - M[1] * B[1] / B[0], rel=1e-12)
    assert T[0] == pytest.approx(res, rel=1e-12)
    with pytest.raises(InfeasibleError, match="singular"):
        two_axis_law(M, [0.0, 1e-5, 3e-5])
    # any unused axis: that coil is off, the other two torque components are exact and the
    # residual is what m x B gives about the unused axis
    for i in range(3):
        m, res = two_axis_law(M, B, unused_axis=i)
        T = np.cross(m, B)
        used = [j for j in range(3) if j != i]
        assert m[i] == 0
        np.testing.assert_allclose(T[used], M[used], rtol=1e-12)
        assert T[i] == pytest.approx(res, rel=1e-12)


def test_hybrid_law_is_exact_and_is_the_notes_matrix():
    for _ in range(20):
        B, M = RNG.normal(size=3) * 3e-5, RNG.normal(size=3) * 1e-4
        m, tau_w = hybrid_law(M, B)
        # magnetic torque plus the wheel's body torque (-tau_w about z) reproduces M exactly
        np.testing.assert_allclose(np.cross(m, B) + np.array([0, 0, -tau_w]), M, rtol=1e-9,
                                   atol=1e-18)
        Bx, By, Bz = B
        notes = np.array([[0, -1, 0], [1, 0, 0], [Bx, By, Bz]]) / Bz @ M
        np.testing.assert_allclose([m[0], m[1], -tau_w], notes, rtol=1e-12)
    with pytest.raises(InfeasibleError):
        hybrid_law([1e-4, 0, 0], [1e-5, 1e-5, 0.0])


def _detumble(law, w0, tf=1000.0, dt=2.0):
    """Fixed-step RK4 (zero-order hold of the dipole over each 2 s step) of a tumbling body."""
    J = np.diag([0.2, 0.25, 0.3])
    spec = MagnetorquerArraySpec(1.0)
    field = TiltedDipole()

    def B_N(t):
        return field.field_N(ORBIT.state(t)[0], t)

    def rhs(t, x, m):
        q, w = x[:4], x[4:]
        T = np.cross(m, quat_rotate_to_body(quat_normalize(q), B_N(t)))
        return np.r_[quat_kinematics(q, w), np.linalg.solve(J, T - np.cross(w, J @ w))]

    x = np.r_[0, 0, 0, 1.0, w0]
    E = [0.5 * w0 @ J @ w0]
    for t in np.arange(0.0, tf, dt):
        q, w = quat_normalize(x[:4]), x[4:]
        B_B = quat_rotate_to_body(q, B_N(t))
        Bdot_B = -np.cross(w, B_B) + quat_rotate_to_body(q, B_N(t + 0.5) - B_N(t - 0.5))
        m = law(Bdot_B, spec)
        k1 = rhs(t, x, m)
        k2 = rhs(t + dt / 2, x + dt / 2 * k1, m)
        k3 = rhs(t + dt / 2, x + dt / 2 * k2, m)
        k4 = rhs(t + dt, x + dt * k3, m)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        E.append(0.5 * x[4:] @ J @ x[4:])
    return x, np.array(E)


@pytest.mark.parametrize("which", ["proportional", "bang-bang"])
def test_bdot_detumbles(which):
    if which == "proportional":
        def law(Bd, spec):
            return bdot_law(Bd, 5e5, spec)
    else:
        def law(Bd, spec):
            return bdot_bang_bang(Bd, spec)
    w0 = np.array([0.04, -0.03, 0.05])
    x, E = _detumble(law, w0)
    assert np.linalg.norm(x[4:]) < 0.5 * np.linalg.norm(w0)
    assert E[-1] < 0.25 * E[0]
    if which == "proportional":  # -k |B|^2 w_perp: energy never increases (up to orbit motion)
        assert np.all(np.diff(E) < 1e-4 * E[0])


def test_dumping_laws_sign_disturbs_proportional_does_not():
    wheels = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.02, max_torque_Nm=0.1,
                                     max_momentum_Nms=2.0)
    A = wheels.axes_B
    mtq = MagnetorquerArraySpec(20.0)
    grew_sign, disturbed_sign = 0, 0
    for _ in range(200):
        h_w, B = RNG.normal(size=4) * 0.3, RNG.normal(size=3) * 3e-5
        h_B = A @ h_w
        m, tau, net = dumping_proportional_law(h_w, A, B, 1e-3, mtq)
        np.testing.assert_allclose(net, 0, atol=1e-15)  # body undisturbed
        assert h_B @ (A @ tau) <= 1e-18  # d|h_B|^2/dt = 2 h_B . A tau_w <= 0
        assert np.all(np.abs(m) <= 20.0 + 1e-12)
        m2, tau2, net2 = dumping_sign_law(h_w, A, B, 3e-4, mtq)
        np.testing.assert_allclose(tau2, -3e-4 * np.sign(h_w))
        grew_sign += h_B @ (A @ tau2) > 0
        disturbed_sign += np.linalg.norm(net2) > 1e-9
    assert disturbed_sign > 150  # the demand along B is always lost
    assert grew_sign > 0  # and the braking can even raise |h_B| for non-orthogonal wheels


def test_proportional_dumping_along_an_orbit():
    """Wheel momentum removed through the magnetic torque over one orbit, body undisturbed."""
    wheels = WheelArraySpec.orthogonal3(spin_inertia_kg_m2=0.02, max_torque_Nm=0.1,
                                        max_momentum_Nms=2.0)
    mtq = MagnetorquerArraySpec(10.0)
    q = np.array([0, 0, 0, 1.0])
    h = np.array([0.3, -0.2, 0.25])
    n0 = np.linalg.norm(h)
    dt = 10.0
    for t in np.arange(0, ORBIT.period_s, dt):
        B = field_body(q, t, ORBIT)
        _, tau, net = dumping_proportional_law(h, wheels.axes_B, B, 2e-3, mtq)
        assert np.linalg.norm(net) < 1e-15
        h = h + tau * dt
    assert np.linalg.norm(h) < 0.3 * n0

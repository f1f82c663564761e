"""SGCMGs: the notes' pyramid matrices, singular configurations, envelope computed two ways,
steering laws near singularity, and momentum conservation of the assembled plant."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from attopt.actuators.cmg import (PYRAMID_SKEW_RAD, CMGArraySpec, cmg_part, steer_null_motion,
                                  steer_pinv, steer_sr)
from attopt.dynamics.plant import assemble_plant
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.errors import SpecError

H = 2.0
RNG = np.random.default_rng(5)


def pyramid(beta=PYRAMID_SKEW_RAD, **kw):
    return CMGArraySpec.pyramid4(beta, rotor_momentum_Nms=H, max_gimbal_rate_rad_s=1.0, **kw)


def test_pyramid_matches_the_notes_matrices():
    """h_CMG exactly as printed; B as printed except entry (3, 4), which the notes give as
    +sin(delta_4) although their own h_CMG(3, 4) = cos(delta_4) differentiates to -sin(delta_4)
    (checked here by finite differences of the notes' h)."""
    for beta in (np.deg2rad(54.74), np.deg2rad(40.0)):
        spec = pyramid(beta)
        sb, cb = np.sin(beta), np.cos(beta)
        for _ in range(5):
            d1, d2, d3, d4 = d = RNG.uniform(-np.pi, np.pi, 4)
            s, c = np.sin, np.cos
            h_notes = H * np.array([
                [sb * s(d1), sb * s(d2), sb * s(d3), sb * s(d4)],
                [-c(d1), cb * s(d2), c(d3), -cb * s(d4)],
                [-cb * s(d1), -c(d2), cb * s(d3), c(d4)]])
            B_notes = H * np.array([
                [sb * c(d1), sb * c(d2), sb * c(d3), sb * c(d4)],
                [s(d1), cb * c(d2), -s(d3), -cb * c(d4)],
                [-cb * c(d1), s(d2), cb * c(d3), -s(d4)]])
            np.testing.assert_allclose(spec.momentum_columns(d), h_notes, atol=1e-14)
            np.testing.assert_allclose(spec.jacobian(d), B_notes, atol=1e-14)
            eps = 1e-6
            fd = np.column_stack([(spec.momentum_columns(d + eps * e)[:, i]
                                   - spec.momentum_columns(d - eps * e)[:, i]) / (2 * eps)
                                  for i, e in enumerate(np.eye(4))])
            np.testing.assert_allclose(fd, B_notes, atol=1e-8)
        np.testing.assert_allclose(spec.momentum(np.zeros(4)), 0, atol=1e-15)  # zero nominal h


def test_singularity_measure_at_zero_by_hand():
    # B(0) B(0)^T = H^2 diag(4 sin^2 b, 2 cos^2 b, 2 cos^2 b)
    for beta in (PYRAMID_SKEW_RAD, np.deg2rad(30)):
        m = pyramid(beta).singularity_measure(np.zeros(4))
        assert m == pytest.approx(16 * np.sin(beta) ** 2 * np.cos(beta) ** 4, rel=1e-12)


def test_known_singular_configurations_detected():
    spec = pyramid()
    sb = np.sin(PYRAMID_SKEW_RAD)
    # saturation singularity: all gimbals at 90 deg, h = 4 H sin(beta) along x, no x torque
    d_sat = np.deg2rad([90, 90, 90, 90])
    assert spec.singularity_measure(d_sat) < 1e-20
    np.testing.assert_allclose(spec.momentum(d_sat), [4 * H * sb, 0, 0], atol=1e-12)
    np.testing.assert_allclose(np.abs(spec.singular_direction(d_sat)), [1, 0, 0], atol=1e-9)
    # internal singularity: every b_i normal to y (h = 2 H sin(beta) x, inside the envelope)
    d_int = np.deg2rad([0, 90, 0, 90])
    assert spec.singularity_measure(d_int) < 1e-20
    np.testing.assert_allclose(np.abs(spec.singular_direction(d_int)), [0, 1, 0], atol=1e-9)
    assert np.linalg.norm(spec.momentum(d_int)) < spec.momentum_envelope([1, 0, 0])
    # and generic configurations are not singular
    assert spec.singularity_measure(RNG.uniform(-3, 3, 4)) > 1e-6


def test_momentum_envelope_two_ways():
    spec = pyramid(np.deg2rad(50))
    sb = np.sin(np.deg2rad(50))
    assert spec.momentum_envelope([1, 0, 0]) == pytest.approx(4 * H * sb)
    grid = np.linspace(-np.pi, np.pi, 20001)
    # brute force: every CMG at every gimbal angle of a fine grid (all four at once)
    cols = np.array([spec.momentum_columns(np.full(4, g)) for g in grid])  # (G, 3, 4)
    for u in RNG.normal(size=(8, 3)):
        u /= np.linalg.norm(u)
        best = np.einsum("gki,k->gi", cols, u).max(axis=0).sum()  # each CMG independently
        assert spec.momentum_envelope(u) == pytest.approx(best, rel=1e-7)


def test_envelope_points_are_saturation_singularities():
    spec = pyramid(np.deg2rad(50))
    sb = np.sin(np.deg2rad(50))
    d_x = spec.saturation_gimbal_angles([1.0, 0, 0])
    np.testing.assert_allclose(d_x, np.deg2rad([90, 90, 90, 90]), atol=1e-12)
    np.testing.assert_allclose(spec.momentum(d_x), [4 * H * sb, 0, 0], atol=1e-12)
    for u in RNG.normal(size=(10, 3)):
        u /= np.linalg.norm(u)
        d = spec.saturation_gimbal_angles(u)
        h = spec.momentum(d)
        assert u @ h == pytest.approx(spec.momentum_envelope(u), rel=1e-12)
        # singular, with no torque along the normal: every b_i is normal to u
        np.testing.assert_allclose(u @ spec.jacobian(d), 0, atol=1e-12)
        assert spec.singularity_measure(d) < 1e-12  # rank 2 (measure ~1 elsewhere)
        # and no other gimbal setting has more momentum along u (random search)
        others = RNG.uniform(-np.pi, np.pi, (500, 4))
        assert max(u @ spec.momentum(o) for o in others) <= u @ h + 1e-12


def test_steering_near_singularity():
    spec = pyramid()
    hdot = np.array([0.3, 0.1, -0.2])
    # near the saturation singularity, asking for x torque
    d = np.deg2rad([90, 90, 90, 90]) + 1e-4
    lam = 0.01 * np.exp(-10 * spec.singularity_measure(d))
    dd_pinv = steer_pinv(spec, d, hdot)
    dd_sr = steer_sr(spec, d, hdot)
    assert np.linalg.norm(dd_pinv) > 100
    assert np.linalg.norm(dd_sr) <= np.linalg.norm(hdot) / (2 * np.sqrt(lam) * H) + 1e-12
    # far from singularity SR ~ pinv and both reproduce the momentum rate
    d0 = np.deg2rad([10, -20, 30, 5])
    np.testing.assert_allclose(spec.jacobian(d0) @ steer_pinv(spec, d0, hdot), hdot, atol=1e-12)
    np.testing.assert_allclose(steer_sr(spec, d0, hdot), steer_pinv(spec, d0, hdot), rtol=1e-3)


def test_null_motion_keeps_torque_and_leaves_singularity():
    spec = pyramid()
    hdot = np.array([0.0, 0.05, 0.02])
    d = np.deg2rad([0, 90, 0, 90]) + np.deg2rad([2, -1, 1, 2])
    m0 = spec.singularity_measure(d)
    dd = steer_null_motion(spec, d, hdot, gain=2.0)
    np.testing.assert_allclose(spec.jacobian(d) @ dd, hdot, atol=1e-10)  # same torque
    # integrate the gimbals (RK4) with zero commanded torque: pure null motion leaves the
    # internal singularity (m0 ~ 0.0045) for a measure above the delta = 0 value 1.185
    def f(x):
        return steer_null_motion(spec, x, np.zeros(3), gain=2.0)

    x, h = d.copy(), 0.01
    for _ in range(200):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert m0 < 0.01 and spec.singularity_measure(x) > 1.0
    # and the array momentum does not change (B delta_dot = 0 along the way)
    np.testing.assert_allclose(spec.momentum(x), spec.momentum(d), atol=1e-6)


def test_part_matches_twin_and_singularity_constraint():
    spec = pyramid()
    part = cmg_part(spec, min_singularity=0.2)
    (c,) = part.constraints
    assert c.name == "singularity" and c.lower == (0.2,) and not c.needs_inputs
    for _ in range(10):
        d, dd = RNG.uniform(-3, 3, 4), RNG.uniform(-1, 1, 4)
        sym = [np.array(v).ravel() for v in part.dynamics([0, 0, 0, 1.0], [0, 0, 0], d, dd, 0)]
        for a, b in zip(sym, spec.dynamics(None, None, d, dd)):
            np.testing.assert_allclose(a, b, atol=1e-13)
        assert float(c.fn([0, 0, 0, 1.0], [0, 0, 0], d, dd, 0)) == pytest.approx(
            spec.singularity_measure(d), rel=1e-10, abs=1e-14)


def random_array(n, rng):
    """n CMGs with random orthonormal (g_i, s_i) pairs and unequal rotor momenta."""
    G, S = [], []
    for _ in range(n):
        g = rng.normal(size=3)
        g /= np.linalg.norm(g)
        s = np.cross(g, rng.normal(size=3))
        G.append(g)
        S.append(s / np.linalg.norm(s))
    return CMGArraySpec(gimbal_axes_B=np.array(G).T, spin_axes_B=np.array(S).T,
                        rotor_momentum_Nms=rng.uniform(0.5, 3.0, n), max_gimbal_rate_rad_s=1.0,
                        require_three_axis=False)


@pytest.mark.parametrize("which", ["pyramid", "pyramid40", "n3", "n5", "n6"])
def test_symbolic_singularity_equals_numpy_det(which):
    """The part's Cauchy-Binet expression against numpy det(B^ B^T) of the twin's Jacobian
    (built independently here from the axes), at random, zero and singular gimbal angles; and its
    gradient and Hessian against those of CasADi's det of the symbolic 3 x 3 product."""
    import casadi as ca

    rng = np.random.default_rng(11)
    spec = {"pyramid": pyramid(), "pyramid40": pyramid(np.deg2rad(40.0)),
            "n3": random_array(3, rng), "n5": random_array(5, rng),
            "n6": random_array(6, rng)}[which]
    (c,) = cmg_part(spec, min_singularity=0.1).constraints
    href = np.mean(spec.rotor_momentum_Nms)

    def numpy_measure(d):
        B = spec.rotor_momentum_Nms * (-spec.spin_axes_B * np.sin(d)
                                       + spec.transverse_axes_B * np.cos(d)) / href
        return np.linalg.det(B @ B.T)

    z = [0, 0, 0, 1.0], [0, 0, 0], np.zeros(spec.n), 0
    angles = list(rng.uniform(-np.pi, np.pi, (200, spec.n))) + [np.zeros(spec.n)]
    if which.startswith("pyramid"):
        angles += [np.deg2rad([90, 90, 90, 90]), np.deg2rad([0, 90, 0, 90])]  # singular
    for d in angles:
        ref = numpy_measure(d)
        got = float(c.fn(z[0], z[1], d, z[2], z[3]))
        assert got == pytest.approx(ref, rel=1e-12, abs=1e-13)
    # derivatives: the old formulation (det of the symbolic product) as the reference
    q, w = ca.SX.sym("q", 4), ca.SX.sym("w", 3)
    d, dd, t = ca.SX.sym("d", spec.n), ca.SX.sym("dd", spec.n), ca.SX.sym("t")
    Bs = ca.horzcat(*[spec.rotor_momentum_Nms[i] / href
                      * (-ca.DM(spec.spin_axes_B[:, i]) * ca.sin(d[i])
                         + ca.DM(spec.transverse_axes_B[:, i]) * ca.cos(d[i]))
                      for i in range(spec.n)])
    old = ca.det(Bs @ Bs.T)
    new = c.fn(q, w, d, dd, t)
    derivs = ca.Function("derivs", [d], [ca.gradient(old, d), ca.hessian(old, d)[0],
                                         ca.gradient(new, d), ca.hessian(new, d)[0]])
    for x in rng.uniform(-np.pi, np.pi, (20, spec.n)):
        g0, h0, g1, h1 = (np.array(v) for v in derivs(x))
        np.testing.assert_allclose(g1, g0, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(h1, h0, rtol=1e-11, atol=1e-12)


def test_part_matches_twin_for_a_general_array():
    """Unequal rotors and skew axes (no shared constants to factor): torque, momentum and the
    momentum's Jacobian (= the twin's B) of the symbolic part equal the numeric twin."""
    import casadi as ca

    rng = np.random.default_rng(3)
    spec = random_array(5, rng)
    part = cmg_part(spec)
    q, w, t = ca.SX.sym("q", 4), ca.SX.sym("w", 3), ca.SX.sym("t")
    d, dd = ca.SX.sym("d", 5), ca.SX.sym("dd", 5)
    hB = part.dynamics(q, w, d, dd, t)[1]
    jac = ca.Function("dh_ddelta", [d], [ca.jacobian(hB, d)])
    for _ in range(20):
        dl, dd = rng.uniform(-3, 3, 5), rng.uniform(-1, 1, 5)
        sym = [np.array(v).ravel() for v in part.dynamics([0, 0, 0, 1.0], [0, 0, 0], dl, dd, 0)]
        for a, b in zip(sym, spec.dynamics(None, None, dl, dd)):
            np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(np.array(jac(dl)), spec.jacobian(dl), rtol=1e-13, atol=1e-13)


def test_total_momentum_conserved_with_gimbals_moving():
    J = RigidBodySpec(np.array([[30.0, 1.0, 0.5], [1.0, 40.0, -0.8], [0.5, -0.8, 25.0]]))
    spec = pyramid()
    plant = assemble_plant(J, [cmg_part(spec)])
    x0 = np.r_[0, 0, 0, 1.0, 0.01, -0.02, 0.015, 0.1, -0.3, 0.2, 0.4]
    u = np.array([0.2, -0.1, 0.15, -0.05])

    def rhs(t, x):
        return np.array(plant.ode(x, u * np.cos(0.3 * t), t)).ravel()

    sol = solve_ivp(rhs, (0, 20), x0, method="DOP853", rtol=1e-11, atol=1e-13,
                    t_eval=np.linspace(0, 20, 11))
    H_N = np.array([np.array(plant.momentum(x)[1]).ravel() for x in sol.y.T])
    assert np.abs(H_N - H_N[0]).max() < 1e-9 * np.linalg.norm(H_N[0]) + 1e-12
    assert np.abs(sol.y[7:, -1] - x0[7:]).max() > 0.1  # gimbals moved


def test_bad_call_inputs_refused_naming_the_field():
    spec = pyramid()
    for d in ([0.0, 0.0, 0.0], [np.nan, 1.0, 0.0]):
        with pytest.raises(SpecError) as e:
            spec.momentum_envelope(d)
        assert e.value.field == "directions_B"
    for bad in ("54.7", np.nan, 0.0, np.pi / 2):
        with pytest.raises(SpecError) as e:
            pyramid(bad)
        assert e.value.field == "beta_rad"
    for bad in ("0.1", -0.1, np.inf):
        with pytest.raises(SpecError) as e:
            cmg_part(spec, min_singularity=bad)
        assert e.value.field == "min_singularity"


@pytest.mark.parametrize("kw, field", [
    (dict(gimbal_axes_B=np.eye(3), spin_axes_B=np.eye(3)), "spin_axes_B"),  # not normal
    (dict(gimbal_axes_B=np.zeros((3, 3)), spin_axes_B=np.eye(3)), "gimbal_axes_B"),
    (dict(gimbal_axes_B=[[0, 0], [0, 0], [1, 1]], spin_axes_B=[[1, 0], [0, 1], [0, 0]]),
     "gimbal_axes_B"),  # two CMGs
    (dict(max_gimbal_rate_rad_s=-1.0), "max_gimbal_rate_rad_s"),
    (dict(rotor_momentum_Nms=np.nan), "rotor_momentum_Nms"),
    (dict(gimbal_angles_rad=np.deg2rad([90, 90, 90, 90])), "gimbal_angles_rad"),
])
def test_bad_specs(kw, field):
    base = pyramid()
    args = dict(gimbal_axes_B=base.gimbal_axes_B, spin_axes_B=base.spin_axes_B,
                rotor_momentum_Nms=H, max_gimbal_rate_rad_s=1.0)
    args.update(kw)
    with pytest.raises(SpecError) as e:
        CMGArraySpec(**args)
    assert e.value.field == field

"""Wahba solvers: textbook cases, agreement, statistics, 180 deg, and the validity policy."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from attopt.dynamics.quaternion import (quat_angle, quat_error, quat_from_axis_angle,
                                        quat_to_dcm)
from attopt.errors import DimensionError, SpecError
from attopt.estimation.wahba import (METHODS, WahbaFlag, attitude_profile_matrix,
                                     davenport_matrix, quest, solve_wahba, triad,
                                     wahba_covariance, wahba_loss)

STAT = ("svd", "q_method", "quest", "quest_gibbs")


def err(q_ref, q):
    return quat_angle(quat_error(q_ref, q))


def random_problems(rng, n_prob, n_vec, noise=0.0, seed=1):
    q = Rotation.random(n_prob, random_state=seed).as_quat()
    r = rng.normal(size=(n_prob, n_vec, 3))
    r /= np.linalg.norm(r, axis=-1, keepdims=True)
    b = np.einsum("kij,knj->kni", quat_to_dcm(q), r)
    if noise:
        b = b + noise * rng.normal(size=b.shape)
        b /= np.linalg.norm(b, axis=-1, keepdims=True)
    return q, b, r


# ------------------------------------------------------------------ worked textbook cases

@pytest.mark.parametrize("method", METHODS)
def test_textbook_90deg_about_z(method):
    # B is N turned +90 deg about z: x_B = y_N, y_B = -x_N. Hence x_N = -y_B and y_N = x_B,
    # z_N = z_B, so the body components of the three inertial axes are (by hand):
    r = np.eye(3)
    b = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    q_expected = np.array([0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    sol = solve_wahba(b, r, method=method)
    assert sol.valid
    np.testing.assert_allclose(sol.q_BN, q_expected, atol=1e-12)
    # and the convention check v_B = A_BN v_N
    np.testing.assert_allclose(quat_to_dcm(sol.q_BN) @ r.T, b.T, atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_textbook_120deg_about_111(method):
    # +120 deg about (1,1,1)/sqrt3 maps x->y->z->x: x_B = y_N, y_B = z_N, z_B = x_N, so
    # v_B = [v_y, v_z, v_x]; q = [sin60/sqrt3 (1,1,1), cos60] = [1/2, 1/2, 1/2, 1/2].
    r = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 2, 2]]) / np.array([1, 1, 1, 3])[:, None]
    b = r[:, [1, 2, 0]]
    sol = solve_wahba(b, r, [1, 2, 3, 4], method=method)
    np.testing.assert_allclose(sol.q_BN, [0.5, 0.5, 0.5, 0.5], atol=1e-12)
    assert abs(sol.loss) < 1e-12


def test_davenport_matrix_gain_equals_trace():
    # q^T K q = tr(A B^T) for any unit q: the defining property of K (notes, q-method)
    rng = np.random.default_rng(3)
    B = rng.normal(size=(50, 3, 3))
    q = Rotation.random(50, random_state=4).as_quat()
    lhs = np.einsum("ki,kij,kj->k", q, davenport_matrix(B), q)
    rhs = np.einsum("kij,kij->k", quat_to_dcm(q), B)
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)


# ------------------------------------------------------------------ agreement

@pytest.mark.parametrize("method", METHODS)
def test_noise_free_random_exact(method):
    rng = np.random.default_rng(7)
    q, b, r = random_problems(rng, 2000, 4)
    sol = solve_wahba(b, r, rng.uniform(0.5, 2, size=(2000, 4)), method=method)
    assert sol.valid.all()
    assert err(q, sol.q_BN).max() < 1e-9


def test_statistical_solvers_agree_noisy_and_ragged():
    rng = np.random.default_rng(11)
    n_prob = 5000
    q, b, r = random_problems(rng, n_prob, 10, noise=1e-3)
    count = rng.integers(2, 11, n_prob)
    w = np.where(np.arange(10)[None] < count[:, None], 1e6, 0.0)
    # padding slots hold garbage: they must not be read
    b[w == 0] = np.nan
    sols = {m: solve_wahba(b, r, w, method=m) for m in STAT}
    ref = sols["svd"].q_BN
    for m in ("q_method", "quest"):
        assert err(ref, sols[m].q_BN).max() < 1e-8, m
    # Gibbs approximation: taking lambda_max = sum a errs by the (normalised) loss, O(sigma^2),
    # divided by the eigenvalue gap, which shrinks as the vectors close up
    good = sols["svd"].observability > 0.2
    e_g = err(ref, sols["quest_gibbs"].q_BN)
    assert e_g[good].max() < 1e-4      # a tenth of the noise
    assert e_g.max() < 1e-2
    # all solve the same minimisation: identical loss
    np.testing.assert_allclose(sols["quest"].loss, sols["svd"].loss, rtol=1e-6, atol=1e-8)
    # and the optimum beats the truth's loss
    assert np.all(sols["svd"].loss <= wahba_loss(q, b, r, w) + 1e-9)


def test_two_vectors_equal_weights_optimum_aligns_bisectors():
    # For two observations of equal weight the Wahba optimum maps the bisector of the
    # reference pair onto the bisector of the measured pair (theory), which is exactly the
    # notes' symmetric TRIAD on p* = (p+q)/2, q* = (p-q)/2.
    rng = np.random.default_rng(5)
    q, b, r = random_problems(rng, 3000, 2, noise=3e-3)
    s = solve_wahba(b, r, method="triad_symmetric", on_invalid="flag")
    for m in STAT[:3]:
        o = solve_wahba(b, r, method=m, on_invalid="flag")
        ok = s.valid & o.valid & (o.observability > 0.1)
        assert err(s.q_BN[ok], o.q_BN[ok]).max() < 1e-9, m


def test_triad_keeps_anchor_exactly():
    rng = np.random.default_rng(2)
    q, b, r = random_problems(rng, 500, 2, noise=1e-2)
    sol = triad(b, r)
    Ar1 = np.einsum("kij,kj->ki", quat_to_dcm(sol.q_BN), r[:, 0])
    np.testing.assert_allclose(Ar1, b[:, 0], atol=1e-12)


def test_error_statistics_match_covariance():
    # NEES of the optimal solution against Shuster's covariance: chi-square with 3 dof
    rng = np.random.default_rng(9)
    n_prob, sigma = 20000, 1e-3
    q, b, r = random_problems(rng, n_prob, 3)
    # measurement noise perpendicular to each vector, 1-sigma per axis (QUEST model)
    noise = sigma * rng.normal(size=b.shape)
    noise -= np.sum(noise * b, -1, keepdims=True) * b
    bm = b + noise
    bm /= np.linalg.norm(bm, axis=-1, keepdims=True)
    w = np.full((n_prob, 3), 1 / sigma**2)
    sol = quest(bm, r, w)
    dq = quat_error(sol.q_BN, q)      # true = est (x) dq: error in body frame
    e = 2 * dq[:, :3] * np.sign(dq[:, 3:])
    P = wahba_covariance(bm, w)
    nees = np.einsum("ki,kij,kj->k", e, np.linalg.inv(P), e)
    assert 2.9 < nees.mean() < 3.1
    rms = np.sqrt(np.mean(e**2))
    assert 0.5 * sigma < rms < 1.5 * sigma


@pytest.mark.parametrize("method", STAT + ("triad", "triad_symmetric", "algebraic"))
@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, -1, 0.5]])
def test_180_degree_rotations(method, axis):
    # q4 = 0: QUEST needs its sequential rotations; all must still be exact
    q = quat_from_axis_angle(np.asarray(axis, float), np.pi)
    r = np.array([[1.0, 0, 0], [0, 1, 0], [0.6, 0, 0.8]])
    b = r @ quat_to_dcm(q).T
    sol = solve_wahba(b, r, method=method)
    assert err(q, sol.q_BN) < 1e-9


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 8))
def test_property_all_methods_recover_rotation(seed, n):
    rng = np.random.default_rng(seed)
    q, b, r = random_problems(rng, 1, n, seed=seed)
    w = rng.uniform(0.1, 10, size=(1, n))
    for m in METHODS:
        sol = solve_wahba(b, r, w, method=m, on_invalid="flag")
        if sol.valid[0]:
            tol = 1e-6 if m in ("algebraic", "triad", "triad_symmetric") else 1e-7
            # tolerances scale with the conditioning of random geometry
            assert err(q, sol.q_BN)[0] < tol / max(sol.observability[0], 1e-3), m
        else:
            assert np.isnan(sol.q_BN).all()


# ------------------------------------------------------------------ degenerate inputs

@pytest.mark.parametrize("method", METHODS)
def test_parallel_vectors_raise(method):
    r = np.array([[1.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0]])
    with pytest.raises(SpecError, match="parallel"):
        solve_wahba(r, r, method=method)


def test_parallel_vectors_flag_in_batch():
    rng = np.random.default_rng(1)
    q, b, r = random_problems(rng, 4, 3)
    r[2] = [0, 0, 1.0]
    b[2] = [0, 0, 1.0]
    sol = solve_wahba(b, r, on_invalid="flag")
    assert sol.valid.tolist() == [True, True, False, True]
    assert sol.flags[2] & WahbaFlag.UNOBSERVABLE
    assert np.isnan(sol.q_BN[2]).all() and np.isfinite(sol.q_BN[[0, 1, 3]]).all()
    assert "parallel" in sol.reasons(2)
    assert err(q[[0, 1, 3]], sol.q_BN[[0, 1, 3]]).max() < 1e-9


def test_nearly_parallel_below_threshold_flagged():
    r = np.array([[1.0, 0, 0], [np.cos(1e-4), np.sin(1e-4), 0]])
    with pytest.raises(SpecError, match="parallel"):
        solve_wahba(r, r)
    sol = solve_wahba(r, r, min_angle_rad=1e-5)  # caller accepts the geometry explicitly
    assert sol.valid


@pytest.mark.parametrize("method", METHODS)
def test_single_vector_raises(method):
    with pytest.raises(SpecError, match="fewer than two"):
        solve_wahba([[1.0, 0, 0]], [[0, 1.0, 0]], method=method)


def test_zero_weight_leaves_one_vector():
    r = np.eye(3)[:2]
    with pytest.raises(SpecError, match="fewer than two"):
        solve_wahba(r, r, [1.0, 0.0])
    with pytest.raises(SpecError, match="fewer than two"):
        solve_wahba(r, r, [0.0, 0.0])


def test_negative_weight_raises():
    r = np.eye(3)
    with pytest.raises(SpecError, match="negative"):
        solve_wahba(r, r, [1.0, -1.0, 1.0])


def test_nan_in_used_vector_and_weight():
    r = np.eye(3)
    b = r.copy()
    b[1, 2] = np.nan
    with pytest.raises(SpecError, match="NaN"):
        solve_wahba(b, r)
    with pytest.raises(SpecError, match="NaN"):
        solve_wahba(r, r, [1.0, np.nan, 1.0])
    sol = solve_wahba(b, r, [1.0, 0.0, 1.0])  # absent vector: not read
    np.testing.assert_allclose(sol.q_BN, [0, 0, 0, 1], atol=1e-12)


def test_non_unit_vectors():
    r = np.eye(3)
    with pytest.raises(SpecError, match="unit norm"):
        solve_wahba(2 * r, r)
    sol = solve_wahba(2 * r, r, normalize=True)
    np.testing.assert_allclose(sol.q_BN, [0, 0, 0, 1], atol=1e-12)
    with pytest.raises(SpecError, match="zero vector"):
        solve_wahba(np.zeros((3, 3)), r, normalize=True)


def test_wrong_shapes():
    with pytest.raises(DimensionError, match="b_B"):
        solve_wahba(np.ones((3, 2)), np.ones((3, 2)))
    with pytest.raises(DimensionError, match="r_N"):
        solve_wahba(np.eye(3), np.eye(3)[:2])
    with pytest.raises(DimensionError, match="weights"):
        solve_wahba(np.eye(3), np.eye(3), [1.0, 1.0])


def test_unknown_method_suggests():
    with pytest.raises(SpecError, match="did you mean 'quest'"):
        solve_wahba(np.eye(3), np.eye(3), method="qest")


def test_algebraic_needs_three_directions():
    r = np.eye(3)[:2]
    with pytest.raises(SpecError, match="span 3D"):
        solve_wahba(r, r, method="algebraic")


def test_profile_matrix_shapes():
    B = attitude_profile_matrix(np.ones((5, 2, 3)), np.ones((5, 2, 3)), np.ones((5, 2)))
    assert B.shape == (5, 3, 3)
    P = wahba_covariance(np.array([[1.0, 0, 0], [1.0, 0, 0]]), [1.0, 1.0])
    assert np.isinf(P).all()  # unobservable: no misleading finite covariance


def test_covariance_closed_form_and_bad_inputs():
    # two orthogonal unit vectors of weight a: F = a (2 I - x x^T - y y^T) = a diag(1, 1, 2)
    P = wahba_covariance(np.array([[1.0, 0, 0], [0, 1.0, 0]]), [4.0, 4.0])
    np.testing.assert_allclose(P, np.diag([0.25, 0.25, 0.125]), atol=1e-15)
    # an absent vector is not read, even if NaN
    np.testing.assert_allclose(wahba_covariance(np.array([[1.0, 0, 0], [0, 1.0, 0],
                                                          [np.nan, 0, 0]]), [4.0, 4.0, 0.0]), P)
    for b, w, field in ((np.array([[np.nan, 0, 0], [0, 1.0, 0]]), [1.0, 1.0], "b_B"),
                        (np.eye(3), [1.0, -1.0, 1.0], "weights"),
                        (np.eye(3), [1.0, np.inf, 1.0], "weights")):
        with pytest.raises(SpecError) as e:
            wahba_covariance(b, w)
        assert e.value.field == field
    bb = np.stack([np.eye(3), np.eye(3)])
    bb[1, 0, 0] = np.nan
    P2 = wahba_covariance(bb, np.ones((2, 3)), on_invalid="flag")
    np.testing.assert_allclose(P2[0], 0.5 * np.eye(3))
    assert np.isnan(P2[1]).all()
    with pytest.raises(DimensionError):
        wahba_covariance(np.eye(3), [1.0, 1.0])


def test_noisy_near_180_degrees_all_statistical_agree():
    # regression: near q4 = 0 the Gibbs form must still pick a well-conditioned frame
    rng = np.random.default_rng(21)
    n = 3000
    axis = rng.normal(size=(n, 3))
    q = quat_from_axis_angle(axis / np.linalg.norm(axis, axis=-1, keepdims=True),
                             np.pi - rng.uniform(0, 1e-3, n))
    r = rng.normal(size=(n, 5, 3))
    r /= np.linalg.norm(r, axis=-1, keepdims=True)
    b = np.einsum("kij,knj->kni", quat_to_dcm(q), r) + 1e-3 * rng.normal(size=(n, 5, 3))
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    ref = solve_wahba(b, r, method="svd").q_BN
    assert err(ref, solve_wahba(b, r, method="quest").q_BN).max() < 1e-9
    assert err(ref, solve_wahba(b, r, method="q_method").q_BN).max() < 1e-9
    assert err(ref, solve_wahba(b, r, method="quest_gibbs").q_BN).max() < 1e-4


@pytest.mark.parametrize("w", [1e308, 4.0, 1e-300])
def test_covariance_closed_form_for_any_finite_weight(w):
    """Three orthogonal vectors of weight w: F = sum a (I - b b^T) = 2 w I, so P = I / (2 w),
    also where the sum of the weights overflows (1e308) or 1/w is huge (1e-300)."""
    P = wahba_covariance(np.eye(3), [w, w, w])
    np.testing.assert_allclose(P, np.eye(3) * (0.5 / w), rtol=1e-14, atol=0)


def test_covariance_beyond_the_float_range_is_refused_or_flagged():
    from attopt.errors import NonFiniteError
    with pytest.raises(NonFiniteError):
        wahba_covariance(np.eye(3), [1e-310] * 3)
    P = wahba_covariance(np.stack([np.eye(3)] * 2), [[1e-310] * 3, [1.0] * 3], on_invalid="flag")
    assert np.all(np.isnan(P[0])) and np.allclose(P[1], np.eye(3) / 2)

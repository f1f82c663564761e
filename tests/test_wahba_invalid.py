"""on_invalid='flag' flags and never raises, for every method and every per-problem defect
(issue 11 item 6); defects that do not make a problem ill-posed (huge or tiny weights, huge raw
vectors with normalize=True) give the right attitude."""
import numpy as np
import pytest

from attopt.dynamics.quaternion import quat_angle, quat_error, quat_from_axis_angle, quat_to_dcm
from attopt.errors import SpecError
from attopt.estimation.wahba import METHODS, WahbaFlag, solve_wahba

F = WahbaFlag
Q_TRUE = quat_from_axis_angle(np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5]), 2.0)
R0 = np.array([[1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [0.48, -0.6, 0.64]])   # spans 3D, unit rows
B0 = R0 @ quat_to_dcm(Q_TRUE).T


def _defect(kind):
    """(b, r, w, normalize, expected flag bits or None for 'valid and exact')."""
    b, r, w = B0.copy(), R0.copy(), np.ones(3)
    norm = False
    if kind == "zero_b":
        b[1] = 0.0
        want = F.ZERO_VECTOR
    elif kind == "zero_b_normalize":
        b[1] = 0.0
        norm, want = True, F.ZERO_VECTOR
    elif kind == "zero_r":
        r[0] = 0.0
        want = F.ZERO_VECTOR
    elif kind == "no_vectors":
        w[:] = 0.0
        want = F.TOO_FEW
    elif kind == "one_vector":
        w[1:] = 0.0
        want = F.TOO_FEW
    elif kind == "nan_vector":
        b[2, 1] = np.nan
        want = F.NONFINITE
    elif kind == "inf_vector":
        r[0, 0] = np.inf
        want = F.NONFINITE
    elif kind == "nan_weight":
        w[0] = np.nan
        want = F.NONFINITE
    elif kind == "inf_weight":
        w[2] = np.inf
        want = F.NONFINITE
    elif kind == "negative_weight":
        w[1] = -1.0
        want = F.BAD_WEIGHT
    elif kind == "not_unit":
        b[0] *= 1.01
        want = F.NOT_UNIT
    elif kind == "parallel":
        b[:] = B0[0]
        r[:] = R0[0]
        want = F.UNOBSERVABLE
    elif kind == "overflowing_weights":     # sum overflows: was 'valid' and 0.5 rad off
        w[:] = 1e308
        want = None
    elif kind == "subnormal_weights":
        w[:] = [5e-324, 1e-323, 5e-324]
        want = None
    elif kind == "huge_raw_vectors":
        b *= 1e200
        r[1] *= 1e-200
        norm, want = True, None
    else:
        raise AssertionError(kind)
    return b, r, w, norm, want


DEFECTS = ("zero_b", "zero_b_normalize", "zero_r", "no_vectors", "one_vector", "nan_vector",
           "inf_vector", "nan_weight", "inf_weight", "negative_weight", "not_unit", "parallel",
           "overflowing_weights", "subnormal_weights", "huge_raw_vectors")


@pytest.mark.parametrize("kind", DEFECTS)
@pytest.mark.parametrize("method", METHODS)
def test_each_method_flags_each_defect_without_raising(method, kind):
    b, r, w, norm, want = _defect(kind)
    # one good problem, the defective one, another good one: a batch must survive
    good_b, good_r = (B0 * (1e200 if norm and kind == "huge_raw_vectors" else 1.0), R0)
    bb = np.stack([good_b, b, good_b])
    rr = np.stack([good_r, r, good_r])
    ww = np.stack([np.ones(3), w, np.ones(3)])
    sol = solve_wahba(bb, rr, ww, method=method, on_invalid="flag", normalize=norm)
    tol = 2e-6 if method == "quest_gibbs" else 1e-9
    for k in (0, 2):
        assert sol.valid[k], sol.reasons(k)
        assert quat_angle(quat_error(Q_TRUE, sol.q_BN[k])) < tol
    if want is None:
        assert sol.valid[1], sol.reasons(1)
        assert quat_angle(quat_error(Q_TRUE, sol.q_BN[1])) < tol
        assert np.isfinite(sol.loss[1]) or kind == "overflowing_weights"
    else:
        assert not sol.valid[1] and np.all(np.isnan(sol.q_BN[1])) and np.isnan(sol.loss[1])
        assert WahbaFlag(int(sol.flags[1])) & want, sol.reasons(1)
        with pytest.raises(SpecError, match="Wahba problem 1"):
            solve_wahba(bb, rr, ww, method=method, normalize=norm)


@pytest.mark.parametrize("method", METHODS)
def test_batch_without_any_vector_is_flagged(method):
    sol = solve_wahba(np.zeros((4, 0, 3)), np.zeros((4, 0, 3)), np.zeros((4, 0)),
                      method=method, on_invalid="flag")
    assert not sol.valid.any() and np.all(sol.flags & int(F.TOO_FEW))
    assert np.isnan(sol.q_BN).all()


def test_algebraic_flags_coplanar_references():
    sol = solve_wahba(np.stack([B0[:2], B0[:2]]), np.stack([R0[:2], R0[:2]]),
                      method="algebraic", on_invalid="flag")
    assert not sol.valid.any() and np.all(sol.flags & int(F.COPLANAR))


def test_random_hostile_batches_never_raise_and_valid_means_finite_and_agreeing():
    """Random mixtures of the defects above in one batch: no method raises; every problem
    marked valid has a finite unit quaternion, and the statistical methods agree on them."""
    rng = np.random.default_rng(31)
    nb, n = 400, 4
    r = rng.normal(size=(nb, n, 3))
    r /= np.linalg.norm(r, axis=-1, keepdims=True)
    q = np.array([quat_from_axis_angle(v / np.linalg.norm(v), rng.uniform(0, np.pi))
                  for v in rng.normal(size=(nb, 3))])
    b = np.einsum("kij,knj->kni", quat_to_dcm(q), r)
    w = 10.0 ** (rng.uniform(-2, 2, (nb, n)) + rng.uniform(-300, 300, (nb, 1)))
    pick = rng.integers(0, 8, (nb, n))
    b[pick == 1] = 0.0
    b[pick == 2] = np.nan
    w[pick == 3] = 0.0
    w[pick == 4] = -1.0
    w[pick == 5] = np.inf
    r[pick == 6] *= 1.5
    sols = {m: solve_wahba(b, r, w, method=m, on_invalid="flag") for m in METHODS}
    for m, s in sols.items():
        v = s.valid
        assert np.all(np.isfinite(s.q_BN[v])) and np.all(np.isnan(s.q_BN[~v])), m
        np.testing.assert_allclose(np.linalg.norm(s.q_BN[v], axis=1), 1.0, atol=1e-12)
        assert 0 < v.sum() < nb, m
    ok = sols["svd"].valid & sols["quest"].valid & sols["q_method"].valid
    for m in ("quest", "q_method"):
        d = quat_angle(quat_error(sols["svd"].q_BN[ok], sols[m].q_BN[ok]))
        assert d.max() < 1e-7, m

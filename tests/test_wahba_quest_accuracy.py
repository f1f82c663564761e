"""QUEST against the extended-precision optimum (issue 11 item 5).

The reference is independent of attopt's solvers: Davenport's K is built with mpmath at 40
digits from the same double inputs and its dominant eigenvector taken with mpmath's symmetric
eigensolver. Cases: two vectors 3-6 deg or 174-177 deg apart (valid, well above the degeneracy
threshold), weight ratios from 1e-6 to 1e6, noise 0 to 3e-2, attitudes anywhere including near
180 deg; then nearly parallel three-vector sets (the gap-guarded Newton path)."""
import mpmath as mp
import numpy as np
import pytest

from attopt.dynamics.quaternion import quat_angle, quat_error, quat_from_axis_angle, quat_to_dcm
from attopt.estimation.wahba import solve_wahba


def mp_optimum(b, r, a):
    """Dominant eigenvector of Davenport's K in 40-digit arithmetic (scalar last, q4 >= 0)."""
    with mp.workdps(40):
        B = mp.zeros(3, 3)
        for k in range(len(a)):
            for i in range(3):
                for j in range(3):
                    B[i, j] += mp.mpf(float(a[k])) * mp.mpf(float(b[k][i])) * mp.mpf(float(r[k][j]))
        sig = B[0, 0] + B[1, 1] + B[2, 2]
        z = [B[1, 2] - B[2, 1], B[2, 0] - B[0, 2], B[0, 1] - B[1, 0]]
        K = mp.zeros(4, 4)
        for i in range(3):
            for j in range(3):
                K[i, j] = B[i, j] + B[j, i] - (sig if i == j else 0)
            K[i, 3] = K[3, i] = z[i]
        K[3, 3] = sig
        E, Q = mp.eigsy(K)
        i = max(range(4), key=lambda t: E[t])
        q = np.array([float(Q[t, i]) for t in range(4)])
    return q if q[3] >= 0 else -q


def two_vector_case(rng, lo_deg, hi_deg):
    r1 = rng.normal(size=3)
    r1 /= np.linalg.norm(r1)
    p = np.cross(r1, rng.normal(size=3))
    p /= np.linalg.norm(p)
    t = np.radians(rng.uniform(lo_deg, hi_deg))
    r = np.array([r1, np.cos(t) * r1 + np.sin(t) * p])
    axis = rng.normal(size=3)
    angle = np.pi - rng.uniform(0, 1e-3) if rng.uniform() < 0.3 else rng.uniform(0, np.pi)
    A = quat_to_dcm(quat_from_axis_angle(axis / np.linalg.norm(axis), angle))
    b = r @ A.T + rng.choice([0.0, 1e-6, 1e-3, 1e-2, 3e-2]) * rng.normal(size=(2, 3))
    b /= np.linalg.norm(b, axis=1)[:, None]
    a = np.array([1.0, 10.0 ** rng.uniform(-6, 6)]) * 10.0 ** rng.uniform(-3, 9)
    return b, r, a


@pytest.mark.parametrize("band", [(3, 6), (174, 177)])
def test_quest_two_vectors_meets_1e7_rad_against_mpmath(band):
    rng = np.random.default_rng(band[0])
    cases = [two_vector_case(rng, *band) for _ in range(120)]
    b = np.array([c[0] for c in cases])
    r = np.array([c[1] for c in cases])
    a = np.array([c[2] for c in cases])
    sol = solve_wahba(b, r, a, method="quest", on_invalid="flag")
    assert sol.valid.all()           # all well above the 1e-3 rad degeneracy threshold
    ref = np.array([mp_optimum(*c) for c in cases])
    err = quat_angle(quat_error(ref, sol.q_BN))
    assert err.max() < 1e-7, err.max()
    # the loss at the solution is the optimal one (the mpmath attitude's)
    from attopt.estimation.wahba import wahba_loss
    np.testing.assert_allclose(sol.loss, wahba_loss(ref, b, r, a), rtol=1e-6,
                               atol=1e-12 * a.sum(1).max())


def test_quest_nearly_parallel_three_vectors_against_mpmath():
    """Three vectors within a few degrees, unequal weights: a near-double largest eigenvalue,
    where Newton's root is not accurate enough and QUEST switches to the eigen decomposition."""
    rng = np.random.default_rng(17)
    cases = []
    for _ in range(80):
        c = rng.normal(size=3)
        c /= np.linalg.norm(c)
        r = c + np.radians(rng.uniform(1, 4)) * rng.normal(size=(3, 3))
        r /= np.linalg.norm(r, axis=1)[:, None]
        axis = rng.normal(size=3)
        A = quat_to_dcm(quat_from_axis_angle(axis / np.linalg.norm(axis), rng.uniform(0, np.pi)))
        b = r @ A.T + 1e-3 * rng.normal(size=(3, 3))
        b /= np.linalg.norm(b, axis=1)[:, None]
        cases.append((b, r, 10.0 ** rng.uniform(-4, 4, 3)))
    b = np.array([c[0] for c in cases])
    r = np.array([c[1] for c in cases])
    a = np.array([c[2] for c in cases])
    sol = solve_wahba(b, r, a, method="quest", on_invalid="flag")
    assert sol.valid.all()
    ref = np.array([mp_optimum(*c) for c in cases])
    assert quat_angle(quat_error(ref, sol.q_BN)).max() < 1e-7

"""The C MEKF (``attopt/codegen/csrc/mekf.c``) equals the Python MEKF call by call."""

import numpy as np
import pytest

from attopt.mpc.nmpc.compiled import have_compiler

from attopt.dynamics.quaternion import quat_mul
from attopt.errors import NonFiniteError, SpecError
from attopt.estimation.mekf import MEKF, MEKFConfig
from attopt.estimation.synthetic import (constant_rate_run, small_rotation_quat,
                                         star_tracker_quaternions)

pytestmark = pytest.mark.skipif(not have_compiler(),
                                reason="no C compiler (apt-get install gcc)")

RATE = np.deg2rad(0.1) * np.array([0.6, 0.0, 0.8])
DT = 0.1


def _b5(seconds, seed=5):
    """The B5 stream (docs/benchmarks.md), shortened to ``seconds``."""
    rng = np.random.default_rng(seed)
    run = constant_rate_run(seconds, DT, RATE, 1e-5, 1e-8, rng,
                            bias0_B=np.array([2e-5, -1e-5, 3e-5]))
    q_st = star_tracker_quaternions(run.q_BN[10::10], 1e-5, rng)
    cfg = MEKFConfig(1e-5, 1e-8, sigma0_att_rad=1e-2, sigma0_bias_rad_s=1e-4)
    q0 = quat_mul(run.q_BN[0], small_rotation_quat(np.deg2rad([0.3, -0.2, 0.1])))
    return run, q_st, cfg, q0


def _same(a, b, tol_q, tol_b, tol_P):
    assert np.max(np.abs(a.q_BN - b.q_BN)) <= tol_q
    assert np.max(np.abs(a.bias_B - b.bias_B)) <= tol_b
    assert np.max(np.abs(a.P - b.P)) <= tol_P * np.max(np.abs(a.P))


@pytest.mark.parametrize("float32", [False, True])
def test_b5_stream_equals_python(float32):
    from attopt.codegen.mekf import CMEKF
    run, q_st, cfg, q0 = _b5(300.0)
    a, b = MEKF(cfg, q0), CMEKF(cfg, q0, float32=float32)
    # double: equal to 1e-9 (seen: 2e-16); float: 1e-6 in q (0.2 arcsec), 1e-3 relative in P
    tol = (1e-9, 1e-12, 1e-9) if not float32 else (1e-6, 1e-7, 1e-3)
    for k in range(len(run.omega_meas_B)):
        a.propagate(run.omega_meas_B[k], DT)
        b.propagate(run.omega_meas_B[k], DT)
        if (k + 1) % 10 == 0:
            ra = a.update_quaternion(q_st[(k + 1) // 10 - 1], 1e-5)
            rb = b.update_quaternion(q_st[(k + 1) // 10 - 1], 1e-5)
            assert ra.status == rb.status
            if not float32:
                assert abs(ra.nis - rb.nis) <= 1e-9 * max(1.0, ra.nis)
        _same(a, b, *tol)


def test_random_inputs_all_paths_equal_python():
    """Vector and quaternion updates from large errors (underweighting), gated outliers,
    resets after repeated rejections, missing data and NaN gyro samples."""
    from attopt.codegen.mekf import CMEKF
    rng = np.random.default_rng(21)
    cfg = MEKFConfig(1e-4, 1e-6, sigma0_att_rad=0.5, reset_after_rejections=3)
    seen = set()
    for trial in range(20):
        q0 = rng.normal(size=4)
        q0 /= np.linalg.norm(q0)
        a, b = MEKF(cfg, q0), CMEKF(cfg, q0)
        for k in range(60):
            w = rng.normal(scale=0.05, size=3)
            if rng.uniform() < 0.05:
                w = np.array([np.nan, 0.0, 0.0])
            dt = float(rng.uniform(0.01, 0.5))
            a.propagate(w, dt)
            b.propagate(w, dt)
            kind = rng.integers(0, 4)
            if kind == 0:
                bb, rr = rng.normal(size=3), rng.normal(size=3)
                if rng.uniform() < 0.1:
                    bb[0] = np.nan
                s = float(rng.choice([1e-3, 1e-2, 0.1]))
                ra, rb = a.update_vector(bb, rr, s), b.update_vector(bb, rr, s)
            elif kind == 1:
                qm = rng.normal(size=4)
                qm /= np.linalg.norm(qm)
                s = rng.uniform(1e-4, 1e-2, 3)
                ra, rb = a.update_quaternion(qm, s), b.update_quaternion(qm, s)
            else:
                continue
            assert ra.status == rb.status
            seen.add(ra.status)
            _same(a, b, 1e-9, 1e-9, 1e-9)
        assert a.gyro_missing == b.gyro_missing
        assert {k: v for k, v in a.stats.items()} == b.stats
    assert {"accepted", "rejected", "missing", "reset"} <= seen


def test_errors_like_python():
    from attopt.codegen.mekf import CMEKF
    cfg = MEKFConfig(1e-5, 1e-8)
    b = CMEKF(cfg, [0, 0, 0, 1])
    with pytest.raises(SpecError):
        b.propagate([0, 0, 0], -1.0)
    with pytest.raises(SpecError):
        b.update_vector([1, 0, 0], [0, 0, 0], 1e-3)          # zero reference
    with pytest.raises(SpecError):
        b.update_quaternion([0, 0, 0, 2.0], 1e-3)            # not a unit quaternion
    q = b.q_BN
    with pytest.raises(NonFiniteError):
        b.propagate([1e300, 1e300, 0], 1e10)
    np.testing.assert_array_equal(b.q_BN, q)                 # state left unchanged
    assert b.update_quaternion([np.nan] * 4, 1e-3).status == "missing"

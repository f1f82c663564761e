"""QP backends selectable by name, any finite command, status enum.

References are independent of attopt's allocator: scipy's HiGHS LP for the largest scale along a
command, SLSQP for the minimum-effort answer, and by-hand geometry of the pyramid."""
import numpy as np
import pytest
from scipy.optimize import linprog, minimize

from attopt.actuators.wheels import WheelArraySpec
from attopt.errors import NonFiniteError, SpecError
from attopt.mpc.allocation import (AllocationStatus, QPAllocator, Saturation, WheelAllocator,
                                   available_backends)

PYR = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.01, max_torque_Nm=0.1, max_momentum_Nms=2.0)
M = -PYR.axes_B
LO, HI = -np.full(4, 0.1), np.full(4, 0.1)
# by hand: an x torque uses all four wheels at 0.1 N m with |a_x| = 1/sqrt(3): 0.4/sqrt(3)
X_MAX = 0.4 / np.sqrt(3)


def _lp_max_scale(T, lo=LO, hi=HI, Mx=M):
    n = Mx.shape[1]
    res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([Mx, -T[:, None]]),
                  b_eq=np.zeros(3), bounds=list(zip(lo, hi)) + [(0, 1)], method="highs")
    return -res.fun


def test_backends_listed_and_daqp_default():
    names = available_backends()
    assert "daqp" in names and "qpsolvers:osqp" in names and "qpsolvers:daqp" in names
    assert QPAllocator(M, LO, HI).backend.name == "daqp"
    with pytest.raises(SpecError) as err:
        QPAllocator(M, LO, HI, backend="qpsolvers:nosuchsolver")
    assert err.value.field == "backend" and "qpsolvers:osqp" in str(err.value)


@pytest.mark.parametrize("backend", available_backends())
def test_every_backend_exact_on_feasible_and_direction_on_saturated(backend):
    """Every command through the backend (no closed forms): feasible commands reproduced to
    rounding with SLSQP's minimum effort, infeasible ones at HiGHS's scale along T."""
    alloc = WheelAllocator(PYR, shortcuts=False, backend=backend)
    rng = np.random.default_rng(8)
    n_f = n_s = 0
    for T in rng.uniform(-0.2, 0.2, (25, 3)):
        r = alloc.allocate(T)
        assert r.iterations > 0 and np.all(np.abs(r.u) <= 0.1 + 1e-12)
        s_lp = _lp_max_scale(T)
        if s_lp >= 1 - 1e-9:
            n_f += 1
            assert r.status is AllocationStatus.SOLVED and r.feasible
            assert np.abs(M @ r.u - T).max() < 1e-12
            nlp = minimize(lambda u: 0.5 * u @ u, np.zeros(4), jac=lambda u: u,
                           constraints=[{"type": "eq", "fun": lambda u: M @ u - T,
                                         "jac": lambda u: M}],
                           bounds=[(-0.1, 0.1)] * 4, method="SLSQP", options={"ftol": 1e-15})
            np.testing.assert_allclose(r.u, nlp.x, atol=1e-6)
        else:
            n_s += 1
            assert r.status is AllocationStatus.SCALED and not r.feasible
            assert r.scale == pytest.approx(s_lp, abs=1e-9)
            np.testing.assert_allclose(r.achieved, r.scale * T, atol=1e-12)
    assert n_f > 3 and n_s > 3


@pytest.mark.parametrize("shortcuts", [True, False])
@pytest.mark.parametrize("mag", [1e-300, 1e-200, 1e-100, 1e100, 1e200, 1e300, 1.7e308])
def test_any_finite_command_keeps_direction_and_reports_scale(mag, shortcuts):
    """Issue 11 item 9: [mag, 0, 0] on the pyramid. Huge: all four wheels at the limit giving
    X_MAX along x, scale X_MAX / mag reported (was 'not finite' at 1e200, OSQP failure and
    scale 0 at 1e100). Tiny: reproduced exactly."""
    alloc = WheelAllocator(PYR, shortcuts=shortcuts)
    r = alloc.allocate([mag, 0.0, 0.0])
    assert np.all(np.isfinite(r.u)) and np.all(np.abs(r.u) <= 0.1 + 1e-15)
    if mag > 1:
        assert r.status is AllocationStatus.SCALED
        np.testing.assert_allclose(r.achieved, [X_MAX, 0, 0], atol=1e-15)
        np.testing.assert_allclose(np.abs(r.u), 0.1, rtol=1e-14)
        assert r.scale == pytest.approx(X_MAX / mag, rel=1e-12)
        assert r.angle_rad < 1e-15
        assert r.error == pytest.approx(mag - X_MAX, rel=1e-12)
    else:
        assert r.status is AllocationStatus.SOLVED and r.feasible and r.scale == 1.0
        np.testing.assert_allclose(r.u, -PYR.pinv() @ [mag, 0, 0], rtol=1e-12)


def test_huge_command_any_direction_least_error_and_refusals():
    alloc = WheelAllocator(PYR)
    T = np.array([3.0, -1.0, 2.0])
    small = alloc.allocate(T)           # saturated at the same point as any multiple of T
    for mag in (1e150, 1e250, 1e307):
        r = alloc.allocate(T * mag)
        np.testing.assert_allclose(r.u, small.u, atol=1e-15)
        assert r.scale == pytest.approx(small.scale / mag, rel=1e-12)
    lsq = WheelAllocator(PYR, saturation=Saturation.LEAST_ERROR)
    r = lsq.allocate([1e200, 0.0, 0.0])  # the closest point to a huge x: the support point
    assert r.status is AllocationStatus.LEAST_ERROR
    np.testing.assert_allclose(r.achieved, [X_MAX, 0, 0], atol=1e-12)
    for bad in ([np.inf, 0, 0], [0, np.nan, 0], [-np.inf, 1, 1]):
        with pytest.raises(NonFiniteError):
            alloc.allocate(bad)


def test_zero_scale_direction_falls_back_to_least_error():
    """The only switch away from direction-preserving is a scale of exactly 0: here no wheel
    may push the x torque positive (lower limits 0 on the wheels that give +x)."""
    lo = np.where(M[0] > 0, -0.1, 0.0)
    hi = np.where(M[0] > 0, 0.0, 0.1)     # every wheel can only give -x
    alloc = QPAllocator(M, lo, hi)
    r = alloc.allocate([1e-3, 0, 0])
    assert _lp_max_scale(np.array([1e-3, 0, 0]), lo, hi) == 0.0
    assert r.status is AllocationStatus.LEAST_ERROR
    # and a tiny but non-zero scale keeps the direction (no 1e-12 threshold any more)
    r2 = WheelAllocator(PYR).allocate([1e15, 0, 0])
    assert r2.status is AllocationStatus.SCALED and r2.scale == pytest.approx(X_MAX / 1e15)


def test_status_enum_compat_with_former_strings():
    alloc = WheelAllocator(PYR)
    r = alloc.allocate([0.3, 0, 0])
    assert r.status is AllocationStatus.SCALED and r.status.saturated
    assert r.status.startswith("saturated")          # StrEnum: former string tests hold
    assert r.detail == "saturated: direction kept, scaled by 0.7698 (facet vertex)"
    z = alloc.allocate([0, 0, 0])
    assert z.status is AllocationStatus.ZERO_COMMAND and z.status == "zero command"
    ok = alloc.allocate([0.01, 0, 0])
    assert ok.status == "solved" and ok.detail == "solved (pseudo-inverse inside limits)"


def test_random_directions_any_magnitude_against_lp():
    """Random directions d at magnitudes 1e-300 .. 1e300: the achieved torque is HiGHS's
    largest admissible multiple of d (independent LP on the unit direction), the reported
    scale is that length over the magnitude, and max_scale agrees."""
    alloc = WheelAllocator(PYR)
    rng = np.random.default_rng(4)
    for d in rng.normal(size=(8, 3)):
        d /= np.linalg.norm(d)
        reach = _lp_max_scale(d)              # |d| = 1 is beyond reach: reach < 1
        assert reach < 1
        for mag in (1e-300, 1e-5, 1.0, 1e5, 1e150, 1e300):
            r = alloc.allocate(d * mag)
            if mag * 1.0 <= reach:
                assert r.feasible and r.scale == 1.0
                continue
            assert r.status is AllocationStatus.SCALED
            np.testing.assert_allclose(r.achieved, reach * d, atol=1e-9)
            assert r.scale * mag == pytest.approx(reach, rel=1e-8)
            assert alloc.qp.max_scale(d * mag) * mag == pytest.approx(reach, rel=1e-8)


def test_fallback_reports_the_scale_it_achieves():
    """A failing backend: the clipped pseudo-inverse is returned and its scale is what it
    gives along T (was 0 while 0.23 N m were achieved)."""
    from attopt.mpc.allocation.qp import QPOutcome
    alloc = WheelAllocator(PYR, shortcuts=False)
    alloc.qp.backend.solve = lambda *a, **k: QPOutcome(None, False, 0, "broken")
    r = alloc.allocate([1e100, 0.0, 0.0])
    assert r.status is AllocationStatus.FALLBACK
    u_ref = np.clip(-PYR.pinv() @ [1.0, 0, 0] * 1e100, -0.1, 0.1)   # all four at the limit
    np.testing.assert_allclose(r.u, u_ref)
    assert r.scale * 1e100 == pytest.approx((M @ u_ref)[0], rel=1e-12)
    assert r.scale * 1e100 == pytest.approx(X_MAX, rel=1e-12)

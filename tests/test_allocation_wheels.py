"""QP wheel allocation: equals the pseudo-inverse when unconstrained, exact when feasible (checked
against an independent LP feasibility test and an independent NLP solve), direction-preserving
and never NaN when not."""
import numpy as np
import pytest
from scipy.optimize import linprog, lsq_linear, minimize

from attopt.actuators.wheels import WheelArraySpec
from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.mpc.allocation import (AllocationStatus, QPAllocator, Saturation, WheelAllocator,
                                   weighted_pinv)
from attopt.mpc.allocation.qp import QPOutcome

LIM = dict(spin_inertia_kg_m2=0.02, max_torque_Nm=0.1, max_momentum_Nms=2.0)
PYR = WheelArraySpec.pyramid4(**LIM)
RNG = np.random.default_rng(12345)
TORQUES = RNG.uniform(-0.25, 0.25, (150, 3))  # the B3 box: many infeasible


def _lp_max_scale(M, T, lo, hi):
    """Largest s in [0,1] with M u = s T, lo <= u <= hi (scipy HiGHS, independent of the QP)."""
    n = M.shape[1]
    res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([M, -T[:, None]]),
                  b_eq=np.zeros(M.shape[0]), bounds=list(zip(lo, hi)) + [(0, 1)],
                  method="highs")
    return -res.fun


@pytest.mark.parametrize("preset", ["pyramid4", "orthogonal3_skew1"])
def test_unconstrained_qp_equals_pseudo_inverse(preset):
    """The QP backend itself (closed-form shortcuts off) lands on the notes' pseudo-inverse."""
    spec = getattr(WheelArraySpec, preset)(**LIM)
    alloc = WheelAllocator(spec, shortcuts=False)
    fast = WheelAllocator(spec)
    for T in RNG.uniform(-0.05, 0.05, (30, 3)):
        u_pinv = -spec.pinv() @ T  # body torque -A tau = T
        assert np.abs(u_pinv).max() < 0.1  # no limit active
        r = alloc.allocate(T)
        assert r.feasible and r.status == "solved" and r.iterations > 0
        np.testing.assert_allclose(r.u, u_pinv, atol=1e-9)
        np.testing.assert_allclose(fast.allocate(T).u, u_pinv, atol=1e-12)


def test_backend_and_closed_form_paths_agree():
    slow, fast = WheelAllocator(PYR, shortcuts=False), WheelAllocator(PYR)
    for T in TORQUES[:60]:
        a, b = slow.allocate(T), fast.allocate(T)
        assert a.feasible == b.feasible
        assert a.scale == pytest.approx(b.scale, abs=1e-9)
        np.testing.assert_allclose(a.u, b.u, atol=1e-7)


def test_weighted_unconstrained_qp_equals_weighted_pinv():
    w = np.array([1.0, 2.0, 0.5, 4.0])
    alloc = WheelAllocator(PYR, weights=w)
    for T in RNG.uniform(-0.04, 0.04, (20, 3)):
        ref = weighted_pinv(-PYR.axes_B, w) @ T
        assert np.abs(ref).max() < 0.1
        np.testing.assert_allclose(alloc.allocate(T).u, ref, atol=1e-9)


def test_feasible_commands_exact_within_limits_and_min_effort():
    alloc = WheelAllocator(PYR)
    M = -PYR.axes_B
    lo, hi = -np.full(4, 0.1), np.full(4, 0.1)
    n_feasible = 0
    paths = set()
    for T in TORQUES:
        r = alloc.allocate(T)
        paths.add(r.detail.split(" (")[-1])
        assert np.all(np.isfinite(r.u)) and np.all(np.abs(r.u) <= 0.1 + 1e-12)
        s_lp = _lp_max_scale(M, T, lo, hi)
        assert r.feasible == (s_lp >= 1 - 1e-9), (T, s_lp, r.status)
        if not r.feasible:
            continue
        n_feasible += 1
        assert np.abs(M @ r.u - T).max() < 1e-9
        # independent NLP (SLSQP) of the same problem: same minimum effort
        nlp = minimize(lambda u: 0.5 * u @ u, -PYR.pinv() @ T, jac=lambda u: u,
                       constraints=[{"type": "eq", "fun": lambda u: M @ u - T, "jac": lambda u: M}],
                       bounds=[(-0.1, 0.1)] * 4, method="SLSQP", options={"ftol": 1e-14})
        assert 0.5 * r.u @ r.u <= nlp.fun + 1e-10
        np.testing.assert_allclose(r.u, nlp.x, atol=1e-6)
    assert 10 < n_feasible < len(TORQUES)  # both regimes exercised
    # the closed-form paths were all exercised and checked against the independent NLP
    assert {"pseudo-inverse inside limits)", "active set, KKT verified)"} <= paths


def test_infeasible_direction_preserved_with_maximal_scale():
    alloc = WheelAllocator(PYR)
    M = -PYR.axes_B
    n_inf = bent = 0
    for T in TORQUES:
        r = alloc.allocate(T)
        if r.feasible:
            continue
        n_inf += 1
        assert r.status.startswith("saturated")
        assert r.angle_rad < 1e-6
        s_lp = _lp_max_scale(M, T, -np.full(4, 0.1), np.full(4, 0.1))
        assert r.scale == pytest.approx(s_lp, abs=1e-6)
        np.testing.assert_allclose(r.achieved, r.scale * T, atol=1e-8)
        # clipped pseudo-inverse: it is -A^* T clipped, and bent away from T
        u_c = alloc.pinv_clipped(T)
        np.testing.assert_allclose(u_c, np.clip(-PYR.pinv() @ T, -0.1, 0.1), atol=1e-15)
        bent += np.linalg.norm(np.cross(M @ u_c, T)) > 1e-3 * np.linalg.norm(T) ** 2
    assert n_inf > 20 and bent > n_inf // 2


def test_least_error_mode_matches_bounded_least_squares():
    alloc = WheelAllocator(PYR, saturation=Saturation.LEAST_ERROR)
    scale_alloc = WheelAllocator(PYR)
    M = -PYR.axes_B
    for T in TORQUES[:40]:
        r = alloc.allocate(T)
        ref = lsq_linear(M, T, bounds=(-0.1, 0.1), method="bvls", tol=1e-12)
        err_ref = np.linalg.norm(M @ ref.x - T)
        assert r.error == pytest.approx(err_ref, abs=1e-6)
        assert r.error <= scale_alloc.allocate(T).error + 1e-9
        assert r.error <= np.linalg.norm(M @ alloc.pinv_clipped(T) - T) + 1e-9


def test_speed_and_momentum_dependent_limits():
    spec = WheelArraySpec.pyramid4(**{**LIM, "max_momentum_Nms": 4.0, "spin_inertia_kg_m2": 0.04},
                                   saturation_speed_rad_s=120.0, knee_speed_rad_s=60.0)
    alloc = WheelAllocator(spec, dt_s=0.5)
    h = np.array([3.2, 3.99, -1.0, 0.0])  # wheel 1 at 80 rad/s (on the slope), wheel 2 near h_max
    lo, hi = alloc.limits(h)
    assert hi[0] == pytest.approx(0.1 * (120 - 80) / 60)
    assert hi[1] == pytest.approx(0.01 / 0.5)  # momentum limit over the step
    assert lo[0] == -0.1 and lo[1] == -0.1
    for T in RNG.uniform(-0.2, 0.2, (20, 3)):
        r = alloc.allocate(T, h_w=h)
        assert np.all(r.u <= hi + 1e-12) and np.all(r.u >= lo - 1e-12)
        assert np.all(np.isfinite(r.u))
    # the nominal limits come back on the next call without h_w
    r = alloc.allocate(np.array([0.0, 0.0, 0.2]))
    assert r.feasible and np.allclose(r.u, -0.2 * np.sqrt(3) / 4, atol=1e-9)


def test_never_nan_and_clear_failures(monkeypatch):
    alloc = WheelAllocator(PYR, shortcuts=False)
    with pytest.raises(NonFiniteError):
        alloc.allocate([np.nan, 0, 0])
    r0 = alloc.allocate([0.0, 0.0, 0.0])
    assert r0.status == "zero command" and np.all(r0.u == 0)

    def broken(*args, **kwargs):
        return QPOutcome(None, False, 3, "solver exploded")

    monkeypatch.setattr(alloc.qp.backend, "solve", broken)
    r = alloc.allocate([0.3, 0.0, 0.0])
    assert r.status is AllocationStatus.FALLBACK
    assert r.detail == "fallback: clipped pseudo-inverse (solver exploded)"
    assert np.all(np.isfinite(r.u)) and np.all(np.abs(r.u) <= 0.1)
    assert not r.feasible


def test_generic_allocator_validates_inputs():
    for kw, field in [(dict(lower=0.1, upper=1.0), "lower/upper"),
                      (dict(lower=-1, upper=np.nan), "lower/upper"),
                      (dict(lower=-1, upper=1, weights=[1, -1, 1]), "weights"),
                      (dict(lower=-1, upper=1, linear_weights=-1.0), "linear_weights"),
                      (dict(lower=-1, upper=1, tolerance=-1e-6), "tolerance"),
                      (dict(lower=-1, upper=1, eps=0.0), "eps"),
                      (dict(lower=-1, upper=1, max_iter=0), "max_iter"),
                      (dict(lower=-1, upper=1, saturation="scale"), "saturation")]:
        with pytest.raises(SpecError) as err:
            QPAllocator(np.eye(3), **kw)
        assert err.value.field == field, kw
    with pytest.raises(SpecError) as err:
        QPAllocator([[1.0, np.inf, 0.0]], -1, 1)
    assert err.value.field == "M"
    alloc = QPAllocator(np.eye(3), -1, 1)
    r = alloc.allocate([0.5, -0.2, 0.1])  # identity within limits: u = T exactly
    np.testing.assert_allclose(r.u, [0.5, -0.2, 0.1], atol=1e-15)
    with pytest.raises(DimensionError):
        alloc.allocate("0.5 0 0")
    with pytest.raises(DimensionError):
        alloc.allocate([0.5, 0.0])


def test_wheel_allocator_refuses_bad_state_and_settings():
    alloc = WheelAllocator(PYR, dt_s=0.5)
    for h, w in (([np.nan, 0, 0, 0], None), ([0, 0, 0, 0], [0, np.inf, 0])):
        with pytest.raises(NonFiniteError):
            alloc.allocate([0.01, 0, 0], h_w=h, omega_B=w)
    # a NaN momentum is refused even where no limit would use it (no dt, no speed curve)
    with pytest.raises(NonFiniteError):
        WheelAllocator(PYR).allocate([0.01, 0, 0], h_w=[0, np.nan, 0, 0])
    with pytest.raises(DimensionError):
        alloc.allocate([0.01, 0, 0], h_w=[0, 0, 0])
    for bad in ("0.5", -0.1, np.nan):
        with pytest.raises(SpecError) as err:
            WheelAllocator(PYR, dt_s=bad)
        assert err.value.field == "dt_s"
    with pytest.raises(SpecError) as err:
        WheelAllocator("pyramid")
    assert err.value.field == "spec"


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 6))
def test_random_geometries_and_asymmetric_limits(seed, n):
    """Any wheel-like set (random axes, asymmetric limits containing 0): the closed-form paths,
    the plain QP backend and an independent LP agree on feasibility and scale; limits always hold."""
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(3, n))
    if np.linalg.matrix_rank(M) < 3:
        return
    lo, hi = -rng.uniform(0.02, 0.2, n), rng.uniform(0.02, 0.2, n)
    w = rng.uniform(0.5, 2.0, n)
    fast = QPAllocator(M, lo, hi, weights=w)
    slow = QPAllocator(M, lo, hi, weights=w, shortcuts=False)
    for T in rng.normal(size=(6, 3)) * 0.3:
        a, b = fast.allocate(T), slow.allocate(T)
        s_lp = _lp_max_scale(M, T, lo, hi)
        for r in (a, b):
            assert np.all(r.u >= lo - 1e-12) and np.all(r.u <= hi + 1e-12)
            assert r.scale == pytest.approx(s_lp, abs=1e-6)
            np.testing.assert_allclose(r.achieved, r.scale * T, atol=1e-7)
        effort = [0.5 * np.sum(w * r.u**2) for r in (a, b)]
        assert effort[0] == pytest.approx(effort[1], rel=1e-5, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 7))
def test_random_time_varying_matrix_and_per_call_limits(seed, n):
    """The per-call paths (new M every call as for CMGs/magnetorquers, per-call limits as for
    speed-dependent wheel torque) against the LP and bounded least squares."""
    rng = np.random.default_rng(seed)
    lo, hi = -rng.uniform(0.02, 0.2, n), rng.uniform(0.02, 0.2, n)
    alloc = QPAllocator(rng.normal(size=(3, n)), lo, hi)
    lsq = QPAllocator(rng.normal(size=(3, n)), lo, hi, saturation=Saturation.LEAST_ERROR)
    for _ in range(4):
        M = rng.normal(size=(3, n))
        if np.linalg.matrix_rank(M) < 3:
            continue
        l2, h2 = lo * rng.uniform(0, 1, n), hi * rng.uniform(0, 1, n)
        T = rng.normal(size=3) * 0.2
        r = alloc.allocate(T, M=M, lower=l2, upper=h2)
        assert np.all(r.u >= l2 - 1e-12) and np.all(r.u <= h2 + 1e-12)
        assert r.scale == pytest.approx(_lp_max_scale(M, T, l2, h2), abs=1e-6)
        np.testing.assert_allclose(r.achieved, r.scale * T, atol=1e-7)
        e = lsq.allocate(T, M=M, lower=l2, upper=h2)
        # two scipy methods as reference (BVLS alone occasionally stops short)
        best = min(np.linalg.norm(M @ lsq_linear(M, T, bounds=(l2, h2 + 1e-15), method=m,
                                                 tol=1e-14).x - T) for m in ("bvls", "trf"))
        assert e.error == pytest.approx(best, abs=1e-8)


def test_closed_loop_slew_with_allocator_in_the_loop():
    """B2 spacecraft, PD law + wheel allocator (speed/momentum limits) + assembled plant: the
    60 deg slew converges and no wheel ever leaves its torque or momentum limit."""
    from attopt.actuators.wheels import wheel_part
    from attopt.dynamics.plant import assemble_plant
    from attopt.dynamics.quaternion import quat_error, quat_from_axis_angle, quat_normalize
    from attopt.dynamics.rigid_body import RigidBodySpec

    J = RigidBodySpec(np.array([[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]]))
    spec = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.01, max_torque_Nm=0.1,
                                   max_momentum_Nms=0.6)
    plant = assemble_plant(J, [wheel_part(spec)])
    dt = 0.5
    alloc = WheelAllocator(spec, dt_s=dt)
    q_ref = quat_from_axis_angle(np.array([1.0, 1.0, 1.0]) / np.sqrt(3), np.deg2rad(60))
    x = np.r_[0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0]
    f = plant.ode
    saturated = 0
    for k in range(240):
        q, w, h = x[:4], x[4:7], x[7:]
        qe = quat_error(q_ref, q)
        qe = qe if qe[3] >= 0 else -qe
        T = -0.8 * qe[:3] - 2.0 * w + np.cross(w, J.inertia_kg_m2 @ w + spec.axes_B @ h)
        r = alloc.allocate(T, h_w=h, omega_B=w)
        assert np.all(np.abs(r.u) <= 0.1 + 1e-12) and np.all(np.isfinite(r.u))
        saturated += not r.feasible
        u = r.u
        for _ in range(5):  # RK4 substeps, zero-order hold
            hh = dt / 5
            k1 = np.array(f(x, u, 0)).ravel()
            k2 = np.array(f(x + hh / 2 * k1, u, 0)).ravel()
            k3 = np.array(f(x + hh / 2 * k2, u, 0)).ravel()
            k4 = np.array(f(x + hh * k3, u, 0)).ravel()
            x = x + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[:4] = quat_normalize(x[:4])
        assert np.all(np.abs(x[7:]) <= 0.6 + 1e-9)  # momentum limit held over the step
    err = 2 * np.degrees(np.arcsin(min(1.0, np.linalg.norm(quat_error(q_ref, x[:4])[:3]))))
    assert err < 0.5 and np.linalg.norm(x[4:7]) < 1e-3
    assert saturated > 0  # the limits were really in play


def test_package_docstring_example_runs():
    import doctest

    import attopt.mpc.allocation as pkg

    res = doctest.testmod(pkg, verbose=False)
    assert res.attempted > 0 and res.failed == 0

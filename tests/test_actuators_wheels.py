"""Reaction wheels: the course notes' worked numbers, envelopes, failures, twins, conservation.

Reference: course notes "Actuators for spacecraft attitude control", section "Inertia and
reaction wheels" (3 + 1 and pyramid configurations, pseudo-inverses and torque norms).
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import linprog

from attopt.actuators.wheels import WheelArraySpec, wheel_part
from attopt.dynamics.plant import assemble_plant
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.errors import InfeasibleError, SpecError

LIM = dict(spin_inertia_kg_m2=0.02, max_torque_Nm=0.1, max_momentum_Nms=2.0)
R3 = np.sqrt(3.0)


def test_notes_3plus1_pseudo_inverse_and_norm():
    A_star = WheelArraySpec.orthogonal3_skew1(**LIM).pinv()
    notes = np.array([[5 / 6, -1 / 6, -1 / 6], [-1 / 6, 5 / 6, -1 / 6], [-1 / 6, -1 / 6, 5 / 6],
                      [1 / (2 * R3)] * 3])
    np.testing.assert_allclose(A_star, notes, atol=1e-14)
    M_r = A_star @ [1.0, 0.0, 0.0]
    assert np.linalg.norm(M_r) == pytest.approx(np.sqrt(30 / 36), abs=1e-14)


def test_notes_pyramid_matrix_pseudo_inverse_and_norm():
    spec = WheelArraySpec.pyramid4(**LIM)
    a, b = 1 / R3, R3 / 4
    np.testing.assert_allclose(spec.axes_B, [[-a, a, a, -a], [-a, -a, a, a], [a, a, a, a]],
                               atol=1e-15)
    np.testing.assert_allclose(spec.pinv(), [[-b, -b, b], [b, -b, b], [b, b, b], [-b, b, b]],
                               atol=1e-15)
    M_r = spec.pinv() @ [1.0, 0.0, 0.0]
    np.testing.assert_allclose(np.abs(M_r), b)  # "the same command on all actuators"
    assert np.linalg.norm(M_r) == pytest.approx(np.sqrt(3 / 4), abs=1e-14)
    # lower than the 3+1 set: "so this configuration is preferred"
    assert np.linalg.norm(M_r) < np.sqrt(30 / 36)


def test_notes_pyramid_wheel4_failed_inverse():
    """Notes: A_123^-1 with entries +-sqrt(3)/2, "two rotors with equal acceleration".

    The notes print the (1, 3) entry as -sqrt(3)/2; that matrix is not an inverse (row 1 times
    wheel 3's axis gives -1, not 0). The correct entry, +sqrt(3)/2, is used here; every other
    entry is the notes'.
    """
    spec = WheelArraySpec.pyramid4(**LIM).without(3)
    c = R3 / 2
    notes_corrected = np.array([[-c, 0, c], [c, -c, 0], [0, c, c]])
    inv = np.linalg.inv(spec.axes_B)
    np.testing.assert_allclose(inv, notes_corrected, atol=1e-14)
    np.testing.assert_allclose(spec.pinv(), notes_corrected, atol=1e-14)
    # each body torque component is made by exactly two wheels with equal magnitude
    for j in range(3):
        col = inv[:, j]
        nz = np.abs(col) > 1e-12
        assert nz.sum() == 2 and np.allclose(np.abs(col[nz]), c)


def test_pyramid_momentum_envelope_two_ways():
    spec = WheelArraySpec.pyramid4(**LIM)
    hmax = 2.0
    # by hand: along a body axis all four wheels contribute 1/sqrt(3) each
    for ax in np.eye(3):
        assert spec.max_momentum_along(ax) == pytest.approx(4 / R3 * hmax, rel=1e-14)
    # along wheel 3's axis [1,1,1]/sqrt(3): 1 from wheel 3, 1/3 from each of the others
    assert spec.max_momentum_along([1, 1, 1]) == pytest.approx(2 * hmax, rel=1e-14)
    # by linear programming over the box |h_i| <= hmax, random directions: the largest
    # momentum exactly along d (envelope radius) and the largest component along d (support)
    rng = np.random.default_rng(1)
    D = rng.normal(size=(20, 3))
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    radius = spec.max_momentum_along(D)
    assert radius.shape == (20,)
    for d, rad in zip(D, radius):
        lp = linprog(np.r_[np.zeros(4), -1.0], A_eq=np.hstack([spec.axes_B, -d[:, None]]),
                     b_eq=np.zeros(3), bounds=[(-hmax, hmax)] * 4 + [(0, None)])
        assert rad == pytest.approx(-lp.fun, rel=1e-9)
        lp = linprog(-(d @ spec.axes_B), bounds=[(-hmax, hmax)] * 4)
        assert spec.momentum_support(d) == pytest.approx(-lp.fun, rel=1e-9)
    # the support function overstates what can be stored along a generic direction
    assert np.all(spec.momentum_support(D) >= radius - 1e-12)
    assert np.max(spec.momentum_support(D) / radius) > 1.1
    assert spec.max_torque_along([0, 0, 1]) == pytest.approx(4 / R3 * 0.1)
    # the torque radius is what the direction-preserving allocator delivers (its scale)
    from attopt.mpc.allocation import WheelAllocator

    alloc = WheelAllocator(spec)
    for d in D[:5]:
        r = alloc.allocate(-1.0 * d)  # far beyond reach; body torque -A tau along -d
        assert r.scale == pytest.approx(spec.max_torque_along(d), rel=1e-9)


def test_envelope_radius_of_a_single_momentum_wheel():
    mw = WheelArraySpec(axes_B=[0, -1, 0], bias_momentum_Nms=1.5, require_three_axis=False,
                        **LIM)
    np.testing.assert_allclose(mw.max_momentum_along([[0, 1, 0], [1, 0, 0], [0, 1, 1]]),
                               [2.0, 0.0, 0.0], atol=1e-12)


def test_pyramid_elevation_changes_axis_capacity():
    steep = WheelArraySpec.pyramid4(np.deg2rad(60), **LIM)
    assert steep.max_torque_along([0, 0, 1]) == pytest.approx(4 * 0.1 * np.sin(np.deg2rad(60)))
    assert steep.max_torque_along([1, 0, 0]) == pytest.approx(
        4 * 0.1 * np.cos(np.deg2rad(60)) / np.sqrt(2))


@pytest.mark.parametrize("preset", ["pyramid4", "orthogonal3_skew1"])
def test_any_single_failure_keeps_three_axis_control(preset):
    spec = getattr(WheelArraySpec, preset)(**LIM)
    for i in range(4):
        sub = spec.without(i)
        assert sub.n == 3 and sub.controllability().three_axis


def test_failure_that_loses_an_axis_is_reported():
    spec = WheelArraySpec.orthogonal3(**LIM)
    with pytest.raises(InfeasibleError, match=r"three-axis control is lost.*\[1\. 0\. 0\.\]"):
        spec.without(0)
    sub = spec.without(0, allow_underactuated=True)
    c = sub.controllability()
    assert c.rank == 2 and not c.three_axis
    np.testing.assert_allclose(np.abs(c.uncontrollable_B[:, 0]), [1, 0, 0], atol=1e-12)
    # two failures of a pyramid: only a plane left
    with pytest.raises(InfeasibleError):
        WheelArraySpec.pyramid4(**LIM).without(0).without(0)


@pytest.mark.parametrize("kw, field", [
    (dict(axes_B=[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]), "axes_B"),   # zero-length 4th
    (dict(axes_B=np.eye(3), max_torque_Nm=[0.1, -0.1, 0.1]), "max_torque_Nm"),
    (dict(axes_B=np.eye(3), max_momentum_Nms=0.0), "max_momentum_Nms"),
    (dict(axes_B=np.eye(3), spin_inertia_kg_m2=np.nan), "spin_inertia_kg_m2"),
    (dict(axes_B=[[1, 0], [0, 1], [0, 0]]), "axes_B"),                      # too few wheels
    (dict(axes_B=[[1, 0, 1], [0, 1, 1], [0, 0, 0]]), "axes_B"),             # coplanar
    (dict(axes_B=np.eye(3), bias_momentum_Nms=3.0), "bias_momentum_Nms"),
    (dict(axes_B=np.eye(3), saturation_speed_rad_s=100, knee_speed_rad_s=200),
     "knee_speed_rad_s"),
    (dict(axes_B=np.eye(3), viscous_friction_Nms=-1e-5), "viscous_friction_Nms"),
    (dict(axes_B=np.full((3, 3), np.nan)), "axes_B"),
])
def test_bad_specs_refused_naming_the_field(kw, field):
    args = {**LIM, **kw}
    with pytest.raises(SpecError) as err:
        WheelArraySpec(**args)
    assert err.value.field == field
    assert field in str(err.value)


def test_bad_call_inputs_refused_naming_the_field():
    spec = WheelArraySpec.pyramid4(**LIM)
    for d in ([0.0, 0.0, 0.0], [np.nan, 0.0, 1.0], "x"):
        with pytest.raises(SpecError) as err:
            spec.max_momentum_along(d)
        assert err.value.field == "direction_B"
    with pytest.raises(SpecError) as err:
        spec.without("2")
    assert err.value.field == "index"
    with pytest.raises(SpecError) as err:
        spec.without(4)
    assert err.value.field == "index"
    assert spec.without(np.int64(3)) == spec.without(-1)  # numpy integers are indices too


def test_spec_is_frozen_and_readonly():
    spec = WheelArraySpec.pyramid4(**LIM)
    with pytest.raises(AttributeError):
        spec.max_torque_Nm = 1.0
    with pytest.raises(ValueError):
        spec.axes_B[0, 0] = 1.0


def test_single_momentum_wheel_accepted_only_on_purpose():
    with pytest.raises(SpecError, match="three-axis control is lost"):
        WheelArraySpec(axes_B=[0, 1, 0], **LIM)
    mw = WheelArraySpec(axes_B=[0, -1, 0], bias_momentum_Nms=1.5, require_three_axis=False, **LIM)
    assert mw.n == 1 and mw.controllability().rank == 1


def test_torque_speed_characteristic():
    spec = WheelArraySpec.orthogonal3(**{**LIM, "max_momentum_Nms": 20.0},
                                      saturation_speed_rad_s=600.0, knee_speed_rad_s=400.0)
    I = LIM["spin_inertia_kg_m2"]
    speeds = np.array([100.0, 500.0, 650.0])  # below knee, on the slope, beyond saturation
    lo, hi = spec.torque_bounds(speeds * I, np.zeros(3))
    np.testing.assert_allclose(hi, [0.1, 0.1 * (600 - 500) / 200, 0.0])
    np.testing.assert_allclose(lo, [-0.1, -0.1, -0.1])  # braking always available
    lo, hi = spec.torque_bounds(-speeds * I, np.zeros(3))
    np.testing.assert_allclose(lo, [-0.1, -0.05, 0.0])
    # the optimiser's linear constraint agrees with the numeric bounds where it is active
    part = wheel_part(spec)
    (c,) = part.constraints
    tau = np.array([0.1, 0.05, 0.0])
    g = np.array(c.fn(np.r_[0, 0, 0, 1.0], np.zeros(3), speeds * I, tau, 0.0)).ravel()
    assert g[0] < c.upper[0] and g[1] == pytest.approx(c.upper[1])
    # beyond the saturation speed the (linear) optimiser constraint demands braking, the
    # numeric motor model just cannot accelerate: both forbid tau > 0 there
    assert g[2] > c.upper[2]
    np.testing.assert_allclose(spec.saturate([1, 1, 1], speeds * I, np.zeros(3)),
                               [0.1, 0.05, 0.0])


def test_numeric_twin_matches_symbolic_part():
    spec = WheelArraySpec.pyramid4(**LIM, viscous_friction_Nms=2e-6, coulomb_friction_Nm=1e-3,
                                   coulomb_smoothing_rad_s=0.3)
    part = wheel_part(spec)
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, h, tau = rng.normal(size=3) * 0.1, rng.normal(size=4), rng.normal(size=4) * 0.1
        sym = [np.array(v).ravel() for v in part.dynamics(q, w, h, tau, 0.0)]
        num = spec.dynamics(q, w, h, tau)
        for a, b in zip(sym, num):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)


def _simulate(plant, x0, u, tf):
    f = plant.ode

    def rhs(t, x):
        return np.array(f(x, u, t)).ravel()

    return solve_ivp(rhs, (0.0, tf), x0, method="DOP853", rtol=1e-10, atol=1e-12,
                     dense_output=False, t_eval=np.linspace(0, tf, 21))


def test_total_momentum_conserved_with_friction_and_motors():
    J = RigidBodySpec(np.array([[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]]))
    spec = WheelArraySpec.pyramid4(**LIM, viscous_friction_Nms=1e-4, coulomb_friction_Nm=2e-3)
    plant = assemble_plant(J, [wheel_part(spec)])
    q0 = np.array([0.1, -0.2, 0.3, 0.9])
    q0 /= np.linalg.norm(q0)
    x0 = np.r_[q0, 0.02, -0.01, 0.03, 0.5, -0.3, 0.1, 0.8]
    u = np.array([0.05, -0.08, 0.02, 0.1])
    sol = _simulate(plant, x0, u, 30.0)
    H_N = np.array([np.array(plant.momentum(x)[1]).ravel() for x in sol.y.T])
    assert np.max(np.abs(H_N - H_N[0])) < 1e-8 * np.linalg.norm(H_N[0])
    # wheels really exchanged momentum with the body
    assert np.abs(sol.y[7:, -1] - x0[7:]).max() > 0.5


@pytest.mark.parametrize("kind", ["viscous", "coulomb"])
def test_friction_spins_the_wheel_down_at_the_closed_form_rate(kind):
    """One wheel on z of a body with J_z (rotor spin inertia excluded), motor off. Total
    momentum H = J_z w_z + h fixed, Omega = h / I_s - w_z, hdot = tau_f, so
    Omega_dot = tau_f(Omega) (1/I_s + 1/J_z): viscous Omega = Omega_0 exp(-c k t); Coulomb
    (far above the smoothing speed) Omega = Omega_0 - tau_c k t, with k = 1/I_s + 1/J_z."""
    Jz, Is, Om0 = 2.0, 0.02, 100.0
    fric = dict(viscous_friction_Nms=1e-4) if kind == "viscous" else dict(
        coulomb_friction_Nm=2e-3, coulomb_smoothing_rad_s=0.1)
    spec = WheelArraySpec(axes_B=[0, 0, 1], spin_inertia_kg_m2=Is, max_torque_Nm=0.1,
                          max_momentum_Nms=5.0, require_three_axis=False, **fric)
    plant = assemble_plant(RigidBodySpec(np.diag([3.0, 2.5, Jz])), [wheel_part(spec)])
    x0 = np.r_[0, 0, 0, 1.0, 0, 0, 0, Is * Om0]
    sol = _simulate(plant, x0, np.zeros(1), 20.0)
    Om = sol.y[7] / Is - sol.y[6]
    k = 1 / Is + 1 / Jz
    ref = Om0 * np.exp(-1e-4 * k * sol.t) if kind == "viscous" else Om0 - 2e-3 * k * sol.t
    np.testing.assert_allclose(Om, ref, rtol=1e-8)
    assert Om0 - Om[-1] > 1.5  # it really slowed down (by 2 to 10 rad/s)
    # the body picks up what the wheel lost: J_z w_z + h constant
    np.testing.assert_allclose(Jz * sol.y[6] + sol.y[7], Is * Om0, rtol=1e-10)


def test_energy_balance_equals_motor_work():
    """d/dt (1/2 w^T J w + sum h^2 / 2 I_s) = sum tau_i Omega_i (no friction)."""
    J = RigidBodySpec(np.diag([10.0, 12.0, 8.0]))
    spec = WheelArraySpec.orthogonal3_skew1(**LIM)
    plant = assemble_plant(J, [wheel_part(spec)])
    Is = spec.spin_inertia_kg_m2
    u = np.array([0.03, -0.05, 0.02, 0.04])

    def energy(x):
        w, h = x[4:7], x[7:]
        return 0.5 * w @ J.inertia_kg_m2 @ w + np.sum(h**2 / (2 * Is))

    def rhs(t, xe):
        x = xe[:-1]
        xd = np.array(plant.ode(x, u, t)).ravel()
        power = u @ spec.relative_speed(x[7:], x[4:7])
        return np.r_[xd, power]

    x0 = np.r_[0, 0, 0, 1.0, 0.05, -0.02, 0.01, 0.3, 0.2, -0.1, 0.0]
    sol = solve_ivp(rhs, (0, 20), np.r_[x0, 0.0], method="DOP853", rtol=1e-11, atol=1e-13)
    xf = sol.y[:-1, -1]
    work = sol.y[-1, -1]
    assert abs(work) > 1e-3
    assert energy(xf) - energy(x0) == pytest.approx(work, rel=1e-8, abs=1e-12)


def test_bias_momentum_is_the_part_initial_state():
    spec = WheelArraySpec.pyramid4(**LIM, bias_momentum_Nms=[0.5, 0.5, 0.5, 0.5])
    part = wheel_part(spec)
    assert part.states[0].name == "h_w" and part.inputs[0].name == "tau_w"
    assert part.initial_state == {"h_w": (0.5, 0.5, 0.5, 0.5)}
    # equal momenta on the pyramid: only a z component (notes: "one IW along axis z")
    h_B = spec.axes_B @ spec.bias_momentum_Nms
    np.testing.assert_allclose(h_B, [0, 0, 4 * 0.5 / R3], atol=1e-15)

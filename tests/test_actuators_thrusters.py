"""Thrusters: configuration matrices from geometry, the notes' generalized inverse and their
4-thruster example, modulation, propellant, and the spinning-spacecraft firing arc."""
import numpy as np
import pytest
from scipy.integrate import quad

from attopt.actuators.thrusters import (G0, PWPFModulator, ThrusterArraySpec, firing_arc_efficiency,
                                        generalized_inverse, positive_null_vector, pwm_on_times,
                                        spin_pulse_impulse, thruster_part)
from attopt.errors import DimensionError, NonFiniteError, SpecError


def couples12(L=0.5, fmax=1.0):
    return ThrusterArraySpec.couples12(L, fmax, isp_s=70.0)


def notes_R(l=0.8, x=1.2, alpha=np.deg2rad(30)):
    """The notes' 4-thruster torque matrix diag(l sin a, l cos a, x sin a - x cos a) S."""
    S = np.array([[1, 1, -1, -1], [-1, 1, 1, -1], [1, -1, 1, -1]], float)
    return np.diag([l * np.sin(alpha), l * np.cos(alpha),
                    x * np.sin(alpha) - x * np.cos(alpha)]) @ S


def test_couples_preset_by_hand():
    spec = couples12()
    R = spec.torque_matrix
    np.testing.assert_allclose(R[:, 0] + R[:, 1], [1.0, 0, 0])  # x+ couple: 2 * 0.5 m * 1 N
    np.testing.assert_allclose(spec.force_matrix @ np.ones(12), 0, atol=1e-15)
    np.testing.assert_allclose(spec.positive_null_vector(), np.ones(12), atol=1e-9)


def test_torque_matrix_is_r_cross_f_about_the_centre_of_mass():
    spec = ThrusterArraySpec([[1.0, -1.0, 0, 0], [0, 0, 1.0, -1.0], [0, 0, 0.2, 0.2]],
                           [[0, 0, 1, -1], [1, -1, 0, 0], [0, 0, 0, 0]], 2.0,
                           require_three_axis=False, com_m=[0, 0, 0.2])
    for i in range(4):
        np.testing.assert_allclose(spec.torque_matrix[:, i],
                                   np.cross(spec.positions_m[:, i] - [0, 0, 0.2],
                                            spec.directions_B[:, i]))
    # a pure couple: zero force, torque (r1 - r2) x F (notes)
    F = np.array([1.0, 1.0, 0, 0])
    np.testing.assert_allclose(spec.force_matrix @ F, 0, atol=1e-15)
    np.testing.assert_allclose(spec.torque_matrix @ F, np.cross([2.0, 0, 0], [0, 1.0, 0]))


def test_notes_four_thruster_example_null_vector_and_generalized_inverse():
    R = notes_R()
    w = positive_null_vector(R)
    np.testing.assert_allclose(w, [1, 1, 1, 1], atol=1e-9)  # notes: w = [1 1 1 1]^T
    rng = np.random.default_rng(0)
    for T in rng.normal(size=(20, 3)):
        F = generalized_inverse(R, T, w)
        assert np.all(F >= 0) and np.min(F) == pytest.approx(0, abs=1e-12)
        np.testing.assert_allclose(R @ F, T, atol=1e-12)
        # it is the pseudo-inverse shifted along w only
        d = F - np.linalg.pinv(R) @ T
        np.testing.assert_allclose(d, d[0] * np.ones(4), atol=1e-12)


def test_generalized_inverse_on_geometry_and_propellant():
    spec = couples12()
    T = np.array([0.3, -0.2, 0.1])
    F = spec.generalized_inverse(T)
    np.testing.assert_allclose(spec.torque_matrix @ F, T, atol=1e-12)
    assert np.all(F >= 0)
    assert spec.propellant_rate(F) == pytest.approx(F.sum() / (70.0 * G0))


def test_sets_that_cannot_push_every_way_are_refused():
    # three thrusters, all pushing +z at three points: rank 2 torque matrix
    with pytest.raises(SpecError, match="rank 2") as e:
        ThrusterArraySpec([[1, -1, 0], [0, 0, 1], [0, 0, 0]], [[0, 0, 0], [0, 0, 0], [1, 1, 1]], 1.0)
    assert "directions_B" in e.value.field
    # rank 3 but one-sided: no positive null vector
    with pytest.raises(SpecError, match="non-negative"):
        ThrusterArraySpec(np.eye(3), [[0, 1, 0], [0, 0, 1], [1, 0, 0]], 1.0)
    with pytest.raises(SpecError) as e:
        ThrusterArraySpec(np.zeros((3, 2)), [[1, 0], [0, 0], [0, 0]], 1.0)
    assert e.value.field == "directions_B"  # zero-length direction
    with pytest.raises(SpecError) as e:
        ThrusterArraySpec(couples12().positions_m, couples12().directions_B, -1.0)
    assert e.value.field == "max_thrust_N"
    with pytest.raises(SpecError) as e:
        ThrusterArraySpec(couples12().positions_m, couples12().directions_B, 1.0, isp_s=np.nan)
    assert e.value.field == "isp_s"


def test_part_matches_numeric_twin_and_effort_is_propellant():
    spec = couples12()
    part = thruster_part(spec)
    assert part.inputs[0].lower == (0.0,) * 12 and part.inputs[0].upper == (1.0,) * 12
    F = np.random.default_rng(1).uniform(0, 1, 12)
    tq, h, _ = part.dynamics([0, 0, 0, 1.0], [0, 0, 0], [], F, 0.0)
    np.testing.assert_allclose(np.array(tq).ravel(), spec.dynamics(None, None, None, F)[0])
    assert float(part.effort([], F)) == pytest.approx(spec.propellant_rate(F))
    assert np.all(np.array(h) == 0)


def test_pwm_delivers_the_mean_impulse_and_quantises_to_the_impulse_bit():
    ton = pwm_on_times([0.25, 0.04, 0.12, 2.0], 1.0, 0.1, min_on_time_s=0.02)
    np.testing.assert_allclose(ton, [0.025, 0.0, 0.02, 0.1])
    # MIB = F_max * t_min
    spec = ThrusterArraySpec(couples12().positions_m, couples12().directions_B, 2.0,
                           min_impulse_bit_Ns=0.01)
    np.testing.assert_allclose(spec.min_on_time_s, 0.005)


def test_pwpf_duty_cycle_and_period_match_the_closed_form():
    """Constant command r: the filter runs exponentially between the trigger levels, toward
    Km (r - 1) while on and toward Km r while off, so (continuous time, exact)
    T_on = Tm ln((u_on - Km (r-1)) / (u_off - Km (r-1))), T_off = Tm ln((Km r - u_off) /
    (Km r - u_on)); duty T_on / (T_on + T_off). The code's mid-hysteresis approximation
    r - (u_on + u_off) / (2 Km) is within 0.005 of it here."""
    mod = PWPFModulator()
    Km, Tm, on, off = mod.Km, mod.Tm, mod.u_on, mod.u_off
    dt = 2e-4
    for r in (0.3, 0.6, 0.8):
        T_on = Tm * np.log((on - Km * (r - 1)) / (off - Km * (r - 1)))
        T_off = Tm * np.log((Km * r - off) / (Km * r - on))
        y = mod.simulate(np.full(100000, r), dt)
        rises = np.flatnonzero(np.diff(y) > 0)
        assert len(rises) > 100  # pulses, not a steady on
        period = (rises[-1] - rises[5]) * dt / (len(rises) - 6)
        duty = y[rises[5]:rises[-1]].mean()  # whole pulse periods only
        assert period == pytest.approx(T_on + T_off, abs=4 * dt)  # each switch lags <= dt
        assert duty == pytest.approx(T_on / (T_on + T_off), abs=0.003)
        assert abs(T_on / (T_on + T_off) - (r - (on + off) / (2 * Km))) < 0.005
    # dead zone: the filter settles at Km r < u_on and never fires
    assert mod.simulate(np.full(20000, 0.9 * on / Km), 1e-3).sum() == 0
    with pytest.raises(SpecError):
        PWPFModulator(u_on=0.1, u_off=0.2)


def test_firing_arc_efficiency_by_integration():
    F, R, w = 2.0, 0.7, 3.0
    for phi in (0.1, 0.5, np.pi / 2, 2.0):
        # torque about the mean direction integrated over the arc, dt = dphi / w
        Ic = quad(lambda p: F * R * np.cos(p) / w, -phi, phi)[0]
        IF = 2 * F * phi / w
        assert firing_arc_efficiency(phi) == pytest.approx(Ic / (R * IF), rel=1e-12)
        np.testing.assert_allclose(np.linalg.norm(spin_pulse_impulse(F, R, phi, w)), Ic)
    assert firing_arc_efficiency(np.pi) == pytest.approx(0.0, abs=1e-15)  # full spin: no net
    assert firing_arc_efficiency(np.pi / 2) == pytest.approx(2 / np.pi)
    assert firing_arc_efficiency(0.0) == 1.0


def test_ignition_delay_rotates_the_torque_not_its_size():
    F, R, phi, w, tau = 1.0, 1.0, 0.4, 2.0, 0.05
    a = spin_pulse_impulse(F, R, phi, w)
    b = spin_pulse_impulse(F, R, phi, w, ignition_delay_s=tau)
    assert np.linalg.norm(a) == pytest.approx(np.linalg.norm(b))
    ang = np.arctan2(b[1], b[0]) - np.arctan2(a[1], a[0])
    assert ang == pytest.approx(w * tau)
    # brute force: integrate the rotating torque over the delayed arc
    Ix = quad(lambda t: F * R * np.cos(w * t), -phi / w + tau, phi / w + tau)[0]
    Iy = quad(lambda t: F * R * np.sin(w * t), -phi / w + tau, phi / w + tau)[0]
    np.testing.assert_allclose(b, [Ix, Iy], rtol=1e-10)


def test_bad_call_inputs_refused():
    spec = couples12()
    with pytest.raises(NonFiniteError):
        spec.generalized_inverse([np.nan, 0.0, 0.0])
    with pytest.raises(DimensionError):
        spec.generalized_inverse([0.1, 0.0])
    for kw, field in [(dict(max_thrust_N=0.0), "max_thrust_N"),
                      (dict(min_on_time_s=-0.01), "min_on_time_s"),
                      (dict(period_s=0.0), "period_s")]:
        args = {**dict(thrust_N=[0.5], max_thrust_N=1.0, period_s=0.1), **kw}
        with pytest.raises(SpecError) as e:
            pwm_on_times(**args)
        assert e.value.field == field
    for kw, field in [(dict(force_N=np.nan), "force_N"), (dict(arm_m=-1.0), "arm_m"),
                      (dict(half_arc_rad=4.0), "half_arc_rad"),
                      (dict(ignition_delay_s=-0.1), "ignition_delay_s")]:
        args = {**dict(force_N=1.0, arm_m=0.5, half_arc_rad=0.3, spin_rate_rad_s=2.0), **kw}
        with pytest.raises(SpecError) as e:
            spin_pulse_impulse(**args)
        assert e.value.field == field

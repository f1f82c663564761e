"""The verification re-integrator (:func:`attopt.dynamics.integrators.simulate_zoh`, compiled
Dormand-Prince 5(4) steps) against an independent integrator (SUNDIALS CVODES through CasADi,
restarted per hold interval at tight tolerances) and on its edge cases."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from attopt.actuators.body_torque import BodyTorqueSpec, body_torque_part
from attopt.dynamics.integrators import simulate_zoh
from attopt.dynamics.plant import assemble_plant
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.errors import NonFiniteError


def _plant():
    J = np.array([[10.0, 0.3, -0.2], [0.3, 12.0, 0.1], [-0.2, 0.1, 8.0]])
    return assemble_plant(RigidBodySpec(J), [body_torque_part(BodyTorqueSpec(max_torque_Nm=1.0))])


def _cvodes(ode, x0, t_nodes, U):
    # the plant ODE is autonomous (its time argument is unused); each hold restarts CVODES
    x, u = ca.MX.sym("x", ode.size1_in(0)), ca.MX.sym("u", ode.size1_in(1))
    out = [np.asarray(x0, float)]
    for k in range(len(t_nodes) - 1):
        if t_nodes[k + 1] == t_nodes[k]:
            out.append(out[-1])
            continue
        F = ca.integrator("F", "cvodes", {"x": x, "p": u, "ode": ode(x, u, t_nodes[k])},
                          0.0, t_nodes[k + 1] - t_nodes[k],
                          {"abstol": 1e-14, "reltol": 1e-13, "max_num_steps": 100000})
        out.append(np.asarray(F(x0=out[-1], p=U[k])["xf"]).ravel())
    return np.array(out)


def test_matches_cvodes_with_switching_torques_and_zero_length_holds():
    plant = _plant()
    rng = np.random.default_rng(7)
    N = 60
    dt = rng.uniform(0.05, 2.0, N)
    dt[[5, 6, 30]] = 0.0                        # zero-length holds (a collapsed mesh interval)
    t = np.r_[0.0, np.cumsum(dt)]
    U = rng.uniform(-0.5, 0.5, (N, 3))
    x0 = np.r_[0.1, -0.2, 0.3, 0.0, 0.05, -0.02, 0.01]
    x0[:4] /= np.linalg.norm(x0[:4])
    X, t_fine, X_fine = simulate_zoh(plant.ode, x0, t, U, samples_per_interval=3)
    ref = _cvodes(plant.ode, x0, t, U)
    np.testing.assert_allclose(X, ref, atol=2e-9)
    live = int(np.sum(dt > 0))
    assert len(t_fine) == 1 + 3 * live and X_fine.shape == (1 + 3 * live, 7)
    assert np.all(np.diff(t_fine) > 0)
    np.testing.assert_array_equal(X[6], X[5])   # across the zero-length holds nothing moves
    # the node samples of the dense output are the node states
    ends = np.flatnonzero(np.isin(t_fine, t))
    np.testing.assert_array_equal(X_fine[ends], X[np.searchsorted(t, t_fine[ends], "right") - 1])


def test_long_holds_many_steps_per_sample():
    # 3 holds of 40 s, one sample each: hundreds of steps per sample (the per-sample
    # continuation path), still at the tolerance level against CVODES
    plant = _plant()
    t = np.array([0.0, 40.0, 80.0, 120.0])
    U = np.array([[0.01, -0.02, 0.0], [0.0, 0.0, 0.0], [-0.02, 0.01, 0.015]])
    x0 = np.r_[0, 0, 0, 1, 0.2, -0.1, 0.3]
    X, _, _ = simulate_zoh(plant.ode, x0, t, U, samples_per_interval=1)
    np.testing.assert_allclose(X, _cvodes(plant.ode, x0, t, U), atol=1e-8)


def test_refusals():
    plant = _plant()
    x0 = np.r_[0, 0, 0, 1, 0.2, -0.1, 0.3]
    with pytest.raises(NonFiniteError):
        simulate_zoh(plant.ode, np.r_[0, 0, 0, np.nan, 0, 0, 0], [0, 1], np.zeros((1, 3)))
    with pytest.raises(NonFiniteError, match="steps"):
        simulate_zoh(plant.ode, x0, [0, 100.0], np.zeros((1, 3)), max_steps=50)
    with pytest.raises(NonFiniteError, match="non-decreasing"):
        simulate_zoh(plant.ode, x0, [0, 2.0, 1.0], np.zeros((2, 3)))
    with pytest.raises(NonFiniteError):         # a non-finite input
        simulate_zoh(plant.ode, x0, [0, 1.0], np.full((1, 3), np.inf))
    X, t_fine, X_fine = simulate_zoh(plant.ode, x0, [0.0], np.zeros((0, 3)))
    assert X.shape == (1, 7) and len(t_fine) == 1


def test_verification_tolerance_is_relative_to_each_limit():
    # rate_limited.yaml: |omega_i| <= 1 deg/s. Spinning about the principal x axis at the limit
    # + 5e-6 rad/s (zero torque: the rate is constant, closed form): 5e-6 rad/s is below the
    # former absolute 1e-5 but 2.9e-4 of the limit, so the check must fail; 2e-8 rad/s over
    # (1.1e-6 of the limit) passes
    from attopt.mpc.slew.verify import verify_trajectory
    from attopt.problem.loader import load_problem
    from pathlib import Path
    p = load_problem(Path(__file__).resolve().parents[1] / "problems" / "rate_limited.yaml")
    plant = p.plant()
    wmax = float(np.min(p.rate_limit.max_rad_s))
    t = np.linspace(0.0, 10.0, 11)
    U = np.zeros((10, plant.n_u))
    for over, ok in ((5e-6, False), (2e-8, True)):
        x0 = np.zeros(plant.n_x)
        x0[plant.x_layout["q_BN"]] = [0, 0, 0, 1]
        x0[plant.x_layout["omega_B"]] = [wmax + over, 0, 0]
        X, _, _ = simulate_zoh(plant.ode, x0, t, U, samples_per_interval=1)
        q_f = X[-1, plant.x_layout["q_BN"]]
        v = verify_trajectory(p, plant, t, X, U, q_f=q_f, tolerance=1e-5)
        assert v.violations["rate_limit"] == pytest.approx(over, rel=1e-6)
        assert v.relative_violations["rate_limit"] == pytest.approx(over / wmax, rel=1e-6)
        assert v.limits["rate_limit"] == pytest.approx(wmax)
        assert v.tolerances["rate_limit"] == pytest.approx(1e-5 * wmax)
        assert (v.max_relative_violation <= v.tolerance) is ok
        assert v.final_rate_error_relative == pytest.approx(1.0)  # ends spinning, wants rest
        assert not v.passed


@pytest.mark.parametrize("t_nodes, U, kw, field", [
    ([0.0, 2.0, 1.0], np.zeros((2, 1)), {}, "t_nodes"),
    ([0.0, np.nan, 2.0], np.zeros((2, 1)), {}, "t_nodes"),
    ([0.0, 1.0, 2.0], np.zeros(3), {}, "U"),
    ([0.0, 1.0, 2.0], np.zeros((2, 1)), {"samples_per_interval": 0}, "samples_per_interval"),
    ([0.0, 1.0, 2.0], np.zeros((2, 1)), {"rtol": -1.0}, "rtol"),
])
def test_simulate_zoh_bad_inputs_name_the_argument(t_nodes, U, kw, field):
    import casadi as ca

    from attopt.dynamics.integrators import simulate_zoh
    from attopt.errors import SpecError
    x, u, t = ca.SX.sym("x", 2), ca.SX.sym("u"), ca.SX.sym("t")
    ode = ca.Function("ode", [x, u, t], [ca.vertcat(x[1], u)])
    with pytest.raises(SpecError) as e:
        simulate_zoh(ode, [0.0, 0.0], t_nodes, U, **kw)
    assert e.value.field == field


def test_solution_constraint_margins_are_the_verifications_own_per_axis_figures():
    """Solution.constraints() reports the verification's relative margin (smallest margin /
    bound per axis), so a rate limit that is tight on a large-limit axis is not hidden by
    dividing by the smallest axis limit; the shipped rate-limited slew."""
    from attopt.mpc.slew.solution import BINDING_RELATIVE_MARGIN
    from pathlib import Path

    from attopt.mpc.slew import solve
    from attopt.problem.loader import load_problem
    root = Path(__file__).resolve().parents[1]
    p = load_problem(root / "problems" / "rate_limited.yaml")
    sol = solve(p)
    c = sol.constraints()["rate_limit"]
    v = sol.verification
    assert c["relative_margin"] == v.relative_margins["rate_limit"]
    assert c["margin"] == v.margins["rate_limit"] and c["limit"] == v.limits["rate_limit"]
    assert ("rate_limit" in sol.binding_constraints()) == (
        c["relative_margin"] < BINDING_RELATIVE_MARGIN)

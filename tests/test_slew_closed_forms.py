"""Minimum-time slews with a torque-norm bound against their closed form (issue 11, items 1, 3).

For an inertially spherical body, J = c I, the Euler equations reduce to J w' = tau (no
gyroscopic torque), and with an isotropic bound |tau| <= tau_max the rate norm obeys
| d|w|/dt | <= alpha = tau_max / c. The rotation angle phi(t) still to go to the target changes at
most as fast as |w|, so any slew of angle theta that starts at rest and ends with the rate w_f
along the slew axis needs

    integral_0^T |w| dt >= theta,  |w|(0) = 0,  |w|(T) = w_f,  | d|w|/dt | <= alpha.

The largest integral for a given T is the triangle profile (accelerate at alpha to a peak w_p,
decelerate at alpha to w_f), whose area is (2 w_p^2 - w_f^2) / (2 alpha). Setting it to theta
gives w_p = sqrt(alpha theta + w_f^2 / 2) and the lower bound

    T* = (2 w_p - w_f) / alpha,                      valid while w_f^2 <= 2 alpha theta,

which the single-axis bang-bang rotation about the eigenaxis attains: it is the minimum time.
Reversing time turns a rest-to-rate slew into a rate-to-rest one of the same angle (initial rate
w_0 along the axis), with the same T*. The example of the issue: c = 2 kg m^2, tau_max = 1 N m,
60 deg, 0.3 rad/s: T* = 2.41621956 s, which the solver missed by 4e-5 (relative) before, with a
final time that rose from one nested refinement round to the next.
"""
import numpy as np
import pytest

from attopt.actuators.body_torque import BodyTorqueSpec, body_torque_part
from attopt.errors import SpecError
from attopt.mpc.slew import solve
from attopt.mpc.slew.refine import plan_refinement
from attopt.problem.loader import problem_from_dict


def rest_to_rate_time(c, tau_max, theta, w):
    """Closed-form minimum time (s), see the module docstring."""
    alpha = tau_max / c
    assert w**2 <= 2 * alpha * theta
    return (2 * np.sqrt(alpha * theta + w**2 / 2) - w) / alpha


def _problem(axis, angle_deg, w0, wf, c=2.0, tau=1.0, box=None):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    act = {"type": "body_torque", "max_norm_Nm": tau}
    if box is not None:
        act["max_torque_Nm"] = box
    d = {"name": "norm_bound", "spacecraft": {"inertia_kg_m2": [c, c, c]}, "actuators": [act],
         "initial": {"attitude": {"quaternion": [0, 0, 0, 1]}, "rate_rad_s": (w0 * a).tolist()},
         "final": {"attitude": {"axis": a.tolist(), "angle_deg": angle_deg},
                   "rate_rad_s": (wf * a).tolist()},
         "objective": {"type": "minimum_time"}}
    return problem_from_dict(d, "norm_bound.yaml")


def test_closed_form_reference_values():
    """The formula itself: w_f = 0 gives the rest-to-rest 2 sqrt(theta / alpha)."""
    assert rest_to_rate_time(2.0, 1.0, np.pi / 3, 0.0) == pytest.approx(2 * np.sqrt(np.pi / 1.5))
    assert rest_to_rate_time(2.0, 1.0, np.pi / 3, 0.3) == pytest.approx(2.416219556, abs=1e-9)


@pytest.mark.parametrize("axis, w0, wf, box", [
    ([0, 0, 1], 0.0, 0.3, None),      # the case: rest to 0.3 rad/s, norm bound only
    ([1, 1, 1], 0.3, 0.0, None),      # rate to rest, slew axis off every body axis
    ([0, 0, 1], 0.0, 0.3, 10.0),      # a loose per-axis bound beside the norm bound
])
def test_norm_bounded_slew_meets_closed_form(axis, w0, wf, box):
    s = solve(_problem(axis, 60.0, w0, wf, box=box))
    exact = rest_to_rate_time(2.0, 1.0, np.radians(60.0), 0.3)
    assert s.success
    assert s.final_time_s == pytest.approx(exact, rel=5e-7)
    ref = s.stats["refinement"]
    hist = ref["final_time_history_s"]
    # nested grids: each accepted round's t_f is no worse than the previous one
    assert all(b <= a * (1 + 1e-8) for a, b in zip(hist, hist[1:]))
    assert all(r["status"] == "Solve_Succeeded" for r in ref["rounds"] if r["accepted"])
    summ = s.summary()
    assert summ["optimality"]["optimal"] is True
    assert summ["discretisation"]["error_estimate"] is not None
    # the torque norm bound holds and binds (bang-bang along the axis)
    tn = np.linalg.norm(s.u["tau_B"], axis=1)
    assert np.max(tn) <= 1.0 + 1e-9 and np.median(tn) > 1.0 - 1e-6


def test_norm_only_actuator_spec():
    spec = BodyTorqueSpec(max_norm_Nm=0.5)
    assert spec.max_torque_Nm is None
    np.testing.assert_array_equal(spec.box_Nm, [0.5, 0.5, 0.5])
    part = body_torque_part(spec)
    assert [c.name for c in part.constraints] == ["torque_norm_sq"]
    both = BodyTorqueSpec(max_torque_Nm=(1.0, 0.2, 1.0), max_norm_Nm=0.5)
    np.testing.assert_array_equal(both.box_Nm, [0.5, 0.2, 0.5])
    with pytest.raises(SpecError) as err:
        BodyTorqueSpec()
    assert err.value.field == "max_torque_Nm"
    with pytest.raises(SpecError) as err:
        BodyTorqueSpec(max_norm_Nm=float("nan"))
    assert err.value.field == "max_norm_Nm"


def test_refinement_plan_puts_a_node_on_the_switch_and_keeps_old_nodes():
    """A bang-bang input 1 -> -1 switching at 0.3 of interval 5 of a uniform 10-interval grid
    holds the mean 0.3 * 1 + 0.7 * (-1) = -0.4 there; the plan cuts interval 5 at 0.3."""
    N = 10
    U = np.where(np.arange(N) < 5, 1.0, -1.0)[:, None]
    U[5] = -0.4
    frac = np.full(N, 0.1)
    plan = plan_refinement(U, frac, np.array([-1.0]), np.array([1.0]))
    old = np.concatenate([[0.0], np.cumsum(frac)])
    new = np.concatenate([[0.0], np.cumsum(plan.fractions)])
    assert np.all(np.min(np.abs(new[None, :] - old[:, None]), axis=1) < 1e-12)  # nested
    assert np.min(np.abs(new - 0.53)) < 1e-12  # a node exactly at the switch
    assert plan.unresolved == 1 and not plan.chattering
    # once the switch is on a node, there is nothing left to refine
    U2 = np.where(np.arange(N) < 5, 1.0, -1.0)[:, None]
    assert plan_refinement(U2, frac, np.array([-1.0]), np.array([1.0])).unresolved == 0


def test_minimum_energy_3d_extrapolation_converges_with_the_grid():
    """The shipped three-axis minimum-energy slew has no closed form: its reported
    (extrapolated) objective at the default N = 100 must agree with the one at N = 300 to 1e-6,
    while the discrete objectives differ by 1e-4 (order 2 confirmed on each grid)."""
    import dataclasses
    from pathlib import Path

    from attopt.problem.loader import load_problem
    p = load_problem(Path(__file__).resolve().parents[1] / "problems" / "min_energy_smallsat.yaml")
    s100 = solve(p)
    s300 = solve(dataclasses.replace(p, solver=dataclasses.replace(p.solver, intervals=300)))
    d100, d300 = s100.stats["discretisation"], s300.stats["discretisation"]
    assert d100["extrapolated"] and d300["extrapolated"]
    assert abs(d100["observed_order"] - 2) < 0.05 and abs(d300["observed_order"] - 2) < 0.05
    assert d100["objective_discrete"] / d300["objective_discrete"] - 1 > 5e-5
    assert s100.objective == pytest.approx(s300.objective, rel=1e-6)

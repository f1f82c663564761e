"""NMPC failure handling (issue 7 item 3): every failure path forced for real, the applied input
always finite and inside the box, fallbacks flagged and counted; bad state input is an error."""
import dataclasses

import casadi as ca
import numpy as np
import pytest

from attopt.dynamics.integrators import rk4_step_function
from attopt.dynamics.plant import ExternalTorque, assemble_plant
from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.mpc.nmpc import (AttitudeReference, Fallback, NMPC, NMPCSolver, NMPCSpec,
                             NMPCWeights, PointingReference, StepStatus)
from attopt.mpc.nmpc.b2 import b2_plant, b2_spec, b2_target

X0 = np.r_[0, 0, 0, 1.0, np.zeros(7)]


def _small(**kw):
    return dataclasses.replace(b2_spec(), horizon_intervals=8, **kw)


def _nan_after(t_bad):
    """B2 plant plus an external torque that is NaN after t_bad (sqrt of a negative number)."""
    base = b2_plant()
    q, w, t = ca.SX.sym("q", 4), ca.SX.sym("w", 3), ca.SX.sym("t")
    fn = ca.Function("bad", [q, w, t], [ca.vertcat(1e-6 * ca.sqrt(t_bad - t), 0, 0)])
    return assemble_plant(base.body, base.parts, [ExternalTorque("bad", fn)])


def _in_box(u):
    return np.all(np.isfinite(u)) and np.all(np.abs(u) <= 0.1 + 1e-12)


def test_nan_from_model_shifted_plan_then_safe_law():
    """NaN in the prediction model once the horizon reaches t > 3 s: the RTI uses the last
    plan for max_shifted_steps steps, then the rate-damping law; all flagged and counted."""
    plant = _nan_after(3.0 + 8 * 0.5)  # first steps' horizons stay below the NaN region
    spec = _small(fallback=dataclasses.replace(b2_spec().fallback, max_shifted_steps=3))
    ctl = NMPC(plant, spec, AttitudeReference(b2_target()))
    sim = rk4_step_function(b2_plant().ode, 10)
    x = X0.copy()
    res = []
    for k in range(12):
        r = ctl.step(0.5 * k, x)
        assert _in_box(r.u)
        res.append(r)
        x = np.asarray(sim(x, r.u, 0.5 * k, 0.5)).ravel()
    kinds = [r.fallback for r in res]
    first_bad = next(i for i, r in enumerate(res) if not r.ok)
    assert first_bad >= 1
    assert res[first_bad].status is StepStatus.NONFINITE
    assert kinds[first_bad:first_bad + 3] == [Fallback.SHIFTED_PLAN] * 3
    assert all(k is Fallback.SAFE_LAW for k in kinds[first_bad + 3:])
    # the shifted plan is the previous plan's next input, exactly
    prev = res[first_bad - 1]
    np.testing.assert_allclose(res[first_bad].u, np.clip(prev.u_pred[1], -0.1, 0.1))
    assert ctl.n_fallbacks == len(res) - first_bad
    assert ctl.n_shifted == 3 and ctl.n_safe == len(res) - first_bad - 3


def test_infeasible_qp_goes_to_safe_law_that_damps_rates():
    """A hard rate limit far below the initial rate cannot hold at node 1: infeasible QP; with no
    plan yet, the safe law, which lowers |omega| and stays within the torque box."""
    spec = _small(max_rate_rad_s=0.001)
    plant = b2_plant()
    ctl = NMPC(plant, spec, AttitudeReference(b2_target()))
    x = X0.copy()
    x[4:7] = [0.05, -0.04, 0.03]
    r = ctl.step(0.0, x)
    assert r.status is StepStatus.QP_FAILED and r.fallback is Fallback.SAFE_LAW
    assert _in_box(r.u)
    assert np.max(np.abs(r.u)) == pytest.approx(0.1)  # scaled to the box, direction kept
    xn = np.asarray(rk4_step_function(plant.ode, 10)(x, r.u, 0.0, 0.5)).ravel()
    assert np.linalg.norm(xn[4:7]) < np.linalg.norm(x[4:7])
    # body torque -A u points against omega: omega . (-A u) < 0
    A = plant.parts[0].dynamics(x[:4], x[4:7], x[7:], r.u, 0)[0]
    assert float(np.asarray(A).ravel() @ x[4:7]) < 0
    assert ctl.n_failures == 1 and ctl.n_safe == 1


@pytest.mark.parametrize("solver", [NMPCSolver.SQP_GAUSS_NEWTON, NMPCSolver.IPOPT,
                                    NMPCSolver.SQP_EXACT, NMPCSolver.SQPMETHOD_GAUSS_NEWTON])
def test_iteration_cap_falls_back(solver):
    ctl = NMPC(b2_plant(), _small(solver=solver, max_iterations=1, tolerance=1e-12),
               AttitudeReference(b2_target()))
    r = ctl.step(0.0, X0)
    assert r.status is StepStatus.MAX_ITERATIONS
    assert r.fallback is Fallback.SAFE_LAW  # no plan yet
    assert _in_box(r.u) and ctl.n_fallbacks == 1


def test_qp_iteration_cap_falls_back_to_safe_law_without_plan():
    ctl = NMPC(b2_plant(), _small(qp_max_iterations=1), AttitudeReference(b2_target()))
    r0 = ctl.step(0.0, X0)  # saturated start: needs many active-set iterations
    assert r0.status is StepStatus.QP_FAILED and r0.fallback is Fallback.SAFE_LAW


def test_infeasible_after_a_good_step_uses_shifted_plan():
    """A rate kick beyond a hard rate limit makes the next QP infeasible: the input is the
    previous plan's next one, and the predicted trajectory the plan shifted by one node."""
    ctl = NMPC(b2_plant(), _small(max_rate_rad_s=0.05), AttitudeReference(b2_target()))
    good = ctl.step(0.0, X0)
    assert good.ok
    x1 = good.x_pred[1].copy()
    x1[4:7] += [0.2, 0.0, 0.0]
    r1 = ctl.step(0.5, x1)
    assert r1.fallback is Fallback.SHIFTED_PLAN and r1.status is StepStatus.QP_FAILED
    np.testing.assert_allclose(r1.u, good.u_pred[1])
    np.testing.assert_allclose(r1.x_pred[:-1], good.x_pred[1:])


def test_bad_state_input_is_a_named_error():
    ctl = NMPC(b2_plant(), _small(), AttitudeReference(b2_target()))
    with pytest.raises(NonFiniteError, match="omega_B"):
        ctl.step(0.0, np.r_[0, 0, 0, 1.0, np.nan, 0, 0, np.zeros(4)])
    with pytest.raises(DimensionError) as e:
        ctl.step(0.0, np.zeros(10))
    assert e.value.field == "x"
    with pytest.raises(SpecError) as e:
        ctl.step(0.0, np.r_[0, 0, 0, 1.1, np.zeros(7)])
    assert e.value.field == "x.q_BN"
    with pytest.raises(SpecError) as e:
        ctl.step(float("nan"), X0)
    assert e.value.field == "t_s"
    with pytest.raises(DimensionError):
        ctl.step(0.0, "abc")
    # a quaternion within the tolerance is normalised and accepted
    r = ctl.step(0.0, np.r_[0, 0, 0, 1.0005, np.zeros(7)])
    assert r.ok and ctl.n_failures == 0


def test_spec_errors_name_the_field():
    from attopt.mpc.nmpc import KeepOutCone, NMPCSpec, NMPCWeights
    with pytest.raises(SpecError) as e:
        NMPCSpec(horizon_intervals=0)
    assert e.value.field == "horizon_intervals"
    with pytest.raises(SpecError) as e:
        NMPCSpec(dt_s=-1)
    assert e.value.field == "dt_s"
    with pytest.raises(SpecError) as e:
        NMPCWeights(attitude=-1)
    assert e.value.field == "weights.attitude"
    with pytest.raises(SpecError) as e:
        NMPCSpec(solver="fast")
    assert e.value.field == "solver"
    with pytest.raises(SpecError):
        KeepOutCone((0, 0, 1), (1, 0, 0), 3.2)
    with pytest.raises(SpecError) as e:
        NMPC(b2_plant(), _small(weights=NMPCWeights(states={"h_x": 1.0})),
             AttitudeReference(b2_target()))
    assert e.value.field == "weights.states.h_x"
    with pytest.raises(SpecError) as e:
        NMPC(b2_plant(), _small(cmg_min_singularity=0.1), AttitudeReference(b2_target()))
    assert e.value.field == "cmg_min_singularity"


@pytest.mark.parametrize("make, field", [
    (lambda: NMPCSpec.from_dict({"constraints": {"max_rate_deg_s": [1.0, 2.0]}}),
     "constraints.max_rate_deg_s"),
    (lambda: NMPCSpec.from_dict({"constraints": {"max_rate_deg_s": -1.0}}),
     "constraints.max_rate_deg_s"),
    (lambda: NMPCSpec(max_rate_rad_s="abc"), "max_rate_rad_s"),
    (lambda: NMPCWeights(states={"h_w": "x"}), "weights.states.h_w"),
    (lambda: NMPCWeights(states=[1, 2]), "weights.states"),
    (lambda: NMPCSpec.from_dict({"constraints": {"keep_out": [
        {"boresight_B": [0, 0, 0], "direction_N": [1, 0, 0], "half_angle_deg": 10}]}}),
     "constraints.keep_out[0].boresight_B"),
    (lambda: NMPCSpec.from_dict({"constraints": {"keep_out": [
        {"boresight_B": [0, 0, 1], "direction_N": [1, 0, 0], "half_angle_deg": 170,
         "margin_deg": 20}]}}), "constraints.keep_out[0].half_angle_deg"),
    (lambda: PointingReference([1, 0, 0], lambda t: np.tile([0, 0, 1.0], (np.size(t), 1)),
                               rate_step_s=0.0), "rate_step_s"),
    (lambda: PointingReference([1, 0, 0], lambda t: np.tile([0, 0, 1.0], (np.size(t), 1)),
                               secondary_B=[np.nan, 0, 1]), "secondary_B"),
    (lambda: AttitudeReference(b2_target(), actuator_states={"h_w": "abc"}),
     "actuator_states.h_w"),
    (lambda: NMPC(b2_plant(), b2_spec(horizon_intervals=4),
                  AttitudeReference(b2_target(), actuator_states={"h_w": [1, 2]})),
     "actuator_states.h_w"),
])
def test_bad_spec_and_reference_inputs_name_the_field(make, field):
    """Malformed inputs are SpecErrors naming the key the user wrote, never a numpy error or
    a NaN reference later on."""
    with pytest.raises(SpecError) as e:
        make()
    assert field in str(e.value), str(e.value)

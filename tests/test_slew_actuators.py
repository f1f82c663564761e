"""Slews with real actuators (issue 3 item 6): physics of the optimised trajectories."""
import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from attopt.actuators.thrusters import G0
from attopt.dynamics.quaternion import quat_rotate_to_body
from attopt.errors import InfeasibleError, SpecError
from attopt.mpc.slew import solve
from attopt.problem.loader import load_problem, problem_from_dict

ROOT = Path(__file__).resolve().parents[1]


def _load(name, **solver):
    p = load_problem(ROOT / "problems" / f"{name}.yaml")
    return dataclasses.replace(p, solver=dataclasses.replace(p.solver, **solver)) if solver else p


def _momentum_N(sol):
    plant = sol.problem.plant()
    return np.array([np.asarray(plant.momentum(x)[1]).ravel() for x in sol.verification.X_fine])


def test_wheel_slew_conserves_total_momentum_and_respects_limits():
    p = _load("rw_pyramid_min_time", intervals=40, multistart=2)
    sol = solve(p)
    assert sol.success
    H = _momentum_N(sol)  # body + wheels, inertial frame; no external torque, starts at zero
    assert np.max(np.abs(H)) < 1e-9
    hw = sol.verification.x_fine["h_w"]
    assert np.max(np.abs(hw)) <= 0.5 + 1e-6
    assert np.max(np.abs(sol.u["tau_w"])) <= 0.1 + 1e-9
    # the momentum limit binds: with it lifted the same slew is faster, and the limited one
    # touches |h_w| = 0.5 N m s
    import yaml
    d = yaml.safe_load((ROOT / "problems" / "rw_pyramid_min_time.yaml").read_text())
    d["actuators"][0]["max_momentum_Nms"] = 50.0
    d["solver"].update(intervals=40, multistart=2)
    free = solve(problem_from_dict(d, "free.yaml"))
    assert free.final_time_s < 0.95 * sol.final_time_s
    assert np.max(np.abs(hw)) > 0.5 - 1e-4
    assert np.max(np.abs(free.verification.x_fine["h_w"])) > 0.6


def test_cmg_slew_stays_away_from_singularity():
    sol = solve(_load("cmg_pyramid_slew", intervals=40, multistart=2))
    assert sol.success
    plant = sol.problem.plant()
    c = next(c for c in plant.constraints if c.name == "cmg.singularity")
    g = [float(c.fn(x, np.zeros(plant.n_u), 0.0)) for x in sol.verification.X_fine]
    assert min(g) >= 0.2 - 1e-5  # on the dense trajectory, between the nodes too
    H = _momentum_N(sol)
    np.testing.assert_allclose(H, np.broadcast_to(H[0], H.shape), atol=1e-8)
    assert np.max(np.abs(sol.u["delta_dot"])) <= np.radians(30) + 1e-9


def test_thruster_propellant_matches_bang_off_bang():
    """Fixed-time rest-to-rest slew about a principal axis with a torque bound: the minimum
    propellant profile fires for t_a at each end with theta = (tau t_a / J)(T - t_a)."""
    sol = solve(_load("thruster_min_propellant"))
    J, tau, T, th = 60.0, 2 * 0.5 * 1.0, 60.0, np.pi / 2
    ta = (T - np.sqrt(T**2 - 4 * th * J / tau)) / 2
    m = 2 * (2 * 1.0 * ta) / (220 * G0)  # two thrusters of a couple, two firings
    assert sol.success
    # the extrapolated objective (discrete N=100: 8.6e-4 above the closed form)
    assert sol.objective == pytest.approx(m, rel=1e-4)
    assert np.min(sol.u["F"]) >= -1e-9 and np.max(sol.u["F"]) <= 1.0 + 1e-9


def test_magnetorquer_torque_is_normal_to_the_field():
    sol = solve(_load("magnetorquer_slow_slew", intervals=50))
    assert sol.success and sol.verification.final_attitude_error_rad < 1e-6
    p = sol.problem
    from attopt.environment.magnetic_field import TiltedDipole
    r, _ = p.environment.orbit.state(sol.t[:-1])
    B_B = quat_rotate_to_body(sol.x["q_BN"][:-1], TiltedDipole().field_N(r, sol.t[:-1]))
    tq = np.cross(sol.u["m"], B_B)
    assert np.max(np.abs(np.sum(tq * B_B, axis=1))) < 1e-18
    assert np.max(np.abs(sol.u["m"])) <= 0.2 + 1e-9


BASE = yaml.safe_load((ROOT / "problems" / "rw_pyramid_min_time.yaml").read_text())


def _err(mod):
    d = copy.deepcopy(BASE)
    mod(d)
    with pytest.raises(SpecError) as info:
        problem_from_dict(d, "rw.yaml")
    return info.value


def test_failed_wheel_still_solves_and_two_failures_are_refused():
    d = copy.deepcopy(BASE)
    d["actuators"][0]["failed"] = [0]
    d["initial"]["wheel_momentum_Nms"] = [0, 0, 0]
    p = problem_from_dict(d, "rw.yaml")
    assert p.plant().x_layout["h_w"] == slice(7, 10)
    d["actuators"][0]["failed"] = [0, 1]
    d["initial"]["wheel_momentum_Nms"] = [0, 0]
    with pytest.raises(InfeasibleError, match="actuators"):
        problem_from_dict(d, "rw.yaml")


@pytest.mark.parametrize("mod, fragments", [
    (lambda d: d["initial"].update(wheel_momentum_Nms=[0, 0, 0]),
     ["initial.wheel_momentum_Nms", "4 components"]),
    (lambda d: d["initial"].update(wheel_momentum_Nms=[0, 0, 0, 3.0]),
     ["initial.wheel_momentum_Nms", "outside its bounds"]),
    (lambda d: d["initial"].update(gimbal_angles_deg=[0, 0, 0, 0]),
     ["initial.gimbal_angles", "no actuator state 'delta'"]),
    (lambda d: d.update(actuators=[{"type": "cmg", "preset": "pyramid4", "rotor_momentum_Nms": 5,
                                    "max_gimbal_rate_deg_s": 30}],
                        initial={"attitude": {"quaternion": [0, 0, 0, 1]},
                                 "gimbal_angles_deg": [90, 90, 90, 90]}),
     ["initial.gimbal_angles", "singular"]),
    (lambda d: d.update(actuators=[{"type": "cmg", "preset": "pyramid4", "rotor_momentum_Nms": 5,
                                    "max_gimbal_rate_deg_s": 30, "min_singularity": 0.2}],
                        initial={"attitude": {"quaternion": [0, 0, 0, 1]},
                                 "gimbal_angles_deg": [85, 85, 85, 85]}),
     ["initial", "'cmg.singularity' is violated at the initial state"]),
    (lambda d: d["actuators"][0].update(max_momentum_Nms=-1),
     ["actuators[0]", "max_momentum_Nms"]),
    (lambda d: d["actuators"][0].update(preset=None, axes_B=[[1, 0, 0], [0, 0, 0],
                                                             [0, 0, 1]]),
     ["actuators[0]", "axes_B"]),
    (lambda d: d["actuators"][0].update(preset=None, axes_B=[[1, 0, 0], [0, 1, 0]]),
     ["actuators[0]", "axes_B"]),
    (lambda d: d["actuators"][0].update(pyramid_elevation_deg=95),
     ["actuators[0].pyramid_elevation_deg", "(0, pi/2)"]),
    (lambda d: d["actuators"][0].update(spin_inertia_kg_m2=[1, 2]),
     ["actuators[0].spin_inertia_kg_m2", "4 values"]),
    (lambda d: d["actuators"][0].update(presets="pyramid4"),
     ["did you mean 'preset'"]),
    (lambda d: d["actuators"].append(dict(d["actuators"][0])),
     ["actuators[1]", "single set"]),
    (lambda d: d["actuators"].append({"type": "magnetorquers", "max_dipole_Am2": 1.0}),
     ["actuators[1]", "orbit"]),
])
def test_bad_actuator_specs(mod, fragments):
    err = _err(mod)
    for f in fragments:
        assert f in str(err), f"{f!r} not in {str(err)!r}"

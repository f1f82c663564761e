"""The slew solver against closed forms, published optima and independent transcriptions."""
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from attopt.dynamics.quaternion import quat_angle, quat_error, quat_rotate_to_inertial
from attopt.errors import SolverFailed
from attopt.mpc.slew import solve
from attopt.problem.examples import (BAI_JUNKINS_180_TF, BILIMORIA_WIE_180_TF, bilimoria_wie_180,
                                     single_axis, single_axis_energy,
                                     single_axis_rate_limited_time, single_axis_time)
from attopt.problem.loader import load_problem
from attopt.problem.spec import (Attitude, BoundaryCondition, Method, Objective, ObjectiveKind)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def b1a():
    return solve(bilimoria_wie_180())


def test_b1a_reaches_published_optimum_not_eigenaxis(b1a):
    """Bai & Junkins (2009) report 3.2431 (5 switches), improving on Bilimoria & Wie's 3.2438;
    the eigenaxis manoeuvre takes 2 sqrt(pi) = 3.5449. We require the 4-digit published value
    to within 1e-4 (we obtain 3.24308, i.e. 3.2431 to the published digits)."""
    assert b1a.success
    assert b1a.final_time_s == pytest.approx(BAI_JUNKINS_180_TF, abs=1e-4)
    assert b1a.final_time_s < BILIMORIA_WIE_180_TF
    assert b1a.final_time_s < 0.92 * 2 * np.sqrt(np.pi)
    # the eigenaxis start converged to the eigenaxis stationary point: multistart mattered
    eig = next(r for r in b1a.stats["multistart"] if r["guess"] == "eigenaxis")
    assert eig["final_time_s"] == pytest.approx(2 * np.sqrt(np.pi), rel=1e-4)


def test_b1a_refined_bang_bang_converges(b1a):
    ref = b1a.stats["refinement"]
    assert ref["method"] == "switching_time_optimisation"
    assert len(ref["switch_times_s"]) == 5
    # the direct N=100 solution is above the refined optimum by O(h) only
    assert 0 <= ref["final_time_direct_s"] - b1a.final_time_s < b1a.final_time_s / 100
    # every input at a bound (bang-bang), end conditions met by the re-integration
    assert np.allclose(np.abs(b1a.u["tau_B"]), 1.0, atol=1e-9)
    assert b1a.verification.integration_defect < 1e-7
    assert b1a.verification.final_attitude_error_rad < 1e-7
    assert b1a.verification.final_rate_error_rad_s < 1e-7


def test_b1a_solution_is_a_true_rotation_to_target(b1a):
    q = b1a.verification.x_fine["q_BN"]
    assert np.max(np.abs(np.linalg.norm(q, axis=1) - 1)) < 1e-8
    target = bilimoria_wie_180().final.attitude.q_BN
    assert quat_angle(quat_error(target, q[-1])) < 1e-7


def test_summary_states_optimum_multistart_and_discretisation(b1a):
    """B1a has two optima among the starts: the eigenaxis stationary point 2 sqrt(pi) (where
    the eigenaxis start stays) and the published 3.2431 (every perturbed start)."""
    s = b1a.summary()
    ms = s["multistart_summary"]
    assert ms["starts"] == 6 and ms["converged"] == 6 and ms["reached_best"] == 5
    assert len(ms["distinct_optima"]) == 2
    assert ms["distinct_optima"][1] == pytest.approx(2 * np.sqrt(np.pi), rel=1e-3)
    assert ms["relative_spread"] == pytest.approx(2 * np.sqrt(np.pi) / ms["distinct_optima"][0]
                                                  - 1, rel=1e-3)
    assert "best of 6 starts" in ms["statement"]
    assert s["optimality"]["optimal"] is True
    # switching times optimised exactly: only the RK4 arc error remains
    assert s["discretisation"]["error_estimate"] < 1e-7


def test_eigenaxis_time_closed_form():
    p = single_axis(J_axis=2.0, u_max=0.5, angle_rad=np.pi / 2)
    s = solve(p)
    assert s.final_time_s == pytest.approx(single_axis_time(2.0, 0.5, np.pi / 2), rel=1e-6)


def test_rate_limited_bang_coast_bang_closed_form():
    p = single_axis(J_axis=2.0, u_max=0.5, angle_rad=np.pi / 2, rate_max=0.4)
    s = solve(p)
    exact = single_axis_rate_limited_time(2.0, 0.5, np.pi / 2, 0.4)
    # the switches (onto and off the rate limit) fall between nodes: the direct t_f is
    # 1.2e-3 s too long on 60 intervals; local refinement around them converges to the
    # closed form (never below it)
    ref = s.stats["refinement"]
    assert ref["method"] == "local_mesh_refinement"
    assert ref["final_time_history_s"][0] - exact > 1e-3
    assert exact - 1e-7 <= s.final_time_s < exact + 1e-5
    assert np.max(np.abs(s.verification.x_fine["omega_B"][:, 2])) <= 0.4 + 1e-5


@pytest.mark.parametrize("method", [Method.MULTIPLE_SHOOTING, Method.COLLOCATION])
def test_minimum_energy_closed_form_and_convergence(method):
    J, th, T = 2.0, np.pi / 2, 6.0
    obj = Objective(ObjectiveKind.MINIMUM_ENERGY, final_time_s=T)
    exact = single_axis_energy(J, th, T)
    s50 = solve(single_axis(J, 5.0, th, objective=obj, intervals=50, method=method))
    s100 = solve(single_axis(J, 5.0, th, objective=obj, intervals=100, method=method))
    e50 = s50.stats["discretisation"]["objective_discrete"]
    e100 = s100.stats["discretisation"]["objective_discrete"]
    # piecewise-constant torque: the discrete optimum converges at second order
    assert abs(e100 - exact) / exact < 2e-4
    assert (e50 - exact) / (e100 - exact) == pytest.approx(4.0, rel=0.05)
    # ... and the reported objective, extrapolated from N and N/2, is the continuous optimum
    assert s100.objective == pytest.approx(exact, rel=1e-6)
    assert s50.objective == pytest.approx(exact, rel=1e-6)
    # the error estimate of the discrete objective is its actual error (to 5 %); that of the
    # reported objective bounds its actual error
    d = s100.stats["discretisation"]
    assert d["discrete_error_estimate"] == pytest.approx(e100 - exact, rel=0.05)
    assert abs(s100.objective - exact) <= d["error_estimate"] < 1e-5 * exact


def test_shooting_and_collocation_agree():
    p = load_problem(ROOT / "problems" / "min_energy_smallsat.yaml")
    p = dataclasses.replace(p, solver=dataclasses.replace(p.solver, intervals=60, multistart=1))
    ms = solve(p)
    co = solve(dataclasses.replace(p, solver=dataclasses.replace(p.solver,
                                                                 method=Method.COLLOCATION)))
    assert ms.objective == pytest.approx(co.objective, rel=1e-6)
    np.testing.assert_allclose(ms.u["tau_B"], co.u["tau_B"], atol=1e-6 * 0.05)
    np.testing.assert_allclose(ms.x["omega_B"], co.x["omega_B"], atol=1e-8)


def test_b1b_asymmetric_refinement_consistent():
    p = load_problem(ROOT / "problems" / "b1b_asymmetric_150.yaml")
    s = solve(p)
    ref = s.stats["refinement"]
    eig = 2 * np.sqrt(np.radians(150) * 5621 / 50)
    assert s.success and ref["method"] == "switching_time_optimisation"
    assert s.final_time_s < 0.9 * eig  # well below the eigenaxis manoeuvre
    assert 0 <= ref["final_time_direct_s"] - s.final_time_s < s.final_time_s / 200
    # collocation on the same grid finds the same optimum to the grid accuracy
    co = solve(dataclasses.replace(p, solver=dataclasses.replace(
        p.solver, method=Method.COLLOCATION, refine=False, multistart=3)))
    assert co.final_time_s == pytest.approx(ref["final_time_direct_s"], rel=2e-3)


def test_keep_out_cone_holds_between_nodes_and_forces_detour():
    p = load_problem(ROOT / "problems" / "keep_out_sun.yaml")
    p = dataclasses.replace(p, solver=dataclasses.replace(p.solver, intervals=50, multistart=3))
    s = solve(p)
    cone = p.cones[0]
    q = s.verification.x_fine["q_BN"]
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    b = quat_rotate_to_inertial(q, cone.boresight_B)
    ang = np.arccos(np.clip(b @ cone.direction_N, -1, 1))
    assert np.min(ang) >= cone.half_angle_rad - 1e-5  # on the dense re-integrated path
    # the unconstrained optimum would cross the cone
    free = solve(dataclasses.replace(p, cones=()))
    qf = free.verification.x_fine["q_BN"]
    bf = quat_rotate_to_inertial(qf / np.linalg.norm(qf, axis=1, keepdims=True),
                                 cone.boresight_B)
    assert np.min(np.arccos(np.clip(bf @ cone.direction_N, -1, 1))) < cone.half_angle_rad
    assert s.final_time_s > free.final_time_s


def test_double_cover_short_way():
    p = single_axis(angle_rad=np.pi / 2)
    minus = dataclasses.replace(p, initial=BoundaryCondition.rest(Attitude(np.array(
        [0, 0, 0, -1.0]))))
    assert solve(minus).final_time_s == pytest.approx(solve(p).final_time_s, rel=1e-9)


def test_weighted_objective_between_extremes():
    p = single_axis(angle_rad=np.pi / 2)
    tmin = solve(p).final_time_s
    w = dataclasses.replace(p, objective=Objective(ObjectiveKind.WEIGHTED, time_weight=1.0,
                                                   energy_weight=1.0))
    s = solve(w)
    assert s.success and s.final_time_s > tmin  # trading time for energy lengthens the slew
    energy = float(np.sum(np.sum(s.u["tau_B"] ** 2, 1) * np.diff(s.t)))
    assert s.objective == pytest.approx(s.final_time_s + energy, rel=1e-6)


def test_infeasible_time_bound_raises_with_status():
    p = single_axis()
    p = dataclasses.replace(p, objective=Objective(ObjectiveKind.MINIMUM_TIME,
                                                   max_final_time_s=1.0))
    with pytest.raises(SolverFailed) as info:
        solve(p)
    assert info.value.status and "Succeeded" not in info.value.status


def test_cli_solve_writes_results(tmp_path):
    out = tmp_path / "res"
    r = subprocess.run([sys.executable, "-m", "attopt", "solve",
                        str(ROOT / "problems" / "min_energy_smallsat.yaml"), "--out", str(out),
                        "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    for key in ("status", "objective", "final_time_s", "max_constraint_violation",
                "integration_defect", "solve_time_s", "iterations", "solver"):
        assert key in summary
    assert summary["verified"] and summary["final_time_s"] == 120.0
    names = {f.name for f in out.iterdir()}
    assert {"summary.json", "trajectory.csv", "trajectory.npz", "inputs.csv", "attitude.png",
            "rates.png", "inputs.png", "sky.png"} <= names
    assert json.loads((out / "summary.json").read_text())["objective"] == summary["objective"]


def test_cli_solver_failure_exit_code(tmp_path):
    import yaml
    d = yaml.safe_load((ROOT / "problems" / "b1a_symmetric_180.yaml").read_text())
    d["objective"]["max_final_time_s"] = 1.0
    d["solver"]["multistart"] = 1
    f = tmp_path / "tight.yaml"
    f.write_text(yaml.safe_dump(d))
    r = subprocess.run([sys.executable, "-m", "attopt", "solve", str(f), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1
    assert "solver status" in r.stderr and "Traceback" not in r.stderr


def test_refined_final_time_is_independent_of_the_grid(b1a):
    """The direct t_f depends on the grid (O(h)); the switching-time refined one must not."""
    coarse = solve(bilimoria_wie_180(intervals=60, multistart=5))
    assert coarse.stats["refinement"]["method"] == "switching_time_optimisation"
    direct_gap = abs(coarse.stats["refinement"]["final_time_direct_s"]
                     - b1a.stats["refinement"]["final_time_direct_s"])
    assert direct_gap > 1e-5
    assert coarse.final_time_s == pytest.approx(b1a.final_time_s, abs=1e-8)


def test_keep_in_cone_binds_between_published_and_eigenaxis_times(b1a):
    """Keep z_B within 30 deg of +z_N during the B1a slew: the unconstrained optimum tilts z_B
    by about 47 deg, the eigenaxis manoeuvre not at all, so the constrained optimum lies between
    the two and the cone holds on the dense re-integrated path."""
    from attopt.problem.spec import Cone, ConeKind
    p = bilimoria_wie_180(intervals=60, multistart=5)
    cone = Cone("z_up", ConeKind.KEEP_IN, [0, 0, 1], [0, 0, 1], np.radians(30))
    s = solve(dataclasses.replace(p, cones=(cone,)))
    q = s.verification.x_fine["q_BN"]
    assert np.min(cone.margin_rad(q / np.linalg.norm(q, axis=1, keepdims=True))) >= -1e-5
    tilt = np.max(-cone.margin_rad(b1a.verification.x_fine["q_BN"]) + cone.half_angle_rad)
    assert tilt > np.radians(40)  # the free optimum would leave the cone
    assert b1a.final_time_s < s.final_time_s < 2 * np.sqrt(np.pi)

"""Solution.outcome: an enum for what the solve achieved, with IPOPT's status as its detail."""
import dataclasses

import pytest

from attopt.errors import SolverFailed
from attopt.mpc.slew import SolveOutcome, solve
from attopt.problem import Objective, ObjectiveKind
from attopt.problem.examples import single_axis, single_axis_time


def test_solved_slew_is_optimal_and_says_so_in_the_summary():
    p = single_axis(intervals=30)
    sol = solve(p)
    # the closed-form bang-bang time pins that this really is the optimum
    assert sol.final_time_s == pytest.approx(single_axis_time(2.0, 0.5, 1.5707963267948966),
                                             rel=1e-6)
    assert sol.outcome is SolveOutcome.OPTIMAL
    assert sol.summary()["outcome"] == "optimal" and sol.status == "Solve_Succeeded"


def test_infeasible_slew_is_failed_with_the_optimiser_status_as_detail():
    p = dataclasses.replace(single_axis(intervals=30),
                            objective=Objective(ObjectiveKind.MINIMUM_TIME, max_final_time_s=1.0))
    with pytest.raises(SolverFailed) as info:
        solve(p)
    sol = info.value.solution
    assert sol is not None and sol.outcome is SolveOutcome.FAILED
    assert sol.summary()["outcome"] == "failed" and "Succeeded" not in sol.status

"""attopt: CasADi toolkit for spacecraft attitude manoeuvres.

The flat API (imported lazily, so ``import attopt`` stays cheap)::

    import attopt
    p = attopt.load_problem("problems/b1a_symmetric_180.yaml")   # validated SlewProblem
    sol = attopt.solve(p)                                         # raises SolverFailed, ...
    sol.save("results/b1a")                                       # CSV/NPZ/JSON/PNG

    sc = attopt.load_scenario("problems/estimation_leo_slew.yaml")
    run = attopt.run_scenario(sc)
    run.save("results/leo")

    sim = attopt.load_any_scenario("problems/sim_rw_slew_pd.yaml")   # closed loop
    run = attopt.simulate(sim)                    # attopt.simulation.run.save_run(run, dir)

Subpackages
-----------
dynamics     quaternion/MRP algebra (numpy and CasADi twins), rigid body with internal
             momentum, plant assembly, external torques, integrators
environment  orbits, Earth magnetic field, Sun and Earth directions, star catalogue
actuators    body torque, reaction wheels, CMGs, magnetorquers, thrusters (+ PWM/PWPF)
sensors      Sun sensors, horizon/Earth sensors, magnetometer, star tracker, gyros, GPS attitude
estimation   TRIAD, QUEST, q-method, SVD (Wahba), MEKF, analytic steady states
mpc          slew optimal control (``mpc.slew``), QP allocation (``mpc.allocation``),
             nonlinear MPC (``mpc.nmpc``)
problem      validated slew problem specifications and the YAML loader
scenario     estimation and closed-loop scenario files: schema, loader, estimation run, output
simulation   closed-loop simulation: truth, hardware, controllers, navigation, the loop
campaign     Monte Carlo campaigns: dispersions, seeds, local/dask runners, statistics
codegen      C code generation of the symbolic models, allocator, QP solver and MEKF
plots        slew, estimation and all-sky plots, animations
io           the one writer of output folders (atomic folders, JSON, named CSV columns, NPZ)
errors       the exception tree (SpecError, DimensionError, NonFiniteError, SolverFailed, ...)
cli          the ``attopt`` command (check, solve, estimate, simulate, campaign, codegen)

Conventions (frames, scalar-last quaternion, signs, SI units) are in ``docs/conventions.md``
and :mod:`attopt.dynamics`.
"""
from __future__ import annotations

import importlib
import logging

__version__ = "0.1.0"

logging.getLogger("attopt").addHandler(logging.NullHandler())

_EXPORTS = {
    # loading and validating input files
    "load_problem": "attopt.problem.loader:load_problem",
    "problem_from_dict": "attopt.problem.loader:problem_from_dict",
    "load_scenario": "attopt.scenario.loader:load_scenario",
    "load_any_scenario": "attopt.scenario.loader:load_any_scenario",
    "check_file": "attopt.cli.check:check_file",
    # solving and running
    "solve": "attopt.mpc.slew.solve:solve",
    "run_scenario": "attopt.scenario.run:run_scenario",
    "simulate": "attopt.simulation.run:simulate",
    "load_campaign": "attopt.campaign.spec:load_campaign",
    "run_campaign": "attopt.campaign.engine:execute",
    # result and specification types
    "SlewProblem": "attopt.problem.spec:SlewProblem",
    "Attitude": "attopt.problem.spec:Attitude",
    "BoundaryCondition": "attopt.problem.spec:BoundaryCondition",
    "Objective": "attopt.problem.spec:Objective",
    "ObjectiveKind": "attopt.problem.spec:ObjectiveKind",
    "Cone": "attopt.problem.spec:Cone",
    "ConeKind": "attopt.problem.spec:ConeKind",
    "RateLimit": "attopt.problem.spec:RateLimit",
    "SolverOptions": "attopt.problem.spec:SolverOptions",
    "Method": "attopt.problem.spec:Method",
    "RigidBodySpec": "attopt.dynamics.rigid_body:RigidBodySpec",
    "BodyTorqueSpec": "attopt.actuators.body_torque:BodyTorqueSpec",
    "WheelArraySpec": "attopt.actuators.wheels:WheelArraySpec",
    "CMGArraySpec": "attopt.actuators.cmg:CMGArraySpec",
    "ThrusterArraySpec": "attopt.actuators.thrusters:ThrusterArraySpec",
    "MagnetorquerArraySpec": "attopt.actuators.magnetorquers:MagnetorquerArraySpec",
    "Solution": "attopt.mpc.slew.solution:Solution",
    "Verification": "attopt.mpc.slew.verify:Verification",
    "Scenario": "attopt.scenario.loader:Scenario",
    "EstimationRun": "attopt.scenario.run:EstimationRun",
    "SimulationScenario": "attopt.simulation.build:SimulationScenario",
    "SimulationRun": "attopt.simulation.loop:SimulationRun",
    "Campaign": "attopt.campaign.spec:Campaign",
    "CampaignResult": "attopt.campaign.results:CampaignResult",
    # errors
    "AttoptError": "attopt.errors:AttoptError",
    "SpecError": "attopt.errors:SpecError",
    "DimensionError": "attopt.errors:DimensionError",
    "InfeasibleError": "attopt.errors:InfeasibleError",
    "NonFiniteError": "attopt.errors:NonFiniteError",
    "SolverFailed": "attopt.errors:SolverFailed",
    "VerificationFailed": "attopt.errors:VerificationFailed",
}

SUBPACKAGES = ("dynamics", "environment", "actuators", "sensors", "estimation", "mpc",
               "problem", "scenario", "simulation", "campaign", "codegen", "plots", "io",
               "errors", "cli")
"""The subpackages and modules listed in this docstring (importable as ``attopt.<name>``)."""

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name):
    """Lazy access to the flat API (:data:`_EXPORTS`) and the subpackages."""
    target = _EXPORTS.get(name)
    if target is not None:
        mod, _, attr = target.partition(":")
        value = getattr(importlib.import_module(mod), attr)
        globals()[name] = value
        return value
    if name in SUBPACKAGES:
        return importlib.import_module(f"attopt.{name}")
    raise AttributeError(f"module 'attopt' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_EXPORTS, *SUBPACKAGES])

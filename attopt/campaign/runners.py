"""What one run of each campaign kind computes: the drawn document in, summary figures and
(short) time histories out. How a run works inside belongs to the layers below; this module only
calls their public entry points.

Kinds and their figures (units in the names):

``slew`` / ``resolve`` (default)
    :func:`attopt.mpc.slew.solve` on every drawn problem: ``final_time_s``, ``objective``,
    ``eigenaxis_time_s`` (closed form for the drawn problem), ``final_time_over_eigenaxis``,
    ``integration_defect``, ``max_relative_constraint_violation`` (each violation over its
    limit: one maximum over mixed units would mean nothing), ``final_attitude_error_deg``,
    ``final_rate_error_deg_s``, ``max_rate_deg_s``, ``iterations``, ``solver_wall_s``; histories
    ``attitude_error_deg`` (angle to the target attitude) and ``rate_deg_s`` (|omega|).
``slew`` / ``open_loop``
    The nominal problem is solved once (:func:`prepare`); its piecewise-constant inputs are
    flown open loop on every drawn plant (CVODES, :func:`attopt.dynamics.integrators.simulate_zoh`):
    ``final_attitude_error_deg``, ``final_rate_deg_s``, ``max_rate_deg_s``; same histories.
``slew`` / ``eigenaxis``
    No solve: the closed-form rest-to-rest eigenaxis time of the drawn problem
    (:func:`attopt.mpc.slew.guess.eigenaxis_time`), ``eigenaxis_time_s``. Microseconds a run.
``estimate``
    :func:`attopt.scenario.run.run_scenario`: ``att_err_rms_arcsec`` (RSS of the per-axis RMS
    after ``settle_s``), ``att_err_rms_{x,y,z}_arcsec``, ``att_err_max_arcsec`` (largest
    per-axis error after settle), ``att_err_final_arcsec``, ``bias_err_final_deg_h``,
    ``within_3sigma_fraction`` (worst axis); histories ``att_err_arcsec`` (norm) and
    ``sigma3_arcsec`` (3 x RSS filter sigma).
``simulate``
    :func:`attopt.simulation.run.simulate` on the drawn closed-loop scenario:
    ``pointing_err_{rms,max}_deg`` (after ``settle_s``), ``pointing_err_final_deg``,
    ``settle_time_s`` (to the scenario's pointing requirement; NaN if it never settles),
    ``rate_{final,max}_deg_s``, ``est_err_{rms,max}_deg``, ``wheel_momentum_max_Nms``,
    ``effort_<input>_s`` per input block (the integral of sum_i (u_i / u_max_i)^2 dt, s: the
    time at full authority on one axis; blocks of different units are not summed),
    ``fallbacks`` (all controllers), ``fault_events`` (entries of the run's fault log); histories
    ``pointing_err_deg`` and ``est_err_deg``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from attopt.errors import SpecError

__all__ = ["Outcome", "evaluate", "prepare", "simulation_loader", "FIGURE_UNITS"]

RAD2DEG = 180.0 / math.pi
RAD2ARCSEC = 180.0 * 3600.0 / math.pi


@dataclass(frozen=True)
class Outcome:
    """Figures (name -> float) and histories (name -> 1-D array, ``t_s`` the time axis, s)."""

    figures: dict
    histories: dict | None = None


def _unit_of(name: str) -> str:
    """The unit of a run figure from its name's suffix (``_deg_s`` -> ``deg/s``, ``_s`` ->
    ``s``, ...; ``-`` when dimensionless)."""
    for suffix, unit in (("_deg_s", "deg/s"), ("_deg_h", "deg/h"), ("_arcsec", "arcsec"),
                         ("_deg", "deg"), ("_Nms", "N m s"), ("_Nm", "N m"), ("_s", "s"),
                         ("_fraction", "-")):
        if name.endswith(suffix):
            return unit
    return "-"


FIGURE_UNITS = _unit_of
"""Unit of a figure from its name (``final_time_s`` -> ``s``)."""


def _resample(t, columns: dict, n: int) -> dict:
    t = np.asarray(t, float)
    grid = np.linspace(t[0], t[-1], n) if t[-1] > t[0] else np.full(n, t[0])
    out = {"t_s": grid}
    for k, v in columns.items():
        out[k] = np.interp(grid, t, np.asarray(v, float))
    return out


# ---- slews ---------------------------------------------------------------------------------

def _problem(draw, source):
    from attopt.problem.loader import problem_from_dict
    return problem_from_dict(draw.document, source)


def _attitude_rate_histories(problem, t, X, layout, n):
    from attopt.dynamics.quaternion import quat_angle, quat_error
    q = X[:, layout["q_BN"]]
    w = X[:, layout["omega_B"]]
    err = quat_angle(quat_error(np.broadcast_to(problem.final.attitude.q_BN, q.shape), q))
    return _resample(t, {"attitude_error_deg": err * RAD2DEG,
                         "rate_deg_s": np.linalg.norm(w, axis=1) * RAD2DEG}, n)


def _slew_resolve(campaign, draw, source):
    from attopt.mpc.slew import solve
    from attopt.mpc.slew.guess import eigenaxis_time
    problem = _problem(draw, source)
    sol = solve(problem)
    s = sol.summary()
    v = sol.verification
    plant = problem.plant()
    ea = float(eigenaxis_time(problem))
    w = v.x_fine[:, plant.x_layout["omega_B"]]
    figures = {
        "final_time_s": float(sol.final_time_s), "objective": float(sol.objective),
        "eigenaxis_time_s": ea, "final_time_over_eigenaxis": float(sol.final_time_s) / ea,
        "integration_defect": float(v.integration_defect),
        "max_relative_constraint_violation": float(s["max_relative_constraint_violation"]),
        "final_attitude_error_deg": float(v.final_attitude_error_rad) * RAD2DEG,
        "final_rate_error_deg_s": float(v.final_rate_error_rad_s) * RAD2DEG,
        "max_rate_deg_s": float(np.max(np.linalg.norm(w, axis=1))) * RAD2DEG,
        "iterations": float(s["iterations"]), "solver_wall_s": float(s["solve_time_s"]),
    }
    hist = None
    if campaign.output.histories:
        hist = _attitude_rate_histories(problem, v.t_fine, v.x_fine, plant.x_layout,
                                        campaign.output.history_points)
    return Outcome(figures, hist)


@dataclass(frozen=True, eq=False)
class OpenLoopReference:
    """The nominal optimal slew flown open loop by every run: node times (s), inputs held on
    each interval (plant input layout), the nominal final time."""

    t_nodes: np.ndarray
    U: np.ndarray
    final_time_s: float
    n_u: int


def _slew_open_loop(campaign, draw, source):
    from attopt.dynamics.integrators import simulate_zoh
    from attopt.dynamics.quaternion import quat_angle, quat_error
    from attopt.mpc.slew.guess import initial_state
    ref = campaign.reference
    if not isinstance(ref, OpenLoopReference):
        raise SpecError("an open_loop slew campaign needs its nominal solution: call "
                        "attopt.campaign.runners.prepare(campaign) first", field="slew.mode")
    problem = _problem(draw, source)
    plant = problem.plant()
    if plant.n_u != ref.n_u:
        raise SpecError(f"the drawn problem has {plant.n_u} inputs, the nominal slew {ref.n_u}; "
                        "an open-loop campaign cannot change the actuator set", field="actuators")
    x0 = initial_state(problem, plant)
    X, t_fine, x_fine = simulate_zoh(plant.ode, x0, ref.t_nodes, ref.U, samples_per_interval=8)
    lay = plant.x_layout
    qf = X[-1, lay["q_BN"]]
    err = float(quat_angle(quat_error(problem.final.attitude.q_BN, qf)))
    w_f = X[-1, lay["omega_B"]] - problem.final.omega_B
    w = x_fine[:, lay["omega_B"]]
    figures = {"final_attitude_error_deg": err * RAD2DEG,
               "final_rate_deg_s": float(np.linalg.norm(w_f)) * RAD2DEG,
               "max_rate_deg_s": float(np.max(np.linalg.norm(w, axis=1))) * RAD2DEG}
    hist = None
    if campaign.output.histories:
        hist = _attitude_rate_histories(problem, t_fine, x_fine, lay,
                                        campaign.output.history_points)
    return Outcome(figures, hist)


def _slew_eigenaxis(campaign, draw, source):
    from attopt.mpc.slew.guess import eigenaxis_time
    problem = _problem(draw, source)
    return Outcome({"eigenaxis_time_s": float(eigenaxis_time(problem))})


# ---- estimation ----------------------------------------------------------------------------

def _estimate(campaign, draw, source):
    from attopt.scenario.loader import scenario_from_dict
    from attopt.scenario.output import summarise
    from attopt.scenario.run import run_scenario
    sc = scenario_from_dict(draw.document, source)
    run = run_scenario(sc)
    s = summarise(run)
    e = s["attitude_error"]
    rms = np.array([e["rms_rad"][a] for a in "xyz"])
    mx = np.array([e["max_abs_rad"][a] for a in "xyz"])
    fin = np.array([e["final_rad"][a] for a in "xyz"])
    b = s["gyro_bias"]["final_error_rad_s"]
    figures = {"att_err_rms_arcsec": float(np.linalg.norm(rms)) * RAD2ARCSEC,
               **{f"att_err_rms_{a}_arcsec": float(r) * RAD2ARCSEC for a, r in zip("xyz", rms)},
               "att_err_max_arcsec": float(np.max(mx)) * RAD2ARCSEC,
               "att_err_final_arcsec": float(np.linalg.norm(fin)) * RAD2ARCSEC,
               "bias_err_final_deg_h": float(np.linalg.norm([b[a] for a in "xyz"]))
               * RAD2ARCSEC,
               "within_3sigma_fraction": float(min(e["fraction_within_3sigma"].values()))}
    hist = None
    if campaign.output.histories:
        hist = _resample(run.t_s, {
            "att_err_arcsec": np.linalg.norm(run.err_B_rad, axis=1) * RAD2ARCSEC,
            "sigma3_arcsec": 3 * np.linalg.norm(run.sigma_B_rad, axis=1) * RAD2ARCSEC},
            campaign.output.history_points)
    return Outcome(figures, hist)


# ---- closed loop ---------------------------------------------------------------------------

def simulation_loader():
    """The closed-loop scenario loader ``f(doc, source)`` (a document with a ``controller``
    section; an estimation scenario is refused), or a SpecError when :mod:`attopt.simulation`
    is not available."""
    try:
        from attopt.scenario.loader import any_scenario_from_dict
        from attopt.simulation.build import SimulationScenario
    except ImportError as err:
        raise SpecError(f"kind: simulate needs attopt.simulation, which cannot be imported "
                        f"({err})", field="kind") from None

    def load(doc, source):
        sc = any_scenario_from_dict(doc, source)
        if not isinstance(sc, SimulationScenario):
            raise SpecError("the nominal file is an estimation scenario (no 'controller' "
                            "section); use kind: estimate", field="kind")
        return sc
    return load


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or d.get(k) is None:
            return math.nan
        d = d[k]
    return float(d)


def _simulate(campaign, draw, source):
    from attopt.simulation.run import simulate, summarise
    sc = simulation_loader()(draw.document, source)
    run = simulate(sc)
    s = summarise(run)
    pe, est = s["pointing_error"], s["estimation_error"]
    figures = {"pointing_err_rms_deg": _get(pe, "after_settle", "rms_deg"),
               "pointing_err_max_deg": _get(pe, "after_settle", "max_deg"),
               "pointing_err_final_deg": _get(pe, "final_deg"),
               "settle_time_s": _get(pe, "settle_time_s"),
               "rate_final_deg_s": _get(s, "rate", "final_deg_s"),
               "rate_max_deg_s": _get(s, "rate", "max_deg_s"),
               "est_err_rms_deg": _get(est, "after_settle", "rms_deg"),
               "est_err_max_deg": _get(est, "after_settle", "max_deg")}
    if "wheel_momentum" in s:
        figures["wheel_momentum_max_Nms"] = float(max(s["wheel_momentum"]["max_abs_Nms"]))
    # control effort per input block, normalised to its limits so that the unit is one (s:
    # the time at full authority on one axis); blocks of different units are never summed
    for name, a in s["actuator_effort"].items():
        lim = np.asarray(a["limit"], float)
        if lim.size and np.all(np.isfinite(lim)) and np.all(lim > 0):
            figures[f"effort_{name}_s"] = float(np.sum(np.asarray(a["integral_sq"]) / lim ** 2))
    fb = s["counters"].get("fallbacks", 0)
    figures["fallbacks"] = float(sum(fb.values()) if isinstance(fb, dict) else fb)
    figures["fault_events"] = float(len(s["faults"]))
    hist = None
    if campaign.output.histories:
        cols = {"pointing_err_deg": np.asarray(run.err_point_rad) * RAD2DEG}
        e = np.asarray(run.err_est_rad)
        if np.any(np.isfinite(e) & (e != 0)):
            cols["est_err_deg"] = e * RAD2DEG
        cols = {k: v for k, v in cols.items() if np.all(np.isfinite(v))}
        if cols:
            hist = _resample(run.t_s, cols, campaign.output.history_points)
    return Outcome(figures, hist)


_SLEW = {"resolve": _slew_resolve, "open_loop": _slew_open_loop, "eigenaxis": _slew_eigenaxis}


def evaluate(campaign, draw) -> Outcome:
    """Validate and evaluate one drawn run (raises what the layers below raise)."""
    source = f"{campaign.name} run {draw.index}"
    if campaign.kind == "slew":
        return _SLEW[campaign.slew_mode](campaign, draw, source)
    if campaign.kind == "estimate":
        return _estimate(campaign, draw, source)
    return _simulate(campaign, draw, source)


def prepare(campaign):
    """The campaign with the data every run shares (solved once, in the calling process): the
    nominal optimal slew of an ``open_loop`` campaign. Other campaigns come back unchanged."""
    if campaign.kind != "slew" or campaign.slew_mode != "open_loop" or isinstance(
            campaign.reference, OpenLoopReference):
        return campaign
    from attopt.mpc.slew import solve
    from attopt.problem.loader import problem_from_dict
    problem = problem_from_dict(campaign.nominal, campaign.nominal_source)
    sol = solve(problem)
    U = np.asarray(sol.U, float)
    ref = OpenLoopReference(np.asarray(sol.t, float), U, float(sol.final_time_s), U.shape[1])
    return replace(campaign, reference=ref)

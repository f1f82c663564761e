"""``solve(problem) -> Solution``: multi-start, refinement and verification of a slew.

Stages (all timings, wall ``time_s`` and CPU ``cpu_s``, in ``Solution.stats['stages']``):

1. **Multi-start** (free final time): ``multistart - 1`` structured perturbations of the
   eigenaxis guess and the eigenaxis guess itself (:mod:`attopt.mpc.slew.guess`) are solved on a
   coarse grid (20 intervals), each to at most ``MULTISTART_MAX_ITER`` IPOPT iterations, and
   once two have converged to at most 3 x their median (not less than ``MULTISTART_MIN_CAP``);
   the best converged one is kept. ``stats['multistart_summary']`` says which optimum that is
   relative to the candidates (best of k, how many reached it, distinct optima, spread).
2. **Fine solve** on the requested ``intervals`` from the best coarse solution (cold: carried
   multipliers were seen to steer IPOPT to another local optimum); a solve that ends only
   "acceptable" is repeated warm to optimality.
3. **Refinement** (minimum time): switching-time optimisation when the solution is bang-bang
   with no active path constraint (kept only if it verifies), else local mesh refinement
   (:func:`_local_mesh_refinement`): a node is inserted at each located input jump and the
   other intervals around it are split in three, re-solved warm from the previous multipliers;
   a round is accepted only at IPOPT's optimum and never with a higher t_f unless a
   between-node violation of the previous solution explains it; until every jump lies on a
   node, t_f changes by less than 1e-6 (relative), or 3 rounds.
   Minimum energy (fixed time): the objective is Richardson-extrapolated from ``N`` and ``N/2``
   intervals to the continuous optimum (:func:`_energy_extrapolation`).
4. **Between-node check**: the controls are re-integrated
   (:func:`attopt.dynamics.integrators.simulate_zoh`, tight tolerances); if a cone, rate or
   state constraint is violated between nodes it is tightened by 1.5 x the violation (plus a
   little) and the last grid re-solved warm, at most 3 times.
5. **Verification** of what is returned (:mod:`attopt.mpc.slew.verify`);
   ``stats['optimality']`` says whether it is optimal or only acceptable and
   ``stats['discretisation']`` the estimated discretisation error of the objective.

A failure raises :class:`~attopt.errors.SolverFailed` (optimiser) or
:class:`~attopt.errors.VerificationFailed` (re-integration or constraints), unless
``allow_failure=True``, which returns the unsuccessful :class:`Solution` with a warning.
The exception carries the evidence as ``err.solution`` (``None`` only when no candidate had
finite values): the best candidate found, with ``stats['failed_stage']`` and the multi-start
table; :meth:`Solution.save` writes it. Progress goes to the ``attopt.mpc.slew`` logger
(INFO: one line per optimiser run with its stage, multi-start k of n, refinement round, t_f and
elapsed time, and a closing line with the outcome).
"""
from __future__ import annotations

import logging
import time
import warnings

import numpy as np

from attopt.dynamics.integrators import simulate_zoh
from attopt.dynamics.quaternion import quat_error, quat_to_axis_angle
from attopt.errors import SolverFailed, VerificationFailed
from attopt.mpc.slew.guess import eigenaxis_time, initial_state, perturbed_guesses
from attopt.mpc.slew.nlp import build_nlp
from attopt.mpc.slew.refine import (detect_bang_bang, plan_refinement,
                                    switching_time_optimisation)
from attopt.mpc.slew.solution import Solution
from attopt.mpc.slew.verify import state_indices, verify_trajectory
from attopt.problem.spec import ObjectiveKind

__all__ = ["solve"]

_log = logging.getLogger("attopt.mpc.slew")  # progress: stage, start k of n, rounds, t_f

_OPTIMAL = "Solve_Succeeded"
_OK = (_OPTIMAL, "Solved_To_Acceptable_Level")
COARSE_INTERVALS = 20
MULTISTART_MAX_ITER = 150
MULTISTART_MIN_CAP = 60  # once two starts converged: cap = max(this, 3 x their median)
_MARGIN_FLOOR = {"keep": 1e-4}  # rad, extra tightening of a violated cone beyond 1.5 x  # a guess that needs more than this is not worth finishing


def _resample(T_old, X, U, N_new, T_new=None, frac_old=None, frac_new=None):
    """Resample node states (linear in normalised time) and piecewise-constant inputs (value at
    each new interval's midpoint) from one grid onto another (uniform unless fractions given)."""
    T_new = T_old if T_new is None else T_new
    N_old = len(U)
    s_old = _grid(N_old, frac_old)
    s_new = _grid(N_new, frac_new)
    Xn = np.stack([np.interp(s_new, s_old, X[:, i]) for i in range(X.shape[1])], 1)
    mid = 0.5 * (s_new[:-1] + s_new[1:])
    idx = np.clip(np.searchsorted(s_old, mid, side="right") - 1, 0, N_old - 1)
    return T_new, Xn, U[idx]


def _grid(N, frac=None):
    return np.linspace(0, 1, N + 1) if frac is None else np.concatenate([[0.0], np.cumsum(frac)])


class _Context:
    def __init__(self, problem):
        self.problem = problem
        self.plant = problem.plant()
        q0 = problem.initial.attitude.q_BN
        qf = np.array(problem.final.attitude.q_BN)
        self.q_f = qf if np.dot(q0, qf) >= 0 else -qf  # the short way round
        self.x0 = initial_state(problem, self.plant)
        self.x_final = np.full(self.plant.n_x, np.nan)  # imposed final actuator states
        for k, v in problem.final.actuator_states.items():
            self.x_final[self.plant.x_layout[k]] = v
        _, self.theta = quat_to_axis_angle(quat_error(q0, self.q_f))
        obj = problem.objective
        self.free_time = obj.kind is not ObjectiveKind.MINIMUM_ENERGY
        self.T_eig = eigenaxis_time(problem)
        self.T_ref = self.T_eig if self.free_time else obj.final_time_s
        self.w_scale = max(2 * float(self.theta) / self.T_ref,
                           float(np.max(np.abs(problem.initial.omega_B))),
                           float(np.max(np.abs(problem.final.omega_B))), 1e-6)
        self.p = np.concatenate([self.x0, self.q_f, problem.final.omega_B,
                                 [obj.final_time_s or 0.0]])
        self.stages = []
        self.iterations = 0
        self.t0 = time.perf_counter()
        self.failed_stage = None
        self.lam = None  # (nlp, lam_x, lam_g) of the last optimiser run

    def nlp(self, N, margins=None, max_iter=None, fractions=None, warm=False):
        t0 = time.perf_counter()
        ip = {"ipopt.max_iter": max_iter} if max_iter else {}
        if warm:  # started from a converged solution and its multipliers on a nearby grid
            ip.update(WARM_OPTIONS)
        nlp = build_nlp(self.problem, self.plant, N, T_scale=self.T_ref, w_scale=self.w_scale,
                        margins=margins, ipopt_options=ip, fractions=fractions)
        self.stages.append({"stage": f"build N={N}", "time_s": time.perf_counter() - t0})
        return nlp

    def run(self, nlp, T, X, U, label, lam=None):
        """Solve ``nlp`` from ``(T, X, U)`` (and multipliers ``lam = (lam_x, lam_g)`` of this
        grid when warm); the solution's multipliers are kept in ``self.lam`` with its NLP."""
        t0 = time.perf_counter()
        c0 = time.process_time()
        lbx, ubx = nlp.bounds_with_initial_state(self.x0, self.x_final)
        w0 = nlp.pack(T, X, U)
        kw = {} if lam is None else {"lam_x0": lam[0], "lam_g0": lam[1]}
        sol = nlp.solver(x0=w0, p=self.p, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg, **kw)
        self.lam = (nlp, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        st = nlp.solver.stats()
        status = st["return_status"]
        it = int(st["iter_count"])
        self.iterations += it
        T_opt, Xo, Uo, _ = nlp.unpack(sol["x"], T_fixed=self.problem.objective.final_time_s)
        # IPOPT relaxes bounds by ~1e-8 relative; actuators cannot exceed theirs, so clip (the
        # verification re-integrates the clipped inputs)
        Uo = np.clip(Uo, self.plant.u_layout.lower, self.plant.u_layout.upper)
        f = float(sol["f"])
        if self.problem.objective.kind is ObjectiveKind.MINIMUM_TIME:
            f = float(T_opt)
        elif self.problem.objective.kind is ObjectiveKind.WEIGHTED:
            f = f * nlp.sT  # the NLP minimises the weighted cost divided by the time scale
        self.stages.append({"stage": label, "status": status, "iterations": it,
                            "objective": f, "final_time_s": float(T_opt),
                            "time_s": time.perf_counter() - t0,
                            "cpu_s": time.process_time() - c0})
        _log.info("%s: %s, t_f %.9g s, %d iterations, %.2f s (elapsed %.1f s)", label, status,
                  T_opt, it, time.perf_counter() - t0, time.perf_counter() - self.t0)
        ok = status in _OK and np.all(np.isfinite(Xo)) and np.all(np.isfinite(Uo))
        return ok, status, float(T_opt), Xo, Uo, f

    def run_warm(self, N, fractions, T, X, U, label, margins=None):
        """Solve on ``N`` intervals (``fractions``) from ``(T, X, U)`` and the multipliers of the
        last solution (``self.lam``, carried over to the new grid); if that does not end at
        IPOPT's optimum, once more from a cold barrier. Returns ``run``'s tuple and the NLP."""
        prev = self.lam
        res = None
        for warm in ((True, False) if prev is not None else (False,)):
            nlp = self.nlp(N, margins, fractions=fractions, warm=warm)
            lam = nlp.map_multipliers(*prev) if warm else None
            res = self.run(nlp, T, X, U, label + ("" if warm else " (cold restart)"), lam=lam)
            if res[0] and res[1] == _OPTIMAL:
                break
        return (*res, nlp)

    def verify(self, t_nodes, X, U, samples=12):
        """:func:`verify_trajectory` of this problem; the last result is reused when asked
        again for the same trajectory (the re-integration is the costly part)."""
        key = (samples, np.asarray(t_nodes).tobytes(), np.asarray(X).tobytes(),
               np.asarray(U).tobytes())
        cached = getattr(self, "_last_verification", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        ver = self._verify(t_nodes, X, U, samples)
        self._last_verification = (key, ver)
        return ver

    def _verify(self, t_nodes, X, U, samples):
        return verify_trajectory(self.problem, self.plant, t_nodes, X, U, q_f=self.q_f,
                                 tolerance=self.problem.solver.verify_tolerance, samples=samples)


def solve(problem, *, allow_failure: bool = False) -> Solution:
    """Solve a :class:`~attopt.problem.spec.SlewProblem`; see the module docstring."""
    t_start = time.perf_counter()
    ctx = _Context(problem)
    opts = problem.solver
    N = opts.intervals
    obj = problem.objective

    # ---- 1. multi-start on a coarse grid --------------------------------------------------
    n_starts = opts.multistart if ctx.free_time else min(opts.multistart, 3)
    Nc = min(N, COARSE_INTERVALS) if n_starts > 1 else N
    cap = min(opts.max_iterations, MULTISTART_MAX_ITER)
    nlps_c = {cap: ctx.nlp(Nc, max_iter=cap)}
    table = []
    best = None
    failed = []  # unconverged but finite candidates: the evidence of a failed multi-start
    guesses = perturbed_guesses(problem, ctx.plant, Nc, n_starts, T=ctx.T_ref)
    guesses = guesses[1:] + guesses[:1]  # the eigenaxis guess last (the one most often stuck)
    used = []
    for k, g in enumerate(guesses):
        T0 = g.T if ctx.free_time else obj.final_time_s
        # a start needing far more iterations than the converged ones is not worth finishing
        cap_k = cap if len(used) < 2 else int(min(cap, max(MULTISTART_MIN_CAP,
                                                           3 * np.median(used))))
        if cap_k not in nlps_c:
            nlps_c[cap_k] = ctx.nlp(Nc, max_iter=cap_k)
        nlp_c = nlps_c[cap_k]
        ok, status, T, X, U, f = ctx.run(nlp_c, T0, g.X, g.U,
                                         f"start {k + 1} of {n_starts} ({g.label}) N={Nc}")
        if ok:
            used.append(ctx.stages[-1]["iterations"])
        table.append({"guess": g.label, "status": status, "objective": f,
                      "final_time_s": T, "iterations": ctx.stages[-1]["iterations"],
                      "max_iterations": cap_k})
        if ok and (best is None or f < best[3] - 1e-9):
            best = (T, X, U, f, ctx.lam)
        elif not ok and np.all(np.isfinite(X)) and np.all(np.isfinite(U)) and np.isfinite(T):
            failed.append((T, X, U, f, status))
    if best is None:
        statuses = ", ".join(sorted({r["status"] for r in table}))
        msg = f"no initial guess converged for '{problem.name}' ({len(table)} tried)"
        ctx.failed_stage = "multistart"
        if not failed:
            raise SolverFailed(msg, status=statuses)
        T, X, U, f, _ = min(failed, key=lambda c: _candidate_error(ctx, *c[:3]))
        return _finish(ctx, False, statuses, T, X, U, f, table, t_start, False, message=msg)
    T, X, U, f, ctx.lam = best
    ctx.coarse = (Nc, f)
    ctx.multistart_summary = _multistart_summary(table, f, n_starts, Nc, problem)
    _log.info("multi-start: %s", ctx.multistart_summary["statement"])

    # ---- 2. fine grid --------------------------------------------------------------------
    margins = {}
    nlp = nlp_c
    if Nc != N:
        T, X, U = _resample(T, X, U, N)
        # cold: multipliers carried over from the coarse grid can steer IPOPT to another
        # local optimum (seen on keep_out_sun), the coarse states and inputs do not
        nlp = ctx.nlp(N)
        ok, status, T, X, U, f = ctx.run(nlp, T, X, U, f"fine N={N}")
        if ok and status != _OPTIMAL:  # acceptable only: once more, warm, to optimality
            res = ctx.run_warm(N, None, T, X, U, f"fine N={N}, to optimality")
            if res[0] and res[1] == _OPTIMAL:
                ok, status, T, X, U, f, nlp = res
        if not ok:
            ctx.failed_stage = "fine grid"
            return _finish(ctx, False, status, T, X, U, f, table, t_start, allow_failure)
    else:
        status = next(s["status"] for s in reversed(ctx.stages) if "status" in s
                      and s["objective"] == f)
    # ---- 3. refinement (minimum time) ------------------------------------------------------
    t_nodes = np.linspace(0, T, N + 1)
    ctx.frac = None
    refinement = {"method": "none"}
    if opts.refine and obj.kind is ObjectiveKind.MINIMUM_TIME:
        refined = _refine(ctx, nlp, T, X, U, f)
        if refined is not None:
            t_nodes, X, U, f, refinement = refined
            T = float(t_nodes[-1])
            status = refinement.get("status", status)
    ctx.refinement = refinement
    if obj.kind is ObjectiveKind.MINIMUM_ENERGY:
        f = _energy_extrapolation(ctx, T, X, U, f)

    # ---- 4. between-node check of path constraints on the final uniform grid ------------
    between = [f"{c.kind.value}:{c.name}" for c in problem.cones]
    between += ["rate_limit"] if (problem.rate_limit is not None
                                  and problem.rate_limit.max_rad_s is not None) else []
    between += [c.name for c in ctx.plant.constraints if not c.needs_inputs]
    if between and refinement["method"] != "switching_time_optimisation":
        Nf = len(U)
        for attempt in range(3):
            ver = ctx.verify(t_nodes, X, U)
            viol = {k: ver.violations.get(k, 0.0) for k in between}
            rel = ver.relative_violations  # the tolerance is relative to each bound
            if max(rel.get(k, 0.0) for k in between) <= opts.verify_tolerance:
                break
            for k, v in viol.items():
                if rel.get(k, 0.0) > opts.verify_tolerance:
                    margins[k] = margins.get(k, 0.0) + 1.5 * v + _MARGIN_FLOOR.get(k[:4], 1e-6)
            ok, status, T, X, U, f, nlp = ctx.run_warm(
                Nf, ctx.frac, T, X, U, f"N={Nf}, constraints tightened "
                f"{ {k: float(f'{m:.3g}') for k, m in margins.items()} }", margins=margins)
            t_nodes = nlp.node_times(T)
            if not ok:
                ctx.failed_stage = "constraint tightening"
                return _finish(ctx, False, status, T, X, U, f, table, t_start, allow_failure)
        if margins:
            refinement = dict(refinement, tightening=dict(margins))
            ctx.refinement = refinement
    return _finish(ctx, True, status, T, X, U, f, table, t_start, allow_failure, t_nodes=t_nodes)


def _active_path_constraints(ctx, T, X, U):
    """Names of cone, rate and actuator-state constraints within 0.1 % of their bound at some
    node of the grid (the optimiser's node states: no re-integration needed for this test)."""
    problem = ctx.problem
    iq, iw, ia = state_indices(ctx.plant.x_layout)
    q = X[:, iq] / np.linalg.norm(X[:, iq], axis=1, keepdims=True)
    w = X[:, iw]
    active = [f"{c.kind.value}:{c.name}" for c in problem.cones
              if np.min(c.margin_rad(q)) < 1e-3 * c.half_angle_rad]
    rl = problem.rate_limit
    if rl is not None and rl.max_rad_s is not None and \
            np.min(rl.max_rad_s - np.abs(w)) < 1e-3 * float(np.min(rl.max_rad_s)):
        active.append("rate_limit")
    if rl is not None and rl.max_norm_rad_s is not None and \
            rl.max_norm_rad_s - np.max(np.linalg.norm(w, axis=1)) < 1e-3 * rl.max_norm_rad_s:
        active.append("rate_norm_limit")
    lo, up = ctx.plant.x_layout.lower[ia], ctx.plant.x_layout.upper[ia]
    span = np.where(np.isfinite(up - lo), up - lo, np.inf)
    if ia.size and np.any(np.isfinite(span)) and np.min(
            np.minimum(X[:, ia] - lo, up - X[:, ia]) / span) < 1e-3:
        active.append("actuator_state_bounds")
    return active


def _refine(ctx, nlp, T, X, U, f):
    """Switching-time optimisation if bang-bang with no active path constraint (kept only if it
    verifies), else one mesh doubling (verified by the caller)."""
    problem, plant = ctx.problem, ctx.plant
    N = len(U)
    bb = detect_bang_bang(T, U, plant.u_layout.lower, plant.u_layout.upper)
    only_boxes = not plant.constraints
    active = _active_path_constraints(ctx, T, X, U) if bb is not None and only_boxes else []
    if active:
        ctx.stages.append({"stage": "switching-time optimisation skipped: path constraints "
                                    f"active ({', '.join(active)})"})
    if bb is not None and only_boxes and not active:
        t0 = time.perf_counter()
        status, dur, Xa, it = switching_time_optimisation(
            plant, ctx.x0, ctx.q_f, problem.final.omega_B, bb)
        ctx.iterations += it
        ctx.stages.append({"stage": f"switching-time optimisation ({len(dur)} arcs)",
                           "status": status, "iterations": it, "final_time_s": float(dur.sum()),
                           "time_s": time.perf_counter() - t0})
        if status in _OK:
            # verify the arc solution itself (STO's RK4 states against CVODES)
            t_arcs = np.concatenate([[0.0], np.cumsum(dur)])
            ver = ctx.verify(t_arcs, Xa, bb.levels, samples=60)
            if ver.passed:
                # output grid: each non-empty arc split into sub-intervals, states re-integrated
                keep = dur > 1e-12
                levels, d_keep = bb.levels[keep], dur[keep]
                sub = max(2, int(np.ceil(N / len(d_keep))))
                t_nodes = np.concatenate([[0.0], np.cumsum(np.repeat(d_keep / sub, sub))])
                Ul = np.repeat(levels, sub, axis=0)
                Xl, _, _ = simulate_zoh(plant.ode, ctx.x0, t_nodes, Ul, samples_per_interval=1)
                ctx.sto_verification = ver
                return t_nodes, Xl, Ul, float(dur.sum()), {
                    "method": "switching_time_optimisation", "arcs": int(len(dur)),
                    "switch_times_s": np.cumsum(dur)[:-1].tolist(),
                    "final_time_direct_s": float(T),
                    "arc_integration_defect": float(ver.integration_defect),
                    "status": status,
                    "discretisation_error_estimate_s": _sto_error(ctx, bb, dur)}
            ctx.stages.append({"stage": "switching-time solution rejected by verification",
                               "max_constraint_violation": ver.max_constraint_violation,
                               "integration_defect": ver.integration_defect})
    return _local_mesh_refinement(ctx, T, X, U)


WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-6,
                "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_bound_frac": 1e-9,
                "ipopt.warm_start_slack_bound_push": 1e-9,
                "ipopt.warm_start_slack_bound_frac": 1e-9,
                "ipopt.warm_start_mult_bound_push": 1e-9}
LOCAL_REFINEMENT_ROUNDS = 3
LOCAL_REFINEMENT_RTOL = 1e-6
ACCEPT_RTOL = 1e-8  # a refined round may not end above the previous t_f by more than this
WARM_SEQUENCE = (True, False)


def _local_mesh_refinement(ctx, T, X, U):
    """Insert nodes at the input jumps, re-solve warm, repeat until t_f settles.

    Where the optimum is not bang-bang (active rate, momentum or cone constraints, norm-bounded
    torque), the direct t_f converges only as the discontinuities of the input come to lie on
    nodes: :func:`~attopt.mpc.slew.refine.plan_refinement` locates each jump inside its interval
    and cuts the interval there (nested grids). A round is **accepted** only if IPOPT solved it
    to optimality (``Solve_Succeeded``, not ``Solved_To_Acceptable_Level``) and its t_f is not
    above the previous round's (the previous solution is feasible on the finer grid, so the
    discrete optimum cannot rise, up to ``ACCEPT_RTOL`` for the changed RK4 steps); a round that
    fails either test is re-solved once from a cold barrier, and if it fails again refinement
    stops on the previous grid. Stops when every jump lies on a node, when t_f changes by less
    than ``LOCAL_REFINEMENT_RTOL`` (relative), or after ``LOCAL_REFINEMENT_ROUNDS``. Chattering
    solutions (jumps on more than half of the grid) are refined once uniformly instead.
    """
    plant = ctx.plant
    lo, up = plant.u_layout.lower, plant.u_layout.upper
    frac = np.full(len(U), 1.0 / len(U))
    history = [float(T)]
    rounds = []
    method = "local_mesh_refinement"
    settled = "round limit"
    for rnd in range(LOCAL_REFINEMENT_ROUNDS):
        plan = plan_refinement(U, frac, lo, up)
        if plan is None:
            settled = "no input jump" if rnd == 0 else "every input jump on a node"
            break
        if plan.unresolved == 0:
            settled = "every input jump on a node"
            break
        if plan.chattering:
            method = "mesh_doubling"
        new_frac = plan.fractions
        T1, X1, U1 = _resample(T, X, U, len(new_frac), frac_old=frac, frac_new=new_frac)
        label = f"mesh refinement {rnd + 1}: N={len(new_frac)}"
        accepted, why = False, ""
        prev = ctx.lam
        for warm in WARM_SEQUENCE:
            nlp = ctx.nlp(len(new_frac), fractions=new_frac, warm=warm)
            lam = nlp.map_multipliers(prev[0], prev[1], prev[2]) if warm else None
            ok, status, T2, X2, U2, f2 = ctx.run(nlp, T1, X1, U1,
                                                 label + ("" if warm else " (cold restart)"),
                                                 lam=lam)
            rose = T2 > history[-1] * (1 + ACCEPT_RTOL) and not _rise_explained(
                ctx, T, X, U, frac)
            rounds.append({"intervals": int(len(new_frac)), "final_time_s": float(T2),
                           "status": status, "warm": warm, "accepted": bool(
                               ok and status == _OPTIMAL and not rose)})
            if ok and status == _OPTIMAL and not rose:
                accepted = True
                break
            why = (f"t_f rose to {T2:.10g} s" if ok and rose else f"status {status}")
        if not accepted:
            settled = f"round {rnd + 1} rejected ({why}); previous grid kept"
            ctx.lam = prev
            ctx.stages.append({"stage": f"mesh refinement {rnd + 1} rejected: {why}"})
            _log.info("mesh refinement %d rejected: %s", rnd + 1, why)
            break
        T, X, U, frac = T2, X2, U2, new_frac
        history.append(float(T))
        if method == "mesh_doubling":
            settled = "chattering: one uniform doubling"
            break
        if abs(history[-1] - history[-2]) <= LOCAL_REFINEMENT_RTOL * history[-1]:
            settled = f"t_f changed by less than {LOCAL_REFINEMENT_RTOL:g} (relative)"
            break
    if len(history) == 1:
        ctx.stages.append({"stage": f"mesh refinement: nothing to refine ({settled})"})
        return None
    ctx.frac = frac
    t_nodes = T * np.concatenate([[0.0], np.cumsum(frac)])
    return t_nodes, X, U, float(T), {"method": method, "final_time_history_s": history,
                                     "status": _OPTIMAL, "rounds": rounds, "settled": settled,
                                     "intervals": int(len(U)),
                                     "min_interval_s": float(T * np.min(frac))}


def _between_node_constraints(ctx):
    """Names (as in :class:`Verification`) of the path constraints on states, which the grid
    enforces only at its nodes and RK4 substeps."""
    problem = ctx.problem
    names = [f"{c.kind.value}:{c.name}" for c in problem.cones]
    rl = problem.rate_limit
    names += ["rate_limit"] if (rl is not None and rl.max_rad_s is not None) else []
    names += ["rate_norm_limit"] if (rl is not None and rl.max_norm_rad_s is not None) else []
    names += [c.name for c in ctx.plant.constraints if not c.needs_inputs]
    ia = state_indices(ctx.plant.x_layout)[2]
    xl, xu = ctx.plant.x_layout.lower[ia], ctx.plant.x_layout.upper[ia]
    if np.any(np.isfinite(xl) | np.isfinite(xu)):
        names.append("actuator_state_bounds")
    return names


def _rise_explained(ctx, T, X, U, frac):
    """Whether a refined round may end above the previous t_f: only when the previous solution
    violates a state path constraint between its nodes (re-integrated), which the finer grid,
    enforcing it at more points, corrects. With input constraints only, the previous solution is
    feasible on the nested grid (up to the RK4 error) and t_f cannot rise."""
    names = _between_node_constraints(ctx)
    if not names:
        return False
    t_nodes = T * np.concatenate([[0.0], np.cumsum(frac)])
    ver = ctx.verify(t_nodes, X, U, samples=4)
    rel = ver.relative_violations
    return any(rel.get(k, 0.0) > ctx.problem.solver.verify_tolerance for k in names)


def _optimality(status) -> dict:
    """Whether the returned solution is an optimum to IPOPT's tolerance or only 'acceptable'."""
    if status == _OPTIMAL:
        return {"optimal": True, "status": status,
                "statement": "optimal (IPOPT Solve_Succeeded at solver.tolerance)"}
    if status == "Solved_To_Acceptable_Level":
        return {"optimal": False, "status": status,
                "statement": "only acceptable (IPOPT Solved_To_Acceptable_Level: stopped at "
                             "1000 x solver.tolerance, not at its optimum)"}
    return {"optimal": False, "status": status, "statement": f"not converged ({status})"}


def _multistart_summary(table, best_f, n_starts, Nc, problem) -> dict:
    """Which optimum was found relative to the multi-start candidates (coarse grid)."""
    conv = [r for r in table if r["status"] in _OK and np.isfinite(r["objective"])]
    vals = np.array([r["objective"] for r in conv])
    scale = max(abs(best_f), 1e-300)
    reach = int(np.sum(np.abs(vals - best_f) <= 1e-6 * scale)) if vals.size else 0
    distinct = []
    for v in np.sort(vals):
        if not distinct or abs(v - distinct[-1]) > 1e-6 * scale:
            distinct.append(float(v))
    best = next((r["guess"] for r in conv if abs(r["objective"] - best_f) <= 1e-6 * scale), None)
    spread = float((vals.max() - vals.min()) / scale) if vals.size else 0.0
    unit = "s" if problem.objective.kind is ObjectiveKind.MINIMUM_TIME else ""
    statement = (f"best of {n_starts} start{'s' if n_starts != 1 else ''} on {Nc} intervals "
                 f"(first reached by '{best}'; {reach} of {len(conv)} converged starts reached "
                 f"it; {len(distinct)} distinct local optima, spread {spread:.3g} relative)")
    return {"starts": int(n_starts), "converged": len(conv), "reached_best": reach,
            "best_guess": best, "best_objective_coarse": float(best_f),
            "distinct_optima": distinct, "relative_spread": spread, "objective_unit": unit,
            "statement": statement + "; the best local optimum found, not a proven global one"}


def _observed_order(levels):
    """Convergence order ``p`` from three ``(N, objective)`` levels, ``f_N = f* + C N^-p``."""
    (n1, f1), (n2, f2), (n3, f3) = sorted(levels)
    d1, d2 = f1 - f2, f2 - f3
    if d2 == 0 or d1 / d2 <= 0:
        return None
    r = d1 / d2

    def g(p):
        return (n1 ** -p - n2 ** -p) / (n2 ** -p - n3 ** -p) - r
    lo, hi = 0.05, 8.0
    if g(lo) * g(hi) > 0:
        return None
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(lo) * g(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


ENERGY_ORDER = 2.0
"""Convergence order of the minimum-energy objective with piecewise-constant inputs on a smooth
optimum (the single-axis closed form is ``E_N = E* N^2 / (N^2 - 1)``)."""


def _energy_extrapolation(ctx, T, X, U, f):
    """Richardson extrapolation of a fixed-time minimum-energy objective to the continuous
    optimum. The objective is also solved on ``N/2`` intervals (and ``N/4``, or the coarse
    multi-start grid when coarser than ``N/2``); the order observed on the three levels is checked against
    :data:`ENERGY_ORDER` (within 0.5) before ``E* = E_N + (E_N - E_{N/2}) / (2^p - 1)`` is
    used. A non-smooth optimum (e.g. bang-off-bang propellant, order ~1, erratic) is not
    extrapolated; its error estimate is then ``|E_N - E_{N/2}|``. Returns the objective to
    report; the figures go to ``ctx.energy`` (``error_estimate`` always refers to the reported
    objective, ``discrete_error_estimate`` to the discrete ``E_N``)."""
    N = len(U)
    levels = [(N, float(f))]
    Nc, fc = getattr(ctx, "coarse", (N, f))
    for n in (N // 2, Nc if Nc < N // 2 else N // 4):
        if n < 4 or any(n == m for m, _ in levels):
            continue
        if n == Nc:
            levels.append((Nc, float(fc)))
            continue
        T2, X2, U2 = _resample(T, X, U, n)
        nlp = ctx.nlp(n)
        ok, status, _, _, _, f2 = ctx.run(nlp, T2, X2, U2, f"objective on N={n} "
                                          "(discretisation error estimate)")
        if ok:
            levels.append((n, float(f2)))
    levels.sort()
    info = {"levels": [{"intervals": int(n), "objective": v} for n, v in levels],
            "objective_discrete": float(f), "extrapolated": False}
    half = next((v for n, v in levels if 2 * n == N), None)
    p = _observed_order(levels) if len(levels) == 3 else None
    info["observed_order"] = p
    if half is None:
        info.update(error_estimate=None, method="no coarser level converged")
        ctx.energy = info
        return f
    if p is not None and abs(p - ENERGY_ORDER) <= 0.5:
        ext = f + (f - half) / (2.0 ** ENERGY_ORDER - 1.0)
        # the same extrapolation from the two coarser levels is less accurate: its distance
        # to ``ext`` bounds the error left in ``ext`` (conservatively)
        (n3, f3), (n2, f2) = levels[0], levels[1]
        ext2 = f2 + (f2 - f3) / ((n2 / n3) ** ENERGY_ORDER - 1.0)
        info.update(extrapolated=True, objective_extrapolated=float(ext),
                    error_estimate=float(abs(ext - ext2)),
                    discrete_error_estimate=float(f - ext),
                    method=f"Richardson extrapolation of N={N} and N={N // 2} at order "
                           f"{ENERGY_ORDER:g} (observed {p:.3f}); error_estimate bounds the "
                           f"reported (extrapolated) objective by its distance to the "
                           f"extrapolation of N={n2} and N={n3}; discrete_error_estimate is "
                           f"the error of the discrete N={N} objective")
        ctx.energy = info
        return float(ext)
    info.update(error_estimate=float(abs(f - half)),
                method=f"|E_N - E_N/2| (observed order {p if p is None else round(p, 3)} is not "
                       f"{ENERGY_ORDER:g}: a non-smooth optimum, not extrapolated)")
    ctx.energy = info
    return f


def _sto_error(ctx, bb, dur):
    """Discretisation error estimate of a switching-time solution (s): the arcs are RK4 with
    40 steps; re-solved with 20, the RK4 error (order 4) is ``|t_40 - t_20| / 15``."""
    from attopt.mpc.slew.refine import BangBang
    st, d20, _, it = switching_time_optimisation(
        ctx.plant, ctx.x0, ctx.q_f, ctx.problem.final.omega_B,
        BangBang(bb.levels, np.asarray(dur)), steps_per_arc=20)
    ctx.iterations += int(it)
    return float(abs(dur.sum() - d20.sum()) / 15.0) if st in _OK else None


def _discretisation(ctx, f, t_nodes) -> dict:
    """Estimated discretisation error of the reported objective, for every objective kind."""
    obj = ctx.problem.objective
    ref = getattr(ctx, "refinement", {"method": "none"})
    unit = "s" if obj.kind is ObjectiveKind.MINIMUM_TIME else None
    if obj.kind is ObjectiveKind.MINIMUM_ENERGY and getattr(ctx, "energy", None):
        out = dict(ctx.energy)
    elif obj.kind is ObjectiveKind.MINIMUM_TIME and ref["method"] == "switching_time_optimisation":
        out = {"error_estimate": ref.get("discretisation_error_estimate_s"),
               "method": "switching times optimised exactly; RK4 arc error from 40 vs 20 steps"}
    elif obj.kind is ObjectiveKind.MINIMUM_TIME and len(ref.get("final_time_history_s", [])) > 1:
        h = ref["final_time_history_s"]
        out = {"error_estimate": float(abs(h[-1] - h[-2])),
               "method": f"last mesh-refinement change ({ref.get('settled', '')}); the rounds "
                         "converge at least linearly, so the remaining error is about this "
                         "or less"}
    else:
        Nc, fc = getattr(ctx, "coarse", (None, None))
        N = len(t_nodes) - 1
        if Nc is None or Nc >= N:
            out = {"error_estimate": None, "method": "no coarser grid solved"}
        else:
            p = 1.0  # a switch or constraint corner between nodes: first order in h
            out = {"error_estimate": float(abs(fc - f) / ((N / Nc) ** p - 1.0)),
                   "method": f"coarse multi-start grid N={Nc} vs N={N} at order 1 "
                             "(conservative: switches between nodes)",
                   "levels": [{"intervals": int(Nc), "objective": float(fc)},
                              {"intervals": int(N), "objective": float(f)}]}
    e = out.get("error_estimate")
    out["relative_error_estimate"] = (float(abs(e) / abs(f)) if e is not None and f else None)
    if unit:
        out["unit"] = unit
    return out


def _candidate_error(ctx, T, X, U):
    """How far an unconverged candidate is from a solution: its largest verification figure
    (scaled defect, end attitude error in rad, worst constraint violation relative to its
    bound)."""
    v = ctx.verify(np.linspace(0, T, len(U) + 1), X, U, samples=4)
    return max(v.integration_defect, v.final_attitude_error_rad, v.max_relative_violation)


def _finish(ctx, ok, status, T, X, U, f, table, t_start, allow_failure, t_nodes=None,
            message=None):
    problem, plant = ctx.problem, ctx.plant
    if t_nodes is None:
        t_nodes = np.linspace(0, T, len(U) + 1)
    ver = getattr(ctx, "sto_verification", None) or ctx.verify(t_nodes, X, U)
    success = bool(ok and ver.passed)
    stats = {"solve_time_s": time.perf_counter() - t_start, "iterations": ctx.iterations,
             "solver": "ipopt", "stages": ctx.stages, "multistart": table,
             "eigenaxis_time_s": ctx.T_eig,
             "refinement": getattr(ctx, "refinement", {"method": "none"})}
    if not ok or not ver.passed:
        stats["failed_stage"] = ctx.failed_stage or ("optimiser" if not ok else "verification")
    stats["optimality"] = _optimality(status)
    if getattr(ctx, "multistart_summary", None):
        stats["multistart_summary"] = ctx.multistart_summary
    stats["discretisation"] = _discretisation(ctx, f, t_nodes)
    if ok and stats["optimality"]["optimal"] is False:
        warnings.warn(f"slew '{problem.name}': {stats['optimality']['statement']}",
                      RuntimeWarning)
    _log.info("%s: %s, objective %.10g, %s (%.1f s)", problem.name,
              "verified" if ver.passed else "NOT verified", f,
              stats["optimality"]["statement"], stats["solve_time_s"])
    sol = Solution(problem, success, status, float(f), float(t_nodes[-1]), t_nodes,
                   plant.x_layout.split(X), plant.u_layout.split(U), ver, stats)
    if not ok:
        if allow_failure:
            warnings.warn(f"slew '{problem.name}' not solved: {status}", RuntimeWarning)
            return sol
        raise SolverFailed(message or f"slew '{problem.name}' was not solved", status=status,
                           solution=sol)
    if not ver.passed:
        msg = (f"slew '{problem.name}' failed verification: integration defect "
               f"{ver.integration_defect:.3g}, final attitude error "
               f"{ver.final_attitude_error_rad:.3g} rad, end rate error "
               f"{ver.final_rate_error_relative:.3g} of the peak rate, largest constraint "
               f"violation {ver.max_relative_violation:.3g} of its bound "
               f"({ {k: float(f'{v:.3g}') for k, v in ver.violations.items() if v} } in each "
               f"constraint's unit; tolerance {ver.tolerance:g} relative)")
        if allow_failure:
            warnings.warn(msg, RuntimeWarning)
            return sol
        raise VerificationFailed(msg, solution=sol)
    return sol

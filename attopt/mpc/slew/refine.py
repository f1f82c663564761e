"""Refinement of minimum-time solutions so that the reported final time converges.

A direct transcription with piecewise-constant inputs on a uniform grid cannot place a bang-bang
switch between two nodes, so its final time carries an O(h) error. Two refinements:

* **Switching-time optimisation** (:func:`switching_time_optimisation`): when every input
  component of the direct solution is bang-bang (at a bound except at isolated switching
  intervals), the switching structure is extracted and the arc durations become the decision
  variables of a small NLP (multiple shooting over arcs, ``steps_per_arc`` RK4 steps each). Its
  final time is the exact optimum of that switching structure up to the RK4 error, checked
  afterwards by re-integration.
* **Local mesh refinement** (:func:`plan_refinement`, driven by the caller) where the solution
  is not bang-bang (singular arcs, active rate or cone constraints, norm-bounded torque): each
  input jump that falls inside an interval is located from the value the direct solution holds
  there (the duration-weighted mean of the transition intervals, projected on the step between
  the levels either side) and a node is inserted at that time; the other intervals of the
  transition are split in three. Every refined grid contains the previous one (nested grids).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt.dynamics.integrators import rk4_fold_function, simulate_zoh
from attopt.dynamics.symbolic import quat_error_expr

__all__ = ["BangBang", "detect_bang_bang", "switching_time_optimisation",
           "jump_intervals", "plan_refinement", "RefinementPlan"]


@dataclass(frozen=True)
class BangBang:
    """Switching structure: ``levels`` (n_arcs, nu) input values and ``durations`` (n_arcs,) s."""

    levels: np.ndarray
    durations: np.ndarray


def detect_bang_bang(T, U, lower, upper, *, tol=0.02, max_transition=2):
    """Extract a bang-bang structure from inputs ``U`` (N, nu) on a uniform grid of length ``T``.

    Returns ``None`` if some component stays off its bounds for more than ``max_transition``
    consecutive intervals (it is not bang-bang there).
    """
    N, nu = U.shape
    h = T / N
    switches = []  # (time, component, new level)
    start_levels = np.zeros(nu)
    for i in range(nu):
        lo, up = lower[i], upper[i]
        if not (np.isfinite(lo) and np.isfinite(up)):
            return None
        span = up - lo
        lvl = np.where(U[:, i] >= up - tol * span, 1, np.where(U[:, i] <= lo + tol * span, -1, 0))
        if lvl[0] == 0 or lvl[-1] == 0:
            return None
        start_levels[i] = up if lvl[0] == 1 else lo
        k = 0
        cur = lvl[0]
        while k < N:
            if lvl[k] == cur:
                k += 1
                continue
            j = k
            while j < N and lvl[j] == 0:
                j += 1
            if j - k > max_transition or j == N:
                return None
            new = lvl[j]
            if new == cur:  # a dip that came back: treat as no switch
                k = j
                continue
            vb, va = (up if cur == 1 else lo), (up if new == 1 else lo)
            # fraction of the transition intervals spent at the old level
            mean_u = np.mean(U[k:j, i]) if j > k else None
            if mean_u is None:
                ts = k * h
            else:
                f = np.clip((mean_u - va) / (vb - va), 0, 1)
                ts = (k + f * (j - k)) * h
            switches.append((ts, i, va))
            cur = new
            k = j
    times = sorted(switches)
    levels = [start_levels.copy()]
    bounds = [0.0]
    for ts, i, va in times:
        nxt = levels[-1].copy()
        nxt[i] = va
        levels.append(nxt)
        bounds.append(ts)
    bounds.append(T)
    dur = np.diff(bounds)
    return BangBang(np.array(levels), np.maximum(dur, 0.0))


def switching_time_optimisation(plant, x0, q_f, omega_f, bb: BangBang, *, steps_per_arc=40,
                                tol=1e-12, max_iter=500):
    """Optimise the arc durations of a bang-bang structure for minimum final time.

    Returns ``(status, durations, X_arcs, iterations)`` where ``X_arcs`` (n_arcs+1, nx) are the states at
    the arc boundaries.
    """
    n_arcs, nu = bb.levels.shape
    nx = plant.n_x
    # one arc = steps_per_arc RK4 steps with the input held; MX graph of Function calls keeps
    # the build fast (the NLP is small, so evaluation speed matters little)
    arc = rk4_fold_function(plant.ode, steps_per_arc, name="arc")
    tau = ca.MX.sym("tau", n_arcs)
    Xs = ca.MX.sym("X", nx, n_arcs + 1)
    g = []
    T_acc = 0
    for j in range(n_arcs):
        g.append(Xs[:, j + 1] - arc(Xs[:, j], ca.DM(bb.levels[j]), T_acc, tau[j]))
        T_acc = T_acc + tau[j]
    iq, iw = plant.x_layout["q_BN"], plant.x_layout["omega_B"]
    qerr = quat_error_expr(ca.DM(q_f), Xs[iq, n_arcs])
    g += [Xs[:, 0] - ca.DM(x0), qerr[0:3], Xs[iw, n_arcs] - ca.DM(omega_f)]
    g_all = ca.vertcat(*g)
    n_eq = g_all.numel()
    g_all = ca.vertcat(g_all, qerr[3])
    w = ca.vertcat(tau, ca.vec(Xs))
    nlp = {"x": w, "f": ca.sum1(tau), "g": g_all}
    S = ca.nlpsol("sto", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": False,
                                        "ipopt.sb": "yes", "ipopt.tol": tol,
                                        "ipopt.max_iter": max_iter})
    # initial guess: integrate the structure with the detected durations
    xk = np.asarray(x0, float)
    tb = np.concatenate([[0.0], np.cumsum(bb.durations)])
    Xn, _, _ = simulate_zoh(plant.ode, xk, tb, bb.levels, samples_per_interval=1, rtol=1e-8,
                            atol=1e-10)
    w0 = np.concatenate([bb.durations, Xn.ravel()])
    lbx = np.concatenate([np.zeros(n_arcs), -np.inf * np.ones(nx * (n_arcs + 1))])
    ubx = np.inf * np.ones_like(lbx)
    lbg = np.concatenate([np.zeros(n_eq), [0.0]])
    ubg = np.concatenate([np.zeros(n_eq), [np.inf]])
    sol = S(x0=w0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    status = S.stats()["return_status"]
    wopt = np.asarray(sol["x"]).ravel()
    dur = np.maximum(wopt[:n_arcs], 0.0)
    Xa = wopt[n_arcs:].reshape(n_arcs + 1, nx)
    return status, dur, Xa, S.stats()["iter_count"]


def jump_intervals(U, lower, upper, rel=1e-2, contrast=10.0):
    """Intervals next to a jump of some input (a switch, or the entry/exit of a constrained
    arc): the places where a piecewise-constant grid cannot put the discontinuity. A jump is a
    step larger than ``rel`` of the input's range and ``contrast`` times its median step (so a
    smoothly varying input is not mistaken for a discontinuous one). ``U`` (N, nu) in the
    inputs' units, ``lower``/``upper`` (nu,) their bounds (may be infinite)."""
    U = np.asarray(U, dtype=float)
    span = np.where(np.isfinite(upper - lower), upper - lower,
                    np.maximum(np.max(np.abs(U), axis=0), 1e-12))
    d = np.abs(np.diff(U, axis=0))
    typical = np.median(d, axis=0) if len(d) else np.zeros(U.shape[1])
    jump = np.any((d > rel * span) & (d > contrast * typical), axis=1)  # between k and k+1
    marked = np.zeros(len(U), dtype=bool)
    marked[:-1] |= jump
    marked[1:] |= jump
    return np.flatnonzero(marked)


@dataclass(frozen=True)
class RefinementPlan:
    """A nested refinement of a grid.

    ``fractions`` : the new interval lengths as fractions of t_f (sum 1), containing every old
    node; ``transitions`` : number of input jumps found; ``unresolved`` : how many of them do not
    yet lie on a node (0 = every jump is on a node, the grid needs no further refinement);
    ``chattering`` : jumps on more than half the grid (the plan is a uniform doubling).
    """

    fractions: np.ndarray
    transitions: int
    unresolved: int
    chattering: bool = False


def _runs(idx):
    """Contiguous runs of sorted integer indices."""
    if len(idx) == 0:
        return []
    cut = np.flatnonzero(np.diff(idx) > 1) + 1
    return np.split(np.asarray(idx), cut)


def plan_refinement(U, fractions, lower, upper, *, level_tol=1e-3, cut_limits=(0.05, 0.95),
                    parts=3):
    """Plan one nested refinement of a piecewise-constant input history.

    ``U`` (N, nu) inputs held on intervals of relative lengths ``fractions`` (N,), bounds
    ``lower``/``upper`` (nu,). For every run of intervals around an input jump
    (:func:`jump_intervals`) with a settled level on both sides, the switch time is estimated
    from the run's duration-weighted mean input ``u_bar``: the fraction of the run spent at the
    old level is ``f = (u_bar - u_after).(u_before - u_after) / |u_before - u_after|^2``. A jump
    is *resolved* when every interval of its run already holds one of the two levels (to
    ``level_tol`` of the step); otherwise the interval holding the estimated switch is cut there
    (at ``cut_limits`` of its length at most) and the other intervals of the run are split into
    ``parts`` equal pieces (3: a jump is localised to a third of its interval per round, so three
    rounds reach 1/27 where four halvings reach 1/16, with fewer NLP solves).
    Runs touching the ends of the grid or without a clear step are split likewise. Returns a
    :class:`RefinementPlan`, or ``None`` when there is no jump.
    """
    U = np.asarray(U, dtype=float)
    frac = np.asarray(fractions, dtype=float)
    N = len(U)
    marked = jump_intervals(U, lower, upper)
    if marked.size == 0:
        return None
    if marked.size > N / 2:  # chattering: one uniform doubling
        return RefinementPlan(np.repeat(frac / 2, 2), int(marked.size), int(marked.size), True)
    parts = int(parts)
    cuts = {}  # interval -> cut positions as fractions of that interval
    runs = _runs(marked)
    unresolved = 0
    for run in runs:
        a, b = int(run[0]), int(run[-1])
        halve = {k: list(np.arange(1, parts) / parts) for k in run}
        if a == 0 or b == N - 1:
            cuts.update(halve)
            unresolved += 1
            continue
        ub, ua = U[a - 1], U[b + 1]
        step = ub - ua
        n2 = float(step @ step)
        span = np.where(np.isfinite(upper - lower), upper - lower, np.abs(step) + 1e-300)
        if not np.any(np.abs(step) > 1e-2 * span):
            cuts.update(halve)
            unresolved += 1
            continue
        seg = U[a:b + 1]
        off = np.minimum(np.linalg.norm(seg - ub, axis=1), np.linalg.norm(seg - ua, axis=1))
        if np.all(off <= level_tol * np.sqrt(n2)):
            continue  # every interval at one of the two levels: the jump is on a node
        unresolved += 1
        h = frac[a:b + 1]
        ubar = (h[:, None] * seg).sum(0) / h.sum()
        f = float(np.clip((ubar - ua) @ step / n2, 0.0, 1.0))
        ts = f * h.sum()
        edges = np.concatenate([[0.0], np.cumsum(h)])
        k = int(np.clip(np.searchsorted(edges, ts, side="right") - 1, 0, len(h) - 1))
        c = float(np.clip((ts - edges[k]) / h[k], *cut_limits))
        cuts.update(halve)
        cuts[a + k] = [c]
    if unresolved == 0:
        return RefinementPlan(frac.copy(), len(runs), 0)
    new = []
    for k, fk in enumerate(frac):
        if k in cuts:
            edges = np.concatenate([[0.0], cuts[k], [1.0]])
            new += list(fk * np.diff(edges))
        else:
            new.append(fk)
    new = np.array(new)
    return RefinementPlan(new / new.sum(), len(runs), unresolved)

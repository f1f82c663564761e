"""Integrators: a symbolic RK4 step for transcriptions and an accurate adaptive re-integrator
(Dormand-Prince 5(4), one continuous integration across hold intervals).

Both integrate a plant ODE ``xdot = f(x, u, t)`` with the input held constant (zero-order
hold) over each interval.
"""
from __future__ import annotations

from collections import OrderedDict

import casadi as ca
import numpy as np

from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.validate import NonFiniteArgument

__all__ = ["rk4_states", "rk4_step_function", "rk4_fold_function", "dopri5_step_function",
           "dopri5_advance_function",
           "simulate_zoh"]


def rk4_states(ode: ca.Function, x0, u, t0, h, steps: int = 1) -> list:
    """Symbolic classical RK4: the states after each of ``steps`` equal steps over ``h`` (s)
    with ``u`` held, as a list (the last one is the end state). Works on SX, MX or numbers."""
    x, dt = x0, h / steps
    out = []
    for k in range(steps):
        t = t0 + k * dt
        k1 = ode(x, u, t)
        k2 = ode(x + dt / 2 * k1, u, t + dt / 2)
        k3 = ode(x + dt / 2 * k2, u, t + dt / 2)
        k4 = ode(x + dt * k3, u, t + dt)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return out


def rk4_step_function(ode: ca.Function, substeps: int = 1, name: str = "rk4") -> ca.Function:
    """``Function(name, [x0, u, t0, h], [xf])``: ``substeps`` classical RK4 steps over ``h`` (s)."""
    nx, nu = ode.size1_in(0), ode.size1_in(1)
    x0, u, t0, h = ca.SX.sym("x0", nx), ca.SX.sym("u", nu), ca.SX.sym("t0"), ca.SX.sym("h")
    xf = rk4_states(ode, x0, u, t0, h, substeps)[-1]
    return ca.Function(name, [x0, u, t0, h], [xf], ["x0", "u", "t0", "h"], ["xf"])


def rk4_fold_function(ode: ca.Function, steps: int, name: str = "rk4_fold") -> ca.Function:
    """Same map as :func:`rk4_step_function` (``[x0, u, t0, h] -> [xf]``), built as a
    ``mapaccum`` of one SX RK4 step: much cheaper to differentiate and to build an NLP around
    when ``steps`` is large (the expression is not inlined ``steps`` times)."""
    one = rk4_step_function(ode, 1, name=f"{name}_step")
    acc = one.mapaccum(f"{name}_acc", steps)
    nx, nu = ode.size1_in(0), ode.size1_in(1)
    x0, u, t0, h = ca.MX.sym("x0", nx), ca.MX.sym("u", nu), ca.MX.sym("t0"), ca.MX.sym("h")
    dt = h / steps
    ts = t0 + ca.DM(np.arange(steps)).T * dt
    X = acc(x0, ca.repmat(u, 1, steps), ts, ca.repmat(dt, 1, steps))
    return ca.Function(name, [x0, u, t0, h], [X[:, -1]], ["x0", "u", "t0", "h"], ["xf"])


# --------------------------------------------------------------------------- adaptive (DOPRI5)
# Dormand & Prince (1980) RK5(4)7M tableau: 5th-order solution, embedded 4th-order error
# estimate, FSAL. Coefficients as published (Hairer, Norsett & Wanner, Solving ODEs I, II.5).
_DP_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_DP_A = ((),
         (1 / 5,),
         (3 / 40, 9 / 40),
         (44 / 45, -56 / 15, 32 / 9),
         (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
         (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
         (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84))
_DP_B5 = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0)
_DP_B4 = (5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40)

_DP_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 32
_ATTEMPTS_BATCH = 2      # controlled step attempts per sample inside the batched call
_ATTEMPTS_SINGLE = 16    # ... per call when one sample needs more (long holds, hard stretches)
_BATCH_MAX = 1024        # samples per batched call (power of two; shorter runs use less)


def dopri5_step_function(ode: ca.Function, name: str = "dopri5") -> ca.Function:
    """``Function(name, [x0, u, t0, h], [xf, err])``: one Dormand-Prince 5(4) step of ``h`` (s)
    with ``u`` held; ``xf`` is the 5th-order solution, ``err`` the difference to the embedded
    4th-order one (the local error estimate)."""
    nx, nu = ode.size1_in(0), ode.size1_in(1)
    x0, u, t0, h = ca.SX.sym("x0", nx), ca.SX.sym("u", nu), ca.SX.sym("t0"), ca.SX.sym("h")
    xf, err = _dopri5_expr(ode, x0, u, t0, h)
    return ca.Function(name, [x0, u, t0, h], [xf, err], ["x0", "u", "t0", "h"],
                       ["xf", "err"])


def _dopri5_expr(ode, x0, u, t0, h):
    k = []
    for i in range(7):
        xi = x0
        for j, a in enumerate(_DP_A[i]):
            if a != 0.0:
                xi = xi + h * a * k[j]
        k.append(ode(xi, u, t0 + _DP_C[i] * h))
    xf = x0 + h * sum(b * kk for b, kk in zip(_DP_B5, k) if b != 0.0)
    x4 = x0 + h * sum(b * kk for b, kk in zip(_DP_B4, k) if b != 0.0)
    return xf, xf - x4


def dopri5_advance_function(ode: ca.Function, attempts: int,
                            name: str = "dopri5_advance") -> ca.Function:
    """``Function(name, [x, t, h, u, target, rtol, atol], [x_out, t_out, h_out, steps,
    underflow])``:
    up to ``attempts`` step-size-controlled Dormand-Prince 5(4) step attempts from ``(x, t)``
    (state, s) towards the instant ``target`` (s) with ``u`` held, ``h`` (s) being the
    controller's proposed step. Exactly the controller of :func:`simulate_zoh` (a step that
    would cross ``target`` is shortened to land on it, without shrinking the proposed step);
    once ``t == target`` the remaining attempts change nothing. ``steps`` counts the attempts
    made (accepted or rejected); ``underflow`` is 1 if the proposed step fell below
    ``1e-14 max(|t|, 1)``. All in one SX expression graph: one call, no Python per step."""
    nx, nu = ode.size1_in(0), ode.size1_in(1)
    x = ca.SX.sym("x", nx)
    t, h, target = ca.SX.sym("t"), ca.SX.sym("h"), ca.SX.sym("target")
    u, rtol, atol = ca.SX.sym("u", nu), ca.SX.sym("rtol"), ca.SX.sym("atol")
    xa, ta, ha, steps, under = x, t, h, ca.SX(0), ca.SX(0)
    for _ in range(attempts):
        active = ta < target
        rem = target - ta
        last = ha >= rem
        step = ca.if_else(last, rem, ha)
        xn, err = _dopri5_expr(ode, xa, u, ta, step)
        sc = atol + rtol * ca.fmax(ca.fabs(xa), ca.fabs(xn))
        en = ca.sqrt(ca.sumsqr(err / sc) / nx) if nx else ca.SX(0)
        finite = en < ca.inf                       # false for inf and NaN
        fac = ca.if_else(en == 0, 5.0, ca.fmin(5.0, ca.fmax(0.2, 0.9 * en ** -0.2)))
        fac = ca.if_else(finite, fac, 0.2)
        accept = ca.logic_and(active, en <= 1.0)
        t_acc = ca.if_else(last, target, ta + step)
        h_new = ca.if_else(ca.logic_and(accept, last), ca.fmax(ha, step * fac), step * fac)
        xa = ca.if_else(accept, xn, xa)
        ta = ca.if_else(accept, t_acc, ta)
        ha = ca.if_else(active, h_new, ha)
        steps = steps + active
        under = ca.fmax(under, ca.logic_and(active, ha < 1e-14 * ca.fmax(ca.fabs(ta), 1.0)))
    return ca.Function(name, [x, t, h, u, target, rtol, atol], [xa, ta, ha, steps, under],
                       ["x", "t", "h", "u", "target", "rtol", "atol"],
                       ["x_out", "t_out", "h_out", "steps", "underflow"])


class _DopriFunctions:
    """The compiled pieces for one ODE: the batched per-sample advance (``mapaccum`` over
    ``B`` samples, built per ``B`` on demand) and the single-sample advance with more attempts."""

    def __init__(self, ode):
        self.ode = ode
        self.one = dopri5_advance_function(ode, _ATTEMPTS_BATCH, "dopri5_sample")
        self.single = dopri5_advance_function(ode, _ATTEMPTS_SINGLE, "dopri5_long")
        self.batches = {}

    def batch(self, B):
        F = self.batches.get(B)
        if F is None:
            F = self.batches[B] = self.one.mapaccum("dopri5_batch", B, 3)
        return F


def _cached_dopri5(ode: ca.Function) -> _DopriFunctions:
    """DOPRI5 functions per ODE object, least recently used first out (the entry holds a
    reference to ``ode``, so its ``id`` cannot be reused while the entry lives)."""
    key = id(ode)
    entry = _DP_CACHE.get(key)
    if entry is not None and entry[0] is ode:
        _DP_CACHE.move_to_end(key)
        return entry[1]
    F = _DopriFunctions(ode)
    _DP_CACHE[key] = (ode, F)
    while len(_DP_CACHE) > _CACHE_SIZE:
        _DP_CACHE.popitem(last=False)
    return F


def simulate_zoh(ode: ca.Function, x0, t_nodes, U, *, samples_per_interval: int = 10,
                 rtol: float = 1e-12, atol: float = 1e-13, max_steps: int = 10_000_000):
    """Integrate ``ode`` accurately with piecewise-constant inputs: one continuous adaptive
    Dormand-Prince 5(4) integration across all hold intervals (independent of the fixed-step
    RK4 of the transcriptions and of the truth simulator).

    The step-size controller is **not** restarted at the interval boundaries (the step that
    would cross a boundary or a sample instant is shortened to land on it, and the controller
    goes on from the step it had chosen), so the global error does not grow with the number of
    hold intervals. (The former version restarted SUNDIALS CVODES on every interval, from order
    1 and a tiny step, and its error grew linearly with the number of intervals: 4e-6 deg after
    20,000 intervals on a 200 s wheel case.) Local error control per step: the RMS over the
    states of ``err_i / (atol + rtol max(|x_i|, |x_new_i|))`` must be <= 1.

    The steps run in compiled CasADi code, not in Python: one ``mapaccum`` call advances the
    integration over up to 1024 consecutive samples (two controlled step attempts per sample,
    which is what a sample needs at the verification grids' spacing); a sample that needs more
    is finished by a 16-attempt call repeated until it lands, and the batch resumes after it.

    Parameters
    ----------
    ode : ``Function(x, u, t) -> xdot``
    x0 : initial state, shape (n_x,)
    t_nodes : interval boundaries (s), shape (N+1,), non-decreasing
    U : inputs held on each interval, shape (N, n_u)
    samples_per_interval : dense samples per interval (equally spaced; steps land on them)
    rtol, atol : relative and absolute local error tolerances (state units)
    max_steps : refuse to take more steps than this (a stiff or blowing-up ODE)

    Returns
    -------
    X_nodes : states at ``t_nodes``, shape (N+1, n_x)
    t_fine, X_fine : dense samples (``samples_per_interval`` per interval, both ends included)

    Raises
    ------
    NonFiniteError : the state became non-finite or the step size underflowed; non-finite or
        decreasing ``t_nodes`` and non-finite ``U`` are ``NonFiniteArgument`` (both a
        NonFiniteError and a SpecError naming the argument)
    SpecError, DimensionError : a malformed argument (named in ``field``)
    """
    try:
        t_nodes = np.asarray(t_nodes, dtype=float)
        U = np.asarray(U, dtype=float)
    except (TypeError, ValueError):
        raise SpecError("t_nodes and U must be numeric arrays", field="t_nodes") from None
    if t_nodes.ndim != 1 or t_nodes.size < 1:
        raise DimensionError(f"expected a 1-D array of times (s), got shape {t_nodes.shape}",
                             field="t_nodes")
    if not np.all(np.isfinite(t_nodes)):
        raise NonFiniteArgument("must be finite (s)", field="t_nodes")
    N = len(t_nodes) - 1
    if N and np.any(np.diff(t_nodes) < 0):   # also a NonFiniteError: a solver's bad output
        raise NonFiniteArgument("t_nodes must be non-decreasing (s)", field="t_nodes")
    nu = ode.size1_in(1)
    if U.size != N * nu:
        raise DimensionError(f"expected ({N}, {nu}) inputs for {N} intervals, got shape "
                             f"{U.shape}", field="U")
    U = U.reshape(N, nu)
    if not np.all(np.isfinite(U)):
        raise NonFiniteArgument("inputs must be finite", field="U")
    if isinstance(samples_per_interval, bool) or int(samples_per_interval) != \
            samples_per_interval or samples_per_interval < 1:
        raise SpecError(f"expected a whole number >= 1, got {samples_per_interval!r}",
                        field="samples_per_interval")
    for name, v in (("rtol", rtol), ("atol", atol)):
        if not (np.isfinite(v) and v > 0):
            raise SpecError(f"must be > 0, got {v!r}", field=name)
    x = np.asarray(x0, dtype=float).copy()
    if not np.all(np.isfinite(x)):
        raise NonFiniteError("re-integration produced non-finite states (the initial state)")
    S = int(samples_per_interval)
    dts = np.diff(t_nodes)
    live = np.flatnonzero(dts > 0)                     # zero-length holds have no samples
    frac = np.linspace(0, 1, S + 1)[1:]
    targets = (t_nodes[live, None] + frac[None, :] * dts[live, None]).ravel()
    if len(live):
        targets.reshape(len(live), S)[:, -1] = t_nodes[live + 1]   # land exactly on the node
    k_of = np.repeat(live, S)
    n = len(targets)
    X_samp = np.empty((n, x.size))
    if n:
        F = _cached_dopri5(ode)
        span = t_nodes[-1] - t_nodes[0]
        t = t_nodes[live[0]]
        h = min(dts[live[0]], 1e-3 * max(span, 1e-300))
        B = min(_BATCH_MAX, 1 << max(4, int(np.ceil(np.log2(n)))))
        Fb = F.batch(B)
        UT = U.T
        steps, s = 0, 0
        while s < n:
            m = min(B, n - s)
            tg = np.empty(B)
            tg[:m] = targets[s:s + m]
            tg[m:] = targets[s + m - 1]                # padding: already there, no steps
            ks = np.empty(B, dtype=int)
            ks[:m] = k_of[s:s + m]
            ks[m:] = k_of[s + m - 1]
            xo, to, ho, st, uf = Fb(x, t, h, UT[:, ks], tg, rtol, atol)
            to, st, uf = (np.asarray(v).ravel() for v in (to, st, uf))
            xo, ho = np.asarray(xo), np.asarray(ho).ravel()
            short = np.flatnonzero(to[:m] != tg[:m])
            j = int(short[0]) if len(short) else m     # samples s .. s+j-1 landed
            steps += int(st[:j + 1].sum()) if j < m else int(st[:m].sum())
            bad = np.flatnonzero(uf[:min(j + 1, m)])
            if len(bad):
                raise NonFiniteError(f"step size underflow at t = {to[bad[0]]:g} s (the "
                                     "dynamics are too stiff or not finite)")
            X_samp[s:s + j] = xo[:, :j].T
            if j == m:
                x, t, h = xo[:, m - 1], float(to[m - 1]), float(ho[m - 1])
                s += m
            else:                                      # finish sample s+j with longer calls
                x, t, h = xo[:, j], float(to[j]), float(ho[j])
                tgt, uk = targets[s + j], U[k_of[s + j]]
                while t != tgt:
                    if steps > max_steps:
                        break
                    xs, ts, hs, sts, ufs = F.single(x, t, h, uk, tgt, rtol, atol)
                    x, t, h = np.asarray(xs).ravel(), float(ts), float(hs)
                    steps += int(sts)
                    if float(ufs):
                        raise NonFiniteError(f"step size underflow at t = {t:g} s (the "
                                             "dynamics are too stiff or not finite)")
                X_samp[s + j] = x
                s += j + 1
            if steps > max_steps:
                raise NonFiniteError(f"more than {max_steps} integration steps (stiff or "
                                     "diverging dynamics?)")
    # assemble: nodes and dense samples (each live interval: its start, then its S samples)
    X_nodes = np.empty((N + 1, x.size))
    X_nodes[0] = np.asarray(x0, dtype=float)
    t_fine = [t_nodes[:1]]
    X_fine = [X_nodes[:1]]
    if n:
        ends = X_samp.reshape(len(live), S, -1)[:, -1]
        # a node's state is the last sample at or before it (zero-length holds repeat it)
        idx = np.searchsorted(live, np.arange(N), side="right") - 1   # last live interval < k+1
        has = idx >= 0
        X_nodes[1:][has] = ends[idx[has]]
        X_nodes[1:][~has] = X_nodes[0]
        t_fine.append(targets)
        X_fine.append(X_samp)
    else:
        X_nodes[1:] = X_nodes[0]
    X_fine = np.concatenate(X_fine)
    if not np.all(np.isfinite(X_fine)):
        raise NonFiniteError("re-integration produced non-finite states")
    return X_nodes, np.concatenate(t_fine), X_fine

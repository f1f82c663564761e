"""Integrators: a symbolic RK4 step for transcriptions and an accurate adaptive re-integrator
(Dormand-Prince 5(4), one continuous integration across hold intervals).

Both integrate a plant ODE ``xdot = f(x, u, t)`` with the input held constant (zero-order
hold) over each interval.
"""
from __future__ import annotations

from collections import OrderedDict

import casadi as ca
import numpy as np

from attopt.errors import NonFiniteError

__all__ = ["rk4_states", "rk4_step_function", "rk4_fold_function", "dopri5_step_function",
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


def dopri5_step_function(ode: ca.Function, name: str = "dopri5") -> ca.Function:
    """``Function(name, [x0, u, t0, h], [xf, err])``: one Dormand-Prince 5(4) step of ``h`` (s)
    with ``u`` held; ``xf`` is the 5th-order solution, ``err`` the difference to the embedded
    4th-order one (the local error estimate)."""
    nx, nu = ode.size1_in(0), ode.size1_in(1)
    x0, u, t0, h = ca.SX.sym("x0", nx), ca.SX.sym("u", nu), ca.SX.sym("t0"), ca.SX.sym("h")
    k = []
    for i in range(7):
        xi = x0
        for j, a in enumerate(_DP_A[i]):
            if a != 0.0:
                xi = xi + h * a * k[j]
        k.append(ode(xi, u, t0 + _DP_C[i] * h))
    xf = x0 + h * sum(b * kk for b, kk in zip(_DP_B5, k) if b != 0.0)
    x4 = x0 + h * sum(b * kk for b, kk in zip(_DP_B4, k) if b != 0.0)
    return ca.Function(name, [x0, u, t0, h], [xf, xf - x4], ["x0", "u", "t0", "h"],
                       ["xf", "err"])


def _cached_dopri5(ode: ca.Function) -> ca.Function:
    """DOPRI5 step function per ODE object, least recently used first out (the entry holds a
    reference to ``ode``, so its ``id`` cannot be reused while the entry lives)."""
    key = id(ode)
    entry = _DP_CACHE.get(key)
    if entry is not None and entry[0] is ode:
        _DP_CACHE.move_to_end(key)
        return entry[1]
    F = dopri5_step_function(ode)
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
    NonFiniteError : the state became non-finite or the step size underflowed
    """
    t_nodes = np.asarray(t_nodes, dtype=float)
    N = len(t_nodes) - 1
    U = np.asarray(U, dtype=float).reshape(N, -1)
    if N and np.any(np.diff(t_nodes) < 0):
        raise NonFiniteError("t_nodes must be non-decreasing")
    F = _cached_dopri5(ode)
    x = np.asarray(x0, dtype=float).copy()
    X_nodes = [x.copy()]
    t_fine, X_fine = [t_nodes[0]], [x.copy()]
    frac = np.linspace(0, 1, samples_per_interval + 1)[1:]
    span = (t_nodes[-1] - t_nodes[0]) if N else 0.0
    h = None                      # the controller's step, carried across intervals
    steps = 0
    for k in range(N):
        ta, tb = t_nodes[k], t_nodes[k + 1]
        if tb - ta <= 0:
            X_nodes.append(x.copy())
            continue
        uk = U[k]
        if h is None:
            h = min(tb - ta, 1e-3 * max(span, 1e-300))
        t = ta
        for target in ta + frac * (tb - ta):
            while t < target:
                last = h >= target - t
                step = target - t if last else h
                xn, err = F(x, uk, t, step)
                xn = np.asarray(xn).ravel()
                err = np.asarray(err).ravel()
                steps += 1
                if steps > max_steps:
                    raise NonFiniteError(f"more than {max_steps} integration steps (stiff or "
                                         "diverging dynamics?)")
                sc = atol + rtol * np.maximum(np.abs(x), np.abs(xn))
                en = float(np.sqrt(np.mean((err / sc) ** 2))) if err.size else 0.0
                if not np.isfinite(en):
                    if not np.all(np.isfinite(x)):
                        raise NonFiniteError("re-integration produced non-finite states")
                    h = step / 10
                    en = np.inf
                fac = 5.0 if en == 0 else min(5.0, max(0.2, 0.9 * en ** -0.2))
                if en <= 1.0:
                    x = xn
                    t = target if last else t + step
                    # do not let a shortened landing step shrink the controller's step
                    h = max(h, step * fac) if last else step * fac
                else:
                    h = step * fac
                if h < 1e-14 * max(abs(t), 1.0):
                    raise NonFiniteError(f"step size underflow at t = {t:g} s (the dynamics are "
                                         "too stiff or not finite)")
            t_fine.append(target)
            X_fine.append(x.copy())
        X_nodes.append(x.copy())
    X_nodes, X_fine = np.array(X_nodes), np.array(X_fine)
    if not np.all(np.isfinite(X_fine)):
        raise NonFiniteError("re-integration produced non-finite states")
    return X_nodes, np.array(t_fine), X_fine

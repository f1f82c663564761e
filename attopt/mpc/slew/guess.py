"""Initial guesses for slews: the eigenaxis manoeuvre and structured perturbations of it.

A rest-to-rest minimum-time slew with independently bounded torques has several local minima;
the eigenaxis manoeuvre is a stationary point but not the optimum. The multi-start uses the
eigenaxis guess plus guesses whose rate profile adds a half-sine "coning" component along the
two axes perpendicular to the eigenaxis, with both signs, and then (if more are requested)
seeded random perpendicular directions.
"""
from __future__ import annotations

import numpy as np

from attopt.dynamics.quaternion import quat_error, quat_normalize, \
    quat_to_axis_angle, quat_mul, quat_from_axis_angle

__all__ = ["eigenaxis_time", "eigenaxis_guess", "perturbed_guesses", "Guess"]


class Guess:
    """A guess: ``T`` (s), node times, states ``X`` (N+1, nx) and inputs ``U`` (N, nu)."""

    def __init__(self, label, T, X, U):
        self.label, self.T, self.X, self.U = label, T, X, U


def _torque_map(plant):
    """``Function(x, u, t) -> (G, a0)``: body-rate acceleration ``omega_dot = a0 + G u``
    linearised in the inputs at ``u = 0`` (exact for every actuator whose torque is linear in its
    inputs: body torques, wheels, CMG gimbal rates, magnetorquers, thrusters)."""
    import casadi as ca
    x, u, t = ca.SX.sym("x", plant.n_x), ca.SX.sym("u", plant.n_u), ca.SX.sym("t")
    wdot = plant.ode(x, u, t)[plant.x_layout["omega_B"]]
    G = ca.substitute(ca.jacobian(wdot, u), u, ca.DM.zeros(plant.n_u))
    a0 = ca.substitute(wdot, u, ca.DM.zeros(plant.n_u))
    return ca.Function("torque_map", [x, u, t], [G, a0])


def _body_torque_limits(problem, plant=None):
    """Per-axis body torque (N m) the actuators can give at the initial state: the sum over
    inputs of |J G| times half the input range."""
    plant = plant or problem.plant()
    x0 = initial_state(problem, plant)
    G, _ = _torque_map(plant)(x0, np.zeros(plant.n_u), 0.0)
    JG = problem.body.inertia_kg_m2 @ np.asarray(G)
    lo, up = plant.u_layout.lower, plant.u_layout.upper
    half = np.where(np.isfinite(up - lo), 0.5 * (up - lo), 0.0)
    return np.abs(JG) @ half


def eigenaxis_time(problem, torque_limit_B=None) -> float:
    """Rest-to-rest eigenaxis time (s): ``2 sqrt(theta / alpha)``, or ``theta / w_c + w_c / alpha``
    when the body-rate limits cap the rate about the eigenaxis at ``w_c``.

    ``alpha`` is the largest angular acceleration about the eigenaxis ``e`` that the per-axis
    torque limits allow, ``min_i tau_max_i / |(J e)_i|`` (gyroscopic torque neglected, which is
    exact for principal axes). Falls back to a nominal 1 rad/s^2 bound-free estimate when no
    body-torque limits are known.
    """
    q0, qf = problem.initial.attitude.q_BN, problem.final.attitude.q_BN
    axis, theta = quat_to_axis_angle(quat_error(q0, qf))
    lim = _body_torque_limits(problem) if torque_limit_B is None else np.asarray(torque_limit_B)
    lim = np.maximum(lim, 1e-12)
    Je = problem.body.inertia_kg_m2 @ axis
    with np.errstate(divide="ignore"):
        ratios = np.where(np.abs(Je) > 1e-12, lim / np.abs(Je), np.inf)
    alpha = float(np.min(ratios)) if np.any(lim > 0) else 1.0
    if not np.isfinite(alpha) or alpha <= 0:
        alpha = 1.0
    theta = max(float(theta), 1e-9)
    cap = _rate_cap(problem, axis)
    if np.sqrt(theta * alpha) > cap:  # bang-coast-bang: accelerate to the cap, coast, brake
        return float(theta / cap + cap / alpha)
    return float(2 * np.sqrt(theta / alpha))


def _profile(T, theta, t, rate_cap=np.inf):
    """Angle, rate and acceleration of a rest-to-rest rotation of ``theta`` (rad) in ``T`` (s):
    bang-bang, or bang-coast-bang (trapezoidal rate) when the peak rate would exceed
    ``rate_cap`` (rad/s)."""
    if 2 * theta / T <= rate_cap:
        a = 4 * theta / T**2
        th = np.where(t < T / 2, 0.5 * a * t**2, theta - 0.5 * a * (T - t) ** 2)
        thd = np.where(t < T / 2, a * t, a * (T - t))
        thdd = np.where(t < T / 2, a, -a)
        return th, thd, thdd
    w = rate_cap
    ta = T - theta / w  # acceleration time (from theta = w (T - ta))
    ta = min(max(ta, 1e-9), T / 2)
    a = w / ta
    th = np.where(t < ta, 0.5 * a * t**2, np.where(t < T - ta, 0.5 * a * ta**2 + w * (t - ta),
                                                    theta - 0.5 * a * (T - t) ** 2))
    thd = np.where(t < ta, a * t, np.where(t < T - ta, w, a * (T - t)))
    thdd = np.where(t < ta, a, np.where(t < T - ta, 0.0, -a))
    return th, thd, thdd


def _rate_cap(problem, axis):
    """Largest rate about ``axis`` that the body-rate limits allow (rad/s)."""
    rl = problem.rate_limit
    cap = np.inf
    if rl is not None and rl.max_rad_s is not None:
        with np.errstate(divide="ignore"):
            cap = float(np.min(np.where(np.abs(axis) > 1e-12, rl.max_rad_s / np.abs(axis),
                                        np.inf)))
    if rl is not None and rl.max_norm_rad_s is not None:
        cap = min(cap, rl.max_norm_rad_s)
    return cap


def _integrate_rates(q0, t, W):
    """Quaternion nodes from rates W held on each interval (exact for constant rates)."""
    Q = [np.asarray(q0, float)]
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        w = 0.5 * (W[k] + W[k + 1])
        n = np.linalg.norm(w)
        dq = quat_from_axis_angle(w / n, n * h) if n > 0 else np.array([0, 0, 0, 1.0])
        Q.append(quat_normalize(quat_mul(Q[-1], dq)))
    return np.array(Q)


def _assemble(problem, plant, label, T, t, Q, W, Wd):
    from attopt.mpc.slew.verify import state_indices
    N = len(t) - 1
    iq, iw, ia = state_indices(plant.x_layout)
    X = np.zeros((N + 1, plant.n_x))
    X[:, iq] = Q
    X[:, iw] = W
    # actuator states: hold their initial values
    x0 = initial_state(problem, plant)
    X[:, ia] = x0[ia]
    # inputs: least-squares inverse of the (input-linear) rate dynamics, clipped to the bounds;
    # actuator states follow by integrating their own dynamics with those inputs
    tm = np.linspace(0, T, N + 1)
    tmap = _torque_map(plant)
    U = np.zeros((N, plant.n_u))
    lo, up = plant.u_layout.lower, plant.u_layout.upper
    for k in range(N):
        G, a0 = tmap(X[k], np.zeros(plant.n_u), tm[k])
        want = 0.5 * (Wd[k] + Wd[k + 1]) - np.asarray(a0).ravel()
        U[k] = np.clip(np.linalg.pinv(np.asarray(G)) @ want, lo, up)
        if ia.size:
            xd = np.asarray(plant.ode(X[k], U[k], tm[k])).ravel()
            X[k + 1, ia] = X[k, ia] + (tm[k + 1] - tm[k]) * xd[ia]
    X[:, ia] = np.clip(X[:, ia], plant.x_layout.lower[ia], plant.x_layout.upper[ia])
    return Guess(label, T, X, U)


def initial_state(problem, plant) -> np.ndarray:
    """The full initial state ``x0`` (q, omega, actuator states at their declared values)."""
    x0 = np.zeros(plant.n_x)
    x0[plant.x_layout["q_BN"]] = problem.initial.attitude.q_BN
    x0[plant.x_layout["omega_B"]] = problem.initial.omega_B
    for part in plant.parts:
        for name, value in part.initial_state.items():
            x0[plant.x_layout[name]] = value
    return x0


def eigenaxis_guess(problem, plant, N: int, T: float | None = None) -> Guess:
    """Eigenaxis bang-bang rotation from ``q_0`` to ``q_f`` (the short way) in time ``T``."""
    q0, qf = problem.initial.attitude.q_BN, problem.final.attitude.q_BN
    axis, theta = quat_to_axis_angle(quat_error(q0, qf))
    T = eigenaxis_time(problem) if T is None else T
    t = np.linspace(0, T, N + 1)
    th, thd, thdd = _profile(T, theta, t, _rate_cap(problem, axis))
    Q = np.array([quat_mul(q0, quat_from_axis_angle(axis, a)) for a in th])
    W = np.outer(thd, axis)
    Wd = np.outer(thdd, axis)
    w0, wf = problem.initial.omega_B, problem.final.omega_B
    W = W + np.outer(1 - t / T, w0) + np.outer(t / T, wf)
    return _assemble(problem, plant, "eigenaxis", T, t, Q, W, Wd)


def perturbed_guesses(problem, plant, N: int, count: int, T: float | None = None,
                      amplitude: float = 0.5, seed: int = 0) -> list:
    """Eigenaxis guess plus ``count - 1`` structured perturbations (see module docstring) on
    ``N`` intervals over ``T`` (s; default the eigenaxis time): each adds a rate
    ``amplitude * peak * sin(pi t / T)`` normal to the eigenaxis, ``amplitude`` being a
    fraction (dimensionless) of the eigenaxis profile's peak rate (rad/s)."""
    base = eigenaxis_guess(problem, plant, N, T)
    guesses = [base]
    if count <= 1:
        return guesses
    q0, qf = problem.initial.attitude.q_BN, problem.final.attitude.q_BN
    axis, theta = quat_to_axis_angle(quat_error(q0, qf))
    T = base.T
    a = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    n1 = np.cross(axis, a)
    n1 /= np.linalg.norm(n1)
    n2 = np.cross(axis, n1)
    dirs = [n1, -n1, n2, -n2]
    rng = np.random.default_rng(seed)
    while len(dirs) < count - 1:
        phi = rng.uniform(0, 2 * np.pi)
        dirs.append(np.cos(phi) * n1 + np.sin(phi) * n2)
    t = np.linspace(0, T, N + 1)
    th, thd, thdd = _profile(T, theta, t, _rate_cap(problem, axis))
    peak = float(np.max(thd))
    for i, n in enumerate(dirs[:count - 1]):
        s = amplitude * peak * np.sin(np.pi * t / T)
        sd = amplitude * peak * np.pi / T * np.cos(np.pi * t / T)
        W = np.outer(thd, axis) + np.outer(s, n)
        Wd = np.outer(thdd, axis) + np.outer(sd, n)
        Q = _integrate_rates(q0, t, W)
        guesses.append(_assemble(problem, plant, f"perturbed{i + 1}", 0.95 * T, t * 0.95, Q,
                                 W / 0.95, Wd / 0.95**2))
    return guesses

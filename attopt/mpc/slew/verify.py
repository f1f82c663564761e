"""A-posteriori verification of a slew: accurate re-integration and fine-grid constraint checks.

The optimiser's controls (piecewise constant) are re-integrated with the adaptive integrator
:func:`attopt.dynamics.integrators.simulate_zoh` at tight tolerances; the *integration defect*
is the largest difference between the re-integrated and the optimiser's states at the nodes
(scaled per block: quaternion components, rad/s relative to the peak rate, actuator states
relative to their bounds). Every path constraint is then evaluated on
the dense re-integrated trajectory, between the nodes too, and the end conditions are checked.

Tolerances are per quantity, relative to its limit: a constraint passes when its largest
violation divided by the size of the bound it violates (per component: cone half-angle in rad,
each axis's rate limit in rad/s, each input's and actuator state's bound in N m, A m^2, N m s,
rad ..., a plant constraint's bound in its own unit) is at most ``tolerance``; the integration
defect is already scaled so; the end rate error is taken relative to the slew's peak rate (the
defect's rate scale) and the end attitude error in rad (an attitude has no limit to scale by).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from attopt.dynamics.integrators import simulate_zoh
from attopt.dynamics.quaternion import quat_angle, quat_error

__all__ = ["Verification", "verify_trajectory", "StateHistory", "state_indices"]


def state_indices(layout):
    """``(q, omega, actuator)`` index arrays of a plant state layout
    (:class:`~attopt.dynamics.plant.Layout`): the attitude quaternion ``q_BN``, the body rate
    ``omega_B`` and every other (actuator) state block, in layout order."""
    idx = np.arange(layout.size)
    act = [idx[layout[b]] for b in layout.names if b not in ("q_BN", "omega_B")]
    return (idx[layout["q_BN"]], idx[layout["omega_B"]],
            np.concatenate(act) if act else np.zeros(0, dtype=int))


class StateHistory(dict):
    """State samples by block name, like :attr:`Solution.x`: ``h['omega_B']`` (K, 3) rad/s.

    ``h.array`` (K, n_x) holds every block side by side in the plant's layout; for code written
    against the former plain array, non-string keys index it (``h[:, 0:4]``) and
    ``numpy.asarray(h)`` returns it (prefer the names).
    """

    def __init__(self, layout, array):
        array = np.asarray(array)
        super().__init__(layout.split(array))
        self.array = array

    def __getitem__(self, key):
        if isinstance(key, str):
            return super().__getitem__(key)
        return self.array[key]

    def __array__(self, dtype=None, copy=None):
        return self.array if dtype is None else self.array.astype(dtype)

    @property
    def shape(self):
        return self.array.shape


@dataclass(frozen=True)
class Verification:
    """Result of :func:`verify_trajectory`.

    Attributes
    ----------
    integration_defect : max scaled node-state difference, optimiser vs re-integration (-)
    final_attitude_error_rad, final_rate_error_rad_s : end-condition errors of the
        re-integrated trajectory
    violations : constraint name -> largest violation on the fine grid (in the constraint's
        unit: rad for cones, rad/s for rates, the constraint's own unit otherwise; 0 if it holds)
    max_constraint_violation : largest of ``violations`` (0 when all hold; mixed units, kept for
        a quick look: the pass/fail test uses ``relative_violations``)
    margins : constraint name -> smallest margin on the fine grid (negative = violated)
    relative_margins, relative_violations : the same divided by the size of the bound, per
        component before the minimum (dimensionless; what ``tolerance`` applies to)
    limits : constraint name -> the smallest bound size it was scaled by (constraint's unit)
    final_rate_error_relative : ``final_rate_error_rad_s`` / the rate scale (the trajectory's
        peak body rate, rad/s)
    t_fine : dense sample times (s), (K,)
    x_fine : the dense re-integrated states by block name (:class:`StateHistory`, like
        ``Solution.x``: ``x_fine['q_BN']`` (K, 4), ``x_fine['omega_B']`` (K, 3) rad/s in B);
        ``X_fine`` is the (K, n_x) array in the plant layout
    tolerance : relative tolerance (dimensionless; rad for the end attitude error)
    passed : the integration defect, the end attitude error, the relative end rate error and
        every relative violation within ``tolerance``
    """

    integration_defect: float
    final_attitude_error_rad: float
    final_rate_error_rad_s: float
    violations: dict
    margins: dict
    max_constraint_violation: float
    t_fine: np.ndarray = field(repr=False)
    x_fine: StateHistory = field(repr=False)
    tolerance: float = 1e-5
    relative_margins: dict = field(default_factory=dict)
    limits: dict = field(default_factory=dict)
    final_rate_error_relative: float = 0.0

    @property
    def relative_violations(self) -> dict:
        """Constraint name -> largest violation relative to its bound (dimensionless)."""
        return {k: max(0.0, -v) for k, v in self.relative_margins.items()}

    @property
    def max_relative_violation(self) -> float:
        """Largest of :attr:`relative_violations` (0 when every constraint holds)."""
        return max(self.relative_violations.values(), default=0.0)

    @property
    def tolerances(self) -> dict:
        """Constraint name -> the violation accepted, in the constraint's unit
        (``tolerance`` x the smallest bound size it is scaled by)."""
        return {k: self.tolerance * lim for k, lim in self.limits.items()}

    @property
    def X_fine(self) -> np.ndarray:
        """The dense re-integrated states side by side, (K, n_x), in the plant layout."""
        return np.asarray(self.x_fine)

    @property
    def passed(self) -> bool:
        tol = self.tolerance
        return bool(self.integration_defect <= tol and self.final_attitude_error_rad <= tol
                    and self.final_rate_error_relative <= tol
                    and self.max_relative_violation <= tol)


def _bound_scale(lo, hi):
    """Per component, the size of a bound pair ``max(|lo|, |hi|)`` over its finite non-zero
    ends (1 in the quantity's unit where neither end is: an unbounded or zero-centred row)."""
    lo, hi = np.abs(np.asarray(lo, dtype=float)), np.abs(np.asarray(hi, dtype=float))
    lo = np.where(np.isfinite(lo), lo, 0.0)
    hi = np.where(np.isfinite(hi), hi, 0.0)
    s = np.maximum(lo, hi)
    return np.where(s > 0, s, 1.0)


def verify_trajectory(problem, plant, t_nodes, X, U, *, q_f, tolerance, samples=12):
    """Verify states ``X`` (N+1, nx) and inputs ``U`` (N, nu) on the grid ``t_nodes`` (s)."""
    X, U = np.asarray(X), np.asarray(U, dtype=float)
    Xr, t_fine, x_fine = simulate_zoh(plant.ode, X[0], t_nodes, U, samples_per_interval=samples)
    iq, iw, ia = state_indices(plant.x_layout)
    w_peak = max(np.max(np.abs(X[:, iw])), 1e-9)
    # rate scale of the end-rate error: the peak rate, or the end rate if larger (rad/s)
    w_scale = max(w_peak, float(np.max(np.abs(problem.final.omega_B))))
    scale = np.ones(plant.n_x)
    scale[iw] = w_peak
    ub = np.abs(plant.x_layout.upper[ia])
    scale[ia] = np.where(np.isfinite(ub) & (ub > 0), ub, np.maximum(np.max(np.abs(X[:, ia]),
                                                                             axis=0), 1.0))
    defect = float(np.max(np.abs(Xr - X) / scale))
    q_end = Xr[-1, iq] / np.linalg.norm(Xr[-1, iq])
    att_err = float(quat_angle(quat_error(q_f, q_end)))
    rate_err = float(np.max(np.abs(Xr[-1, iw] - problem.final.omega_B)))

    margins, rel, limits = {}, {}, {}

    def put(name, m, scale):
        """``m``: margins (K, n) or (K,) in the constraint's unit; ``scale``: bound sizes (n,)."""
        m, scale = np.asarray(m, dtype=float), np.asarray(scale, dtype=float)
        margins[name] = float(np.min(m)) if m.size else 0.0
        rel[name] = float(np.min(m / scale)) if m.size else 0.0
        limits[name] = float(np.min(scale)) if scale.size else 1.0

    q_fine = x_fine[:, iq] / np.linalg.norm(x_fine[:, iq], axis=1, keepdims=True)
    for c in problem.cones:
        put(f"{c.kind.value}:{c.name}", c.margin_rad(q_fine), c.half_angle_rad)
    rl = problem.rate_limit
    if rl is not None and rl.max_rad_s is not None:
        wmax = np.broadcast_to(np.asarray(rl.max_rad_s, dtype=float), (3,))
        put("rate_limit", wmax - np.abs(x_fine[:, iw]), wmax)
    if rl is not None and rl.max_norm_rad_s is not None:
        put("rate_norm_limit", rl.max_norm_rad_s - np.linalg.norm(x_fine[:, iw], axis=1),
            rl.max_norm_rad_s)
    # input bounds and plant constraints (inputs constant per interval)
    ul, uu = plant.u_layout.lower, plant.u_layout.upper
    put("input_bounds", np.minimum(U - ul, uu - U), _bound_scale(ul, uu))
    xl, xu = plant.x_layout.lower[ia], plant.x_layout.upper[ia]
    if len(xl) and np.any(np.isfinite(xl) | np.isfinite(xu)):
        put("actuator_state_bounds", np.minimum(x_fine[:, ia] - xl, xu - x_fine[:, ia]),
            _bound_scale(xl, xu))
    k_of = np.clip(np.searchsorted(t_nodes, t_fine, side="right") - 1, 0, len(U) - 1)
    for c in plant.constraints:  # every dense sample in one mapped call
        G = np.asarray(c.fn.map(len(t_fine))(x_fine.T, np.asarray(U)[k_of].T, t_fine[None, :]))
        lo, hi = np.array(c.lower, dtype=float)[:, None], np.array(c.upper, dtype=float)[:, None]
        put(c.name, np.minimum(G - lo, hi - G).T, _bound_scale(c.lower, c.upper))
    violations = {k: max(0.0, -v) for k, v in margins.items()}
    return Verification(defect, att_err, rate_err, violations, margins,
                        max(violations.values(), default=0.0), t_fine,
                        StateHistory(plant.x_layout, x_fine), tolerance, rel, limits,
                        rate_err / w_scale)

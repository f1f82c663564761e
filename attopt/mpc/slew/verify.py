"""A-posteriori verification of a slew: accurate re-integration and fine-grid constraint checks.

The optimiser's controls (piecewise constant) are re-integrated with the adaptive integrator
:func:`attopt.dynamics.integrators.simulate_zoh` at tight tolerances; the *integration defect*
is the largest difference between the re-integrated and the optimiser's states at the nodes
(scaled per block: quaternion components, rad/s relative to the peak rate, actuator states
relative to their bounds). Every path constraint is then evaluated on
the dense re-integrated trajectory, between the nodes too, and the end conditions are checked.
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
    max_constraint_violation : largest of ``violations`` (0 when all hold)
    margins : constraint name -> smallest margin on the fine grid (negative = violated)
    t_fine : dense sample times (s), (K,)
    x_fine : the dense re-integrated states by block name (:class:`StateHistory`, like
        ``Solution.x``: ``x_fine['q_BN']`` (K, 4), ``x_fine['omega_B']`` (K, 3) rad/s in B);
        ``X_fine`` is the (K, n_x) array in the plant layout
    passed : all of the above within ``tolerance``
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

    @property
    def X_fine(self) -> np.ndarray:
        """The dense re-integrated states side by side, (K, n_x), in the plant layout."""
        return np.asarray(self.x_fine)

    @property
    def passed(self) -> bool:
        tol = self.tolerance
        return bool(self.integration_defect <= tol and self.final_attitude_error_rad <= tol
                    and self.final_rate_error_rad_s <= tol * max(1.0, 1.0)
                    and self.max_constraint_violation <= tol)


def verify_trajectory(problem, plant, t_nodes, X, U, *, q_f, tolerance, samples=12):
    """Verify states ``X`` (N+1, nx) and inputs ``U`` (N, nu) on the grid ``t_nodes`` (s)."""
    X = np.asarray(X)
    Xr, t_fine, x_fine = simulate_zoh(plant.ode, X[0], t_nodes, U, samples_per_interval=samples)
    iq, iw, ia = state_indices(plant.x_layout)
    w_peak = max(np.max(np.abs(X[:, iw])), 1e-9)
    scale = np.ones(plant.n_x)
    scale[iw] = w_peak
    ub = np.abs(plant.x_layout.upper[ia])
    scale[ia] = np.where(np.isfinite(ub) & (ub > 0), ub, np.maximum(np.max(np.abs(X[:, ia]),
                                                                             axis=0), 1.0))
    defect = float(np.max(np.abs(Xr - X) / scale))
    q_end = Xr[-1, iq] / np.linalg.norm(Xr[-1, iq])
    att_err = float(quat_angle(quat_error(q_f, q_end)))
    rate_err = float(np.max(np.abs(Xr[-1, iw] - problem.final.omega_B)))

    margins = {}
    q_fine = x_fine[:, iq] / np.linalg.norm(x_fine[:, iq], axis=1, keepdims=True)
    for c in problem.cones:
        margins[f"{c.kind.value}:{c.name}"] = float(np.min(c.margin_rad(q_fine)))
    rl = problem.rate_limit
    if rl is not None and rl.max_rad_s is not None:
        margins["rate_limit"] = float(np.min(rl.max_rad_s - np.abs(x_fine[:, iw])))
    if rl is not None and rl.max_norm_rad_s is not None:
        margins["rate_norm_limit"] = float(rl.max_norm_rad_s
                                           - np.max(np.linalg.norm(x_fine[:, iw], axis=1)))
    # input bounds and plant constraints (inputs constant per interval)
    ul, uu = plant.u_layout.lower, plant.u_layout.upper
    margins["input_bounds"] = float(np.min(np.minimum(U - ul, uu - U))) if U.size else 0.0
    xl, xu = plant.x_layout.lower[ia], plant.x_layout.upper[ia]
    if len(xl) and np.any(np.isfinite(xl) | np.isfinite(xu)):
        margins["actuator_state_bounds"] = float(np.min(np.minimum(x_fine[:, ia] - xl,
                                                                   xu - x_fine[:, ia])))
    k_of = np.clip(np.searchsorted(t_nodes, t_fine, side="right") - 1, 0, len(U) - 1)
    for c in plant.constraints:  # every dense sample in one mapped call
        G = np.asarray(c.fn.map(len(t_fine))(x_fine.T, np.asarray(U)[k_of].T, t_fine[None, :]))
        lo, hi = np.array(c.lower, dtype=float)[:, None], np.array(c.upper, dtype=float)[:, None]
        margins[c.name] = float(np.min(np.minimum(G - lo, hi - G)))
    violations = {k: max(0.0, -v) for k, v in margins.items()}
    return Verification(defect, att_err, rate_err, violations, margins,
                        max(violations.values(), default=0.0), t_fine,
                        StateHistory(plant.x_layout, x_fine), tolerance)

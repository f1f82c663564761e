"""A-posteriori verification of a slew: accurate re-integration and fine-grid constraint checks.

The optimiser's controls (piecewise constant) are re-integrated with the adaptive integrator
:func:`attopt.dynamics.integrators.simulate_zoh` at tight tolerances; the *integration defect*
is the largest difference between the re-integrated and the optimiser's states at the nodes (scaled per block: quaternion components, rad/s relative to the
peak rate, actuator states relative to their bounds). Every path constraint is then evaluated on
the dense re-integrated trajectory, between the nodes too, and the end conditions are checked.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from attopt.dynamics.integrators import simulate_zoh
from attopt.dynamics.quaternion import quat_angle, quat_error

__all__ = ["Verification", "verify_trajectory"]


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
    t_fine, x_fine : the dense re-integrated trajectory (s; states in the plant layout)
    passed : all of the above within ``tolerance``
    """

    integration_defect: float
    final_attitude_error_rad: float
    final_rate_error_rad_s: float
    violations: dict
    margins: dict
    max_constraint_violation: float
    t_fine: np.ndarray = field(repr=False)
    x_fine: np.ndarray = field(repr=False)
    tolerance: float = 1e-5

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
    w_peak = max(np.max(np.abs(X[:, 4:7])), 1e-9)
    scale = np.ones(plant.n_x)
    scale[4:7] = w_peak
    ub = np.abs(plant.x_layout.upper[7:])
    scale[7:] = np.where(np.isfinite(ub) & (ub > 0), ub, np.maximum(np.max(np.abs(X[:, 7:]),
                                                                             axis=0), 1.0))
    defect = float(np.max(np.abs(Xr - X) / scale))
    q_end = Xr[-1, 0:4] / np.linalg.norm(Xr[-1, 0:4])
    att_err = float(quat_angle(quat_error(q_f, q_end)))
    rate_err = float(np.max(np.abs(Xr[-1, 4:7] - problem.final.omega_B)))

    margins = {}
    q_fine = x_fine[:, 0:4] / np.linalg.norm(x_fine[:, 0:4], axis=1, keepdims=True)
    for c in problem.cones:
        margins[f"{c.kind.value}:{c.name}"] = float(np.min(c.margin_rad(q_fine)))
    rl = problem.rate_limit
    if rl is not None and rl.max_rad_s is not None:
        margins["rate_limit"] = float(np.min(rl.max_rad_s - np.abs(x_fine[:, 4:7])))
    if rl is not None and rl.max_norm_rad_s is not None:
        margins["rate_norm_limit"] = float(rl.max_norm_rad_s
                                           - np.max(np.linalg.norm(x_fine[:, 4:7], axis=1)))
    # input bounds and plant constraints (inputs constant per interval)
    ul, uu = plant.u_layout.lower, plant.u_layout.upper
    margins["input_bounds"] = float(np.min(np.minimum(U - ul, uu - U))) if U.size else 0.0
    xl, xu = plant.x_layout.lower[7:], plant.x_layout.upper[7:]
    if len(xl) and np.any(np.isfinite(xl) | np.isfinite(xu)):
        margins["actuator_state_bounds"] = float(np.min(np.minimum(x_fine[:, 7:] - xl,
                                                                   xu - x_fine[:, 7:])))
    for c in plant.constraints:
        vals = []
        k_of = np.clip(np.searchsorted(t_nodes, t_fine, side="right") - 1, 0, len(U) - 1)
        for i in range(0, len(t_fine)):
            g = np.asarray(c.fn(x_fine[i], U[k_of[i]], t_fine[i])).ravel()
            vals.append(np.min(np.minimum(g - np.array(c.lower), np.array(c.upper) - g)))
        margins[c.name] = float(np.min(vals))
    violations = {k: max(0.0, -v) for k, v in margins.items()}
    return Verification(defect, att_err, rate_err, violations, margins,
                        max(violations.values(), default=0.0), t_fine, x_fine, tolerance)

"""Truth simulator: the plant integrated over one control period by a compiled RK4 fold.

One control period of ``dt_s`` (s) is ``substeps`` classical RK4 steps of ``h = dt_s /
substeps``, compiled once as a ``casadi.mapaccum`` of one SX RK4 step
(:func:`attopt.dynamics.integrators.rk4_step_function`): the period function
``F(x0, U, t0) -> (xf, X)`` takes the inputs of every sub-step as the columns of ``U`` (n_u x
substeps; a zero-order hold at the control rate repeats one column, a thruster's PWM pulse
switches within the period at sub-step resolution) and returns the end state and the state
after each sub-step. Consecutive periods chain exactly (RK4 is a one-step method: no state
besides ``x`` is carried), so a run is one continuous fixed-step integration.

Quaternion renormalisation policy
---------------------------------
The ODE does not renormalise ``q_BN`` (its norm is a first integral of the exact kinematics;
RK4 drifts by O(h^4) per step). :meth:`TruthSimulator.advance` projects ``q_BN`` back onto the
unit sphere **once per control period**, after the RK4 fold, and records the largest norm
defect it removed (:attr:`TruthSimulator.max_norm_defect`). The projection changes the attitude
by nothing (it only rescales) and the state's other components are untouched; the defect is
checked in the tests to stay below 1e-12 per period at the default step.

Verification: :meth:`TruthSimulator.reference` integrates the same inputs with the adaptive
Dormand-Prince integrator of :func:`attopt.dynamics.integrators.simulate_zoh` (one continuous
integration, error independent of the number of periods).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from attopt.dynamics.integrators import rk4_step_function, simulate_zoh
from attopt.dynamics.plant import Plant
from attopt.errors import NonFiniteError, SpecError

__all__ = ["TruthSimulator", "DEFAULT_MAX_STEP_S", "default_substeps"]

#: default largest RK4 step (s); justified by the convergence test in tests/test_simulation.py
#: (tumbling 4-wheel spacecraft at 10 deg/s: 3e-12 rad attitude error after 60 s at 0.02 s)
DEFAULT_MAX_STEP_S = 0.02


def default_substeps(dt_s: float, max_step_s: float = DEFAULT_MAX_STEP_S) -> int:
    """Smallest number of RK4 sub-steps per control period ``dt_s`` (s) with ``h <= max_step_s``."""
    return max(1, int(np.ceil(dt_s / max_step_s - 1e-9)))


class TruthSimulator:
    """Fixed-step RK4 truth integration of ``plant`` over control periods of ``dt_s`` (s).

    Parameters
    ----------
    plant : the assembled plant (state ``plant.x_layout``, input ``plant.u_layout``, SI)
    dt_s : control period (s)
    substeps : RK4 steps per period (default :func:`default_substeps`)
    renormalise : project ``q_BN`` onto the unit sphere after every period (the policy above)
    """

    def __init__(self, plant: Plant, dt_s: float, substeps: int | None = None, *,
                 renormalise: bool = True):
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise SpecError(f"must be a positive number of seconds, got {dt_s!r}", field="dt_s")
        substeps = default_substeps(dt_s) if substeps is None else int(substeps)
        if substeps < 1:
            raise SpecError(f"must be >= 1, got {substeps}", field="substeps")
        self.plant = plant
        self.dt_s = float(dt_s)
        self.substeps = substeps
        self.h_s = self.dt_s / substeps
        self.renormalise = renormalise
        self.max_norm_defect = 0.0
        self._q = plant.x_layout["q_BN"]
        one = rk4_step_function(plant.ode, 1, name="truth_rk4")
        acc = one.mapaccum("truth_fold", substeps)
        nx, nu = plant.n_x, plant.n_u
        x0 = ca.MX.sym("x0", nx)
        U = ca.MX.sym("U", nu, substeps)
        t0 = ca.MX.sym("t0")
        ts = t0 + ca.DM(np.arange(substeps)).T * self.h_s
        X = acc(x0, U, ts, ca.DM.ones(1, substeps) * self.h_s)
        F = ca.Function("truth_period", [x0, U, t0], [X[:, -1], X], ["x0", "U", "t0"],
                        ["xf", "X"])
        # an SX expansion evaluates several times faster in CasADi's virtual machine; keep the
        # MX fold for long periods (expression size grows with the sub-steps)
        self.period_function = F.expand() if substeps <= 64 else F
        self._end = ca.Function("truth_period_end", [x0, U, t0], [X[:, -1]])
        if substeps <= 64:
            self._end = self._end.expand()

    def advance(self, x, U, t0_s: float) -> np.ndarray:
        """State after one period from ``x`` at ``t0_s`` (s) with sub-step inputs ``U``
        (n_u x substeps, or (n_u,) held over the period); ``q_BN`` renormalised per the policy."""
        U = np.asarray(U, dtype=float)
        if U.ndim == 1:
            U = np.repeat(U[:, None], self.substeps, axis=1)
        xf = self._end(x, U, t0_s).full().ravel()
        if not np.isfinite(xf.sum()):
            raise NonFiniteError(f"truth state became non-finite in the period starting at "
                                 f"t = {t0_s:g} s")
        if self.renormalise:
            n = float(np.sqrt(xf[self._q] @ xf[self._q]))
            d = abs(n - 1.0)
            if d > self.max_norm_defect:
                self.max_norm_defect = d
            xf[self._q] /= n
        return xf

    def run_open_loop(self, x0, U_periods, t0_s: float = 0.0) -> np.ndarray:
        """States at the period boundaries for held inputs ``U_periods`` (K, n_u): (K+1, n_x)."""
        U_periods = np.atleast_2d(np.asarray(U_periods, dtype=float))
        out = [np.asarray(x0, dtype=float)]
        for k, u in enumerate(U_periods):
            out.append(self.advance(out[-1], u, t0_s + k * self.dt_s))
        return np.array(out)

    def reference(self, x0, U_periods, t0_s: float = 0.0, rtol: float = 1e-12,
                  atol: float = 1e-13) -> np.ndarray:
        """Adaptive (Dormand-Prince) reference of :meth:`run_open_loop`: (K+1, n_x)."""
        U_periods = np.atleast_2d(np.asarray(U_periods, dtype=float))
        t = t0_s + self.dt_s * np.arange(len(U_periods) + 1)
        X, _, _ = simulate_zoh(self.plant.ode, x0, t, U_periods, samples_per_interval=1,
                               rtol=rtol, atol=atol)
        return X

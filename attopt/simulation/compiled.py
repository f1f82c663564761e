"""The perfect-knowledge PD loop compiled whole: one CasADi function per control period,
folded over many periods with ``mapaccum`` (the fast path of the benchmark).

One period (the same maths as :class:`~attopt.simulation.loop.ClosedLoop` with truth
navigation, :class:`~attopt.simulation.controllers.MRPFeedback` holding an inertial target
without integral term, the ``"pinv"`` wheel allocation and the wheel hardware limits)::

    sigma   = MRP of q_ref^-1 (x) q (short way)            # attitude_error
    T_B     = -(K sigma + P omega)                           # mrpFeedback, omega_RN = 0, Ki = 0
    tau_w   = clip(-A^+ T_B, torque-speed line and |tau| <= tau_max, momentum limit)
    x_next  = RK4 fold of the plant over dt (substeps), q_BN renormalised

so a whole run is a handful of calls into CasADi's virtual machine instead of a Python loop
per period. ``tests/test_simulation.py`` checks it against the Python loop.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from attopt.dynamics.integrators import rk4_states
from attopt.errors import NonFiniteError, SpecError
from attopt.simulation.fastpath import mrp_error_expr, wheel_torque_bounds_expr

__all__ = ["CompiledPDLoop"]


class CompiledPDLoop:
    """Compiled PD + wheels loop of ``plant`` (see the module docstring).

    Parameters
    ----------
    plant : plant with a ``wheels`` part (state ``h_w``, input ``tau_w``) and nothing else
        commanded
    wheels : the :class:`~attopt.actuators.wheels.WheelArraySpec`
    K, P : mrpFeedback gains (N m, N m s); q_ref_BN : the target (scalar last)
    dt_s, substeps : control period (s) and RK4 steps per period
    chunk : periods per compiled call
    """

    def __init__(self, plant, wheels, K, P, q_ref_BN, dt_s, substeps, chunk: int = 500):
        if plant.u_layout.names != ("tau_w",):
            raise SpecError("the compiled PD loop drives wheels only (inputs 'tau_w'), got "
                            f"{plant.u_layout.names}", field="plant")
        xl = plant.x_layout
        x, t0 = ca.SX.sym("x", plant.n_x), ca.SX.sym("t0")
        q, w, h = x[xl["q_BN"]], x[xl["omega_B"]], x[xl["h_w"]]
        sigma = mrp_error_expr(q_ref_BN, q)
        T = -(K * sigma + P * w)
        A = np.asarray(wheels.axes_B, dtype=float)
        u = -ca.DM(np.linalg.pinv(A)) @ T
        lo, hi = wheel_torque_bounds_expr(wheels, h, w)
        u = ca.fmin(ca.fmax(u, lo), hi)
        hmax = ca.DM(wheels.max_momentum_Nms)
        u = ca.if_else((h >= hmax) * (u > 0) + (h <= -hmax) * (u < 0), 0, u)
        xn = rk4_states(plant.ode, x, u, t0, dt_s, substeps)[-1]
        qn = xn[xl["q_BN"]]
        xn = ca.vertcat(qn / ca.norm_2(qn), xn[xl["q_BN"].stop:])
        self.period = ca.Function("pd_period", [x, t0], [xn, u, T], ["x", "t0"],
                                  ["x_next", "tau_w", "torque_B"])
        self.chunk = int(chunk)
        self._fold = self.period.mapaccum("pd_fold", self.chunk)
        self.dt_s = float(dt_s)
        self.plant = plant

    def run(self, x0, periods: int, t0_s: float = 0.0):
        """``(t (K+1,), X (K+1, n_x), U (K, n_u), T (K, 3))`` after ``periods`` periods."""
        x = np.asarray(x0, dtype=float)
        Xs, Us, Ts = [x[None, :]], [], []
        done = 0
        while done < periods:
            n = min(self.chunk, periods - done)
            ts = t0_s + self.dt_s * (done + np.arange(self.chunk))
            X, U, T = self._fold(x, ts[None, :])
            X, U, T = (np.asarray(a).T[:n] for a in (X, U, T))
            Xs.append(X)
            Us.append(U)
            Ts.append(T)
            x = X[-1]
            done += n
        X = np.vstack(Xs)
        if not np.all(np.isfinite(X)):
            raise NonFiniteError("the compiled loop produced non-finite states")
        return (t0_s + self.dt_s * np.arange(periods + 1), X, np.vstack(Us), np.vstack(Ts))

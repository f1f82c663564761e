"""The safe law of the NMPC's failure handling: rate damping within the actuator limits.

``omega_dot = f0(x, t) + B_w(x, t) u`` is the body-rate row of ``plant.ode`` linearised in ``u``
at ``u = 0`` (exact for wheels, CMGs at fixed gimbal angles, magnetorquers and thrusters, whose
torques are linear in their inputs). The law asks for ``omega_dot = -k omega_B`` (``k`` =
``FallbackLaw.rate_gain_1_s``, 1/s): ``u = pinv(B_w) (-k omega_B - f0)``, then scales ``u``
uniformly (direction kept) so that ``u_lo <= u <= u_up`` (``plant.u_layout`` bounds). For an
under-actuated set (magnetorquers) the pseudo-inverse gives the least-squares torque.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["SafeLaw"]


class SafeLaw:
    """``SafeLaw(plant, gain)(x, t) -> u`` (module docstring); ``function`` is the CasADi
    ``Function('safe_law_model', [x, t], [f0, B_w])``."""

    def __init__(self, plant, rate_gain_1_s: float):
        x, u, t = ca.SX.sym("x", plant.n_x), ca.SX.sym("u", plant.n_u), ca.SX.sym("t")
        wd = plant.ode(x, u, t)[plant.x_layout["omega_B"]]
        Bw = ca.jacobian(wd, u)
        self.function = ca.Function("safe_law_model", [x, t],
                                    [ca.substitute(wd, u, ca.DM.zeros(plant.n_u)),
                                     ca.substitute(Bw, u, ca.DM.zeros(plant.n_u))],
                                    ["x", "t"], ["f0", "B_w"])
        self.k = float(rate_gain_1_s)
        self.lo, self.up = plant.u_layout.lower, plant.u_layout.upper
        self.iw = plant.x_layout["omega_B"]

    def __call__(self, x, t) -> np.ndarray:
        """Input (``plant.u_layout`` order, SI) for state ``x`` at time ``t`` (s); zero if the
        model is not finite there."""
        f0, Bw = (np.asarray(v, float) for v in self.function(x, t))
        if not (np.all(np.isfinite(f0)) and np.all(np.isfinite(Bw))):
            return np.clip(np.zeros(self.lo.size), self.lo, self.up)
        w = np.asarray(x, float)[self.iw]
        u = np.linalg.pinv(Bw, rcond=1e-9) @ (-self.k * w - f0.ravel())
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(u > 0, self.up / u, np.where(u < 0, self.lo / u, np.inf))
        a = min(1.0, float(np.min(ratio, initial=np.inf)))
        u = np.clip(max(a, 0.0) * u, self.lo, self.up)
        return np.where(np.isfinite(u), u, 0.0)

"""Reaction-wheel torque allocation (exact QP, :mod:`.qp` backends) for a :class:`WheelArraySpec`.

The body torque of the motors is ``T_B = -A tau_w`` (:mod:`attopt.actuators.wheels`), so the
effectiveness matrix is ``M = -A``. The command ``T_B`` is the torque the wheels must exert on
the body (N m, B); gyroscopic terms and friction compensation are the controller's business.
The notes' law ``hdot_r = -A^* (M_c + omega x A h_r)`` is the unconstrained case with
``T_B = M_c + omega x A h_r`` (``M_c`` the control torque of the notes' Euler equation).

Limits per call: the motor torque limit, the torque-speed characteristic at the current wheel
speeds, and (with ``dt_s``) the momentum limit over the next step
``-h_max <= h_w + tau_w dt <= h_max``; the resulting interval always contains 0 (the allocator
never forces a wheel to brake; that is momentum management's job).

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section
"Inertia and reaction wheels" (p. 42); see docs/references.md.
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from attopt.actuators.wheels import WheelArraySpec
from attopt.actuators import ActuatorKind
from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.mpc.allocation.core import AllocationResult, QPAllocator, Saturation

__all__ = ["WheelAllocator"]


class WheelAllocator:
    """Minimum-effort wheel torques ``tau_w`` (N m) for a commanded body torque (N m, B).

    Parameters
    ----------
    spec : the wheel array
    weights : effort weights per wheel (default 1: minimum ``sum tau_w^2``, i.e. the
        pseudo-inverse whenever no limit is active)
    dt_s : control step (s) for the momentum limit; ``None`` ignores the momentum limit
    saturation : :class:`Saturation` policy for torques the wheels cannot give
    **qp_options : passed to :class:`QPAllocator` (``eps``, ``max_iter``, ``tolerance``)
    """

    #: actuator kinds this allocator handles
    kind = ActuatorKind.WHEELS

    def __init__(self, spec: WheelArraySpec, *, weights=None, dt_s: float | None = None,
                 saturation: Saturation = Saturation.SCALE, **qp_options):
        if not isinstance(spec, WheelArraySpec):
            raise SpecError(f"expected a WheelArraySpec, got {type(spec).__name__}", field="spec")
        if dt_s is not None:
            if not isinstance(dt_s, numbers.Real) or not (math.isfinite(dt_s) and dt_s > 0):
                raise SpecError(f"dt_s must be a positive number (s), got {dt_s!r}",
                                field="dt_s")
            dt_s = float(dt_s)
        self.spec = spec
        self.dt_s = dt_s
        tmax = spec.max_torque_Nm
        self.qp = QPAllocator(-spec.axes_B, -tmax, tmax, weights=weights, saturation=saturation,
                              **qp_options)

    def limits(self, h_w=None, omega_B=None) -> tuple[np.ndarray, np.ndarray]:
        """Motor torque interval ``[lo, hi]`` (N m) per wheel at momenta ``h_w`` (N m s)."""
        spec = self.spec
        if h_w is None:
            return -spec.max_torque_Nm, spec.max_torque_Nm.copy()
        h = np.asarray(h_w, dtype=float)
        if h.shape != (spec.n,):
            raise DimensionError(f"expected {spec.n} wheel momenta, got shape {h.shape}")
        w = np.zeros(3) if omega_B is None else np.asarray(omega_B, dtype=float)
        if w.shape != (3,):
            raise DimensionError(f"omega_B must have 3 components, got shape {w.shape}")
        if not (np.all(np.isfinite(h)) and np.all(np.isfinite(w))):
            raise NonFiniteError(f"wheel momenta {h.tolist()} or body rate {w.tolist()} not "
                                 "finite: the wheel limits cannot be evaluated")
        lo, hi = spec.torque_bounds(h, w)
        if self.dt_s is not None:
            hmax = spec.max_momentum_Nms
            hi = np.minimum(hi, np.maximum((hmax - h) / self.dt_s, 0.0))
            lo = np.maximum(lo, np.minimum((-hmax - h) / self.dt_s, 0.0))
        return lo, hi

    def allocate(self, torque_B, h_w=None, omega_B=None) -> AllocationResult:
        """Wheel torques for body torque ``torque_B`` (N m, B).

        Parameters
        ----------
        torque_B : commanded torque of the wheels on the body (3,), N m in B
        h_w : current wheel momenta (n,), N m s; enables the speed-dependent limits
        omega_B : body rate (3,), rad/s, for the relative wheel speed (default 0)

        Returns
        -------
        AllocationResult
            ``u`` = motor torques ``tau_w`` (N m), ``achieved = -A tau_w``.
        """
        if h_w is None:
            return self.qp.allocate(torque_B)
        lo, hi = self.limits(h_w, omega_B)
        return self.qp.allocate(torque_B, lower=lo, upper=hi)

    def pinv_clipped(self, torque_B, h_w=None, omega_B=None) -> np.ndarray:
        """The classic baseline: ``clip(-A^* T_B)`` to the same limits (N m)."""
        lo, hi = self.limits(h_w, omega_B)
        return self.qp.pinv_clipped(torque_B, lower=lo, upper=hi)

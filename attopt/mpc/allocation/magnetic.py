"""Magnetorquer allocation, alone or together with reaction wheels (hybrid).

Commands ``u = [d (k coil dipoles, A m^2), tau_w (n wheel motor torques, N m)]`` give the body
torque ``M(B_B) u = -[B_B x] C d - A tau_w`` (``m x B = -B x m``). ``M`` changes with the field,
so it is passed at every call and written into the QP (matrix values only, the
sparsity is fixed). Magnetorquers alone can never give the torque component along ``B``: the
allocator then returns the least-error answer, which with no dipole limit active is the notes'
cross-product law ``m = B x T / |B|^2``. With wheels the set is fully actuated (for x/y coils
and a z wheel this is the notes' hybrid law, exactly, while ``B_z != 0``).

Default effort weights ``1 / limit^2``: every actuator's effort counts relative to its range.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section
"Magnetic actuators" (p. 53); see docs/references.md.
"""
from __future__ import annotations

import numpy as np

from attopt.actuators.magnetorquers import MagnetorquerArraySpec
from attopt.actuators.wheels import WheelArraySpec
from attopt.dynamics.quaternion import skew
from attopt.actuators import ActuatorKind
from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.mpc.allocation.core import AllocationResult, QPAllocator, Saturation

__all__ = ["MagneticAllocator"]


class MagneticAllocator:
    """Coil dipoles (and wheel torques) for a commanded body torque in the current field.

    Parameters
    ----------
    mtq : the magnetorquer set
    wheels : optional wheel array used together with the coils
    weights : effort weights for ``[d, tau_w]`` (default ``1 / limit^2``)
    saturation : :class:`Saturation` policy when the torque cannot be given
    **qp_options : passed to :class:`QPAllocator`
    """

    #: actuator kinds this allocator handles
    kind = ActuatorKind.MAGNETORQUERS | ActuatorKind.WHEELS

    def __init__(self, mtq: MagnetorquerArraySpec, wheels: WheelArraySpec | None = None, *,
                 weights=None, saturation: Saturation = Saturation.SCALE, **qp_options):
        if not isinstance(mtq, MagnetorquerArraySpec):
            raise SpecError(f"expected a MagnetorquerArraySpec, got {type(mtq).__name__}", field="mtq")
        if wheels is not None and not isinstance(wheels, WheelArraySpec):
            raise SpecError(f"expected a WheelArraySpec, got {type(wheels).__name__}",
                            field="wheels")
        self.mtq, self.wheels = mtq, wheels
        lim = np.asarray(mtq.max_dipole_Am2)
        if wheels is not None:
            lim = np.r_[lim, wheels.max_torque_Nm]
        self.n_coils = mtq.n
        w = 1.0 / lim**2 if weights is None else weights
        B0 = np.array([1e-5, 2e-5, 3e-5])  # placeholder field; replaced at the first call
        self.qp = QPAllocator(self._matrix(B0), -lim, lim, weights=w, saturation=saturation,
                              **qp_options)

    def _matrix(self, B_B):
        M = -skew(B_B) @ self.mtq.axes_B
        if self.wheels is not None:
            M = np.hstack([M, -self.wheels.axes_B])
        return M

    def allocate(self, torque_B, field_B) -> AllocationResult:
        """Commands for body torque ``torque_B`` (N m, B) in the field ``field_B`` (T, B).

        Returns
        -------
        AllocationResult
            ``u = [d (A m^2), tau_w (N m)]``; see :meth:`split`.
        """
        B = np.asarray(field_B, dtype=float)
        if B.shape != (3,):
            raise DimensionError(f"field_B must have 3 components, got {B.shape}")
        if not np.all(np.isfinite(B)):
            raise NonFiniteError("field_B is not finite")
        return self.qp.allocate(torque_B, M=self._matrix(B))

    def split(self, result: AllocationResult):
        """``(coil dipoles [A m^2], body dipole m_B [A m^2], wheel torques [N m] or None)``."""
        d = result.u[:self.n_coils]
        tau = result.u[self.n_coils:] if self.wheels is not None else None
        return d, self.mtq.dipole_B(d), tau

"""Thruster allocation: non-negative, limited thrusts for a commanded torque (and force).

``M = R`` (torque only, k = 3) or ``M = [R; D]`` (torque and force, k = 6); limits
``0 <= F <= F_max``; effort either the propellant mass flow ``sum F / (Isp g0)`` (default, a
linear cost; a 1e-6 relative quadratic term keeps the answer unique) or ``sum F^2``.
"""
from __future__ import annotations

import enum

import numpy as np

from attopt.actuators.thrusters import G0, ThrusterArraySpec
from attopt.actuators import ActuatorKind
from attopt.errors import DimensionError, SpecError
from attopt.mpc.allocation.core import AllocationResult, QPAllocator, Saturation

__all__ = ["ThrusterAllocator", "ThrusterEffort"]


class ThrusterEffort(enum.Enum):
    """Effort the thruster allocator minimises."""

    PROPELLANT = "propellant"
    QUADRATIC = "quadratic"


class ThrusterAllocator:
    """Thrusts ``F`` (N) for a commanded body torque (N m, B), optionally with a force (N, B).

    Parameters
    ----------
    spec : the thruster set
    include_force : also allocate the body force (target of 6 components ``[T_B, F_B]``)
    effort : :class:`ThrusterEffort`
    saturation : :class:`Saturation` policy for commands beyond the thrusters' reach
    **qp_options : passed to :class:`QPAllocator`
    """

    #: actuator kinds this allocator handles
    kind = ActuatorKind.THRUSTERS

    def __init__(self, spec: ThrusterArraySpec, *, include_force: bool = False,
                 effort: ThrusterEffort = ThrusterEffort.PROPELLANT,
                 saturation: Saturation = Saturation.SCALE, **qp_options):
        if not isinstance(spec, ThrusterArraySpec):
            raise SpecError(f"expected a ThrusterArraySpec, got {type(spec).__name__}",
                            field="spec")
        if not isinstance(effort, ThrusterEffort):
            raise SpecError(f"effort must be a ThrusterEffort, got {effort!r}", field="effort")
        self.spec = spec
        M = spec.torque_matrix
        if include_force:
            M = np.vstack([M, spec.force_matrix])
        self.k = M.shape[0]
        fmax = spec.max_thrust_N
        if effort is ThrusterEffort.PROPELLANT:
            lin = 1.0 / (spec.isp_s * G0)
            quad = 1e-6 * lin / fmax
        else:
            lin, quad = None, None
        self.qp = QPAllocator(M, 0.0, fmax, weights=quad, linear_weights=lin,
                              saturation=saturation, **qp_options)

    def allocate(self, torque_B, force_B=None) -> AllocationResult:
        """Thrusts for ``torque_B`` (3,), N m, and with ``include_force`` ``force_B`` (3,), N.

        Returns
        -------
        AllocationResult
            ``u`` = thrusts (N), ``achieved = M F``.
        """
        if self.k == 6:
            try:
                parts = [np.asarray(v, dtype=float) for v in
                         (torque_B, np.zeros(3) if force_B is None else force_B)]
            except (TypeError, ValueError):
                parts = None
            if parts is None or any(p.shape != (3,) for p in parts):
                raise DimensionError(f"torque_B and force_B must be 3 numbers each, got "
                                     f"{torque_B!r}, {force_B!r}", field="target")
            return self.qp.allocate(np.concatenate(parts))
        if force_B is not None:
            raise DimensionError("this allocator was built without include_force",
                                 field="force_B")
        return self.qp.allocate(torque_B)

    def propellant_rate(self, result: AllocationResult) -> float:
        """Propellant mass flow of an allocation (kg/s)."""
        return float(self.spec.propellant_rate(result.u))

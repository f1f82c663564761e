"""CMG gimbal-rate allocation, linearised about the current gimbal angles.

At gimbal angles ``delta`` the body torque of gimbal rates ``delta_dot`` is ``-B(delta)
delta_dot`` (:mod:`attopt.actuators.cmg`), so ``M = -B(delta)``, rewritten into the QP
at every call; limits ``|delta_dot| <= max_gimbal_rate``. Away from singularity and with no rate
limit active the answer is the pseudo-inverse steering law; near a singularity the commanded
torque may be beyond reach along the singular direction and the allocator returns the
direction-preserving scaled or least-error answer (finite, never NaN) instead of the huge rates
of the pseudo-inverse. It does not escape singularities by itself: combine with null motion
(:func:`attopt.actuators.cmg.steer_null_motion`) or the slew solver's singularity bound.
"""
from __future__ import annotations


from attopt.actuators.cmg import CMGArraySpec
from attopt.actuators import ActuatorKind
from attopt.errors import SpecError
from attopt.mpc.allocation.core import AllocationResult, QPAllocator, Saturation

__all__ = ["CMGAllocator"]


class CMGAllocator:
    """Gimbal rates (rad/s) for a commanded body torque (N m, B) at the current gimbal angles.

    Parameters
    ----------
    spec : the CMG array
    weights : effort weights per gimbal (default 1: minimum ``sum delta_dot^2``)
    saturation : :class:`Saturation` policy
    **qp_options : passed to :class:`QPAllocator`
    """

    #: actuator kinds this allocator handles
    kind = ActuatorKind.CMG

    def __init__(self, spec: CMGArraySpec, *, weights=None,
                 saturation: Saturation = Saturation.SCALE, **qp_options):
        if not isinstance(spec, CMGArraySpec):
            raise SpecError(f"expected a CMGArraySpec, got {type(spec).__name__}", field="spec")
        self.spec = spec
        r = spec.max_gimbal_rate_rad_s
        self.qp = QPAllocator(-spec.jacobian(spec.gimbal_angles_rad), -r, r, weights=weights,
                              saturation=saturation, **qp_options)

    def allocate(self, torque_B, delta) -> AllocationResult:
        """Gimbal rates for ``torque_B`` (3,), N m in B, at gimbal angles ``delta`` (n,), rad.

        Returns
        -------
        AllocationResult
            ``u = delta_dot`` (rad/s), ``achieved = -B(delta) delta_dot``; the measure
            :meth:`CMGArraySpec.singularity_measure` tells how close the set is to singular.
        """
        return self.qp.allocate(torque_B, M=-self.spec.jacobian(delta))

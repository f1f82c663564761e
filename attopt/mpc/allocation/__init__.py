"""Control allocation: actuator commands for a commanded body torque (and force).

All allocators share :class:`QPAllocator` (exact minimum effort when the command is feasible,
direction-preserving scaling or least torque error when it is not, any finite command; never
NaN) and return an :class:`AllocationResult` whose ``status`` is an :class:`AllocationStatus`
(``detail`` says how it was reached).

core         :class:`QPAllocator`           the pipeline: scale, closed forms, QP
geometry     attainable set (zonotope facets, support function, largest scale along T)
shortcuts    closed-form / active-set solutions of the QP, used where verified
qp           the QP formulation (written out) and its backends: ``"daqp"`` (default) or any
             installed ``qpsolvers`` solver (``"qpsolvers:osqp"``, ...)
result       :class:`AllocationResult`, :class:`AllocationStatus`, :class:`Saturation`

wheels       :class:`WheelAllocator`        reaction wheels, speed/momentum-dependent limits
cmg          :class:`CMGAllocator`          single-gimbal CMGs, linearised about current gimbals
magnetic     :class:`MagneticAllocator`     magnetorquers alone or with wheels (hybrid)
thrusters    :class:`ThrusterAllocator`     0 <= F <= F_max, torque (and force), propellant

Example (the notes' pyramid, 0.1 N m wheels; a pure x torque beyond reach is scaled, its
direction kept)::

    >>> from attopt.actuators import WheelArraySpec
    >>> from attopt.mpc.allocation import WheelAllocator
    >>> spec = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.01, max_torque_Nm=0.1,
    ...                                max_momentum_Nms=2.0)
    >>> alloc = WheelAllocator(spec)
    >>> r = alloc.allocate([0.1, 0.0, 0.0])
    >>> r.feasible, r.u.round(4).tolist()     # = -A^* T, the notes' pseudo-inverse
    (True, [0.0433, -0.0433, -0.0433, 0.0433])
    >>> r = alloc.allocate([0.3, 0.0, 0.0])   # max x torque is 4 * 0.1 / sqrt(3) = 0.2309
    >>> r.feasible, round(r.scale, 4), r.angle_rad < 1e-9
    (False, 0.7698, True)

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), sections
"Inertia and reaction wheels" (p. 42), "Control moment gyroscopes" (p. 48), "Magnetic actuators"
(p. 53); see docs/references.md.
"""
from attopt.mpc.allocation.cmg import CMGAllocator
from attopt.mpc.allocation.core import QPAllocator
from attopt.mpc.allocation.geometry import weighted_pinv
from attopt.mpc.allocation.qp import available_backends
from attopt.mpc.allocation.result import AllocationResult, AllocationStatus, Saturation
from attopt.mpc.allocation.magnetic import MagneticAllocator
from attopt.mpc.allocation.thrusters import ThrusterAllocator, ThrusterEffort
from attopt.mpc.allocation.wheels import WheelAllocator

__all__ = ["AllocationResult", "AllocationStatus", "QPAllocator", "Saturation", "weighted_pinv",
           "available_backends", "WheelAllocator",
           "ThrusterAllocator", "ThrusterEffort", "MagneticAllocator",
           "CMGAllocator"]

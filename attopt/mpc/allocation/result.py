"""What an allocation returns: :class:`AllocationResult`, its :class:`AllocationStatus`, and the
:class:`Saturation` policy for commands the actuators cannot give."""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from attopt.validate import checked

__all__ = ["AllocationResult", "AllocationStatus", "Saturation", "vector_norm"]


class Saturation(enum.Enum):
    """What an allocator does with a command the actuators cannot give."""

    SCALE = "scale"
    LEAST_ERROR = "least_error"


class AllocationStatus(enum.StrEnum):
    """Outcome class of one allocation; :attr:`AllocationResult.detail` says how it was reached.

    A ``StrEnum``: each member is its value for comparison, hashing, ``str()`` and JSON, so code
    written against the former status strings (``r.status == "zero command"``,
    ``r.status.startswith("saturated")``) keeps working; test the member with ``is`` or
    ``.name``.

    ``SOLVED``        the target is reproduced within the tolerance, minimum effort
    ``SCALED``        saturated: the direction is kept, ``M u = scale * T`` with the largest
                      admissible ``scale < 1`` and the least effort for it
    ``LEAST_ERROR``   saturated: the commands minimise ``|M u - T|`` (policy, or the direction
                      cannot be produced: rank-deficient ``M`` or a zero attainable scale)
    ``INACCURATE``    a QP backend answered but its solution misses the target or scale by more
                      than the tolerance (the answer is still within the limits)
    ``FALLBACK``      the QP backend failed: the clipped weighted pseudo-inverse is returned
    ``ZERO_COMMAND``  the target is zero: all commands zero
    """

    SOLVED = "solved"
    SCALED = "saturated: direction kept"
    LEAST_ERROR = "saturated: least torque error"
    INACCURATE = "inaccurate"
    FALLBACK = "fallback"
    ZERO_COMMAND = "zero command"

    @property
    def saturated(self) -> bool:
        """True for the two saturated outcomes (``SCALED``, ``LEAST_ERROR``)."""
        return self in (AllocationStatus.SCALED, AllocationStatus.LEAST_ERROR)


@checked(nonfinite_out="inf", shapes={"v": "n"})
def vector_norm(v) -> float:
    """2-norm of a short vector ``v`` (n,), in the units of ``v``: :func:`_vector_norm` with
    checked arguments (``inf`` only when the norm of finite components exceeds the float
    range)."""
    return _vector_norm(np.asarray(v, dtype=float))


def _vector_norm(v) -> float:
    """2-norm of a short vector without intermediate overflow or underflow (any finite input
    gives the exact norm up to rounding; ``inf`` only when the norm itself exceeds the float
    range)."""
    m = float(np.max(np.abs(v))) if len(v) else 0.0
    if m == 0.0 or not math.isfinite(m):
        return m
    if 1e-150 < m < 1e150:
        return math.sqrt(float(np.dot(v, v)))
    w = np.asarray(v, dtype=float) / m
    return m * math.sqrt(float(np.dot(w, w)))


@dataclass(frozen=True, slots=True, eq=False)
class AllocationResult:
    """Outcome of one allocation.

    Attributes
    ----------
    u : actuator commands (units of the allocator: N m wheel torques, rad/s gimbal rates,
        A m^2 dipoles, N thrusts), within the limits passed to the call
    achieved : ``M u`` (k,), what the commands produce (N m in B; thrusters with force: 6)
    target : the commanded ``T`` (k,)
    scale : the ``s`` of the direction-preserving formulation (1 when feasible): the achieved
        ``|M u| / |T|`` along ``T`` (for ``LEAST_ERROR`` and ``FALLBACK`` the component of
        ``M u`` along ``T`` over ``|T|``, clipped to [0, 1]). For huge commands it is tiny but exact (e.g. 2.3e-201 for
        ``|T| = 1e200`` N m); it can underflow to a subnormal near the float range
        (``|T| > ~1e300``), never to a wrong value.
    error : ``|achieved - target|`` (2-norm, units of ``target``)
    feasible : ``True`` when the target is reproduced (``error <= tolerance``)
    status : :class:`AllocationStatus`
    solve_time_s : wall time of the whole call (s), ``time.perf_counter``
    iterations : QP backend iterations (0 if no QP was solved)
    detail : how the answer was obtained, e.g. ``"solved (pseudo-inverse inside limits)"``,
        ``"saturated: direction kept, scaled by 0.7698 (facet vertex)"``,
        ``"fallback: clipped pseudo-inverse (daqp exit flag -1)"`` -- the former status string
    """

    u: np.ndarray
    achieved: np.ndarray
    target: np.ndarray
    scale: float
    error: float
    feasible: bool
    status: AllocationStatus
    solve_time_s: float
    iterations: int
    detail: str = ""

    @property
    def torque_B(self) -> np.ndarray:
        """Achieved body torque (N m, B): the first three components of :attr:`achieved`."""
        return self.achieved[:3]

    @property
    def angle_rad(self) -> float:
        """Angle between achieved and commanded torque (rad); 0 for a zero vector."""
        a, t = self.achieved[:3], self.target[:3]
        ma, mt = float(np.max(np.abs(a))), float(np.max(np.abs(t)))
        if ma == 0 or mt == 0:
            return 0.0
        a, t = a / ma, t / mt  # pre-scaled: no overflow for huge commands
        # atan2 of |a x t| and a . t: accurate down to tiny angles (arccos is not, near 0)
        return float(math.atan2(_vector_norm(np.cross(a, t)), float(a @ t)))

"""Idealised body-torque actuator: three independently bounded body torques (+ optional norm).

The simplest :class:`attopt.dynamics.plant.ActuatorPart` and the pattern for the others: no
internal state, input ``tau_B`` (N m, in B) bounded per axis by ``max_torque_Nm`` and/or in
Euclidean norm by ``max_norm_Nm`` (either alone is sufficient; a norm-only actuator is an isotropic
torque source, e.g. a gimballed thruster or an idealised wheel cluster).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt.dynamics.plant import ActuatorPart, Block, PathConstraint
from attopt.errors import DimensionError, SpecError

__all__ = ["BodyTorqueSpec", "body_torque_part"]


@dataclass(frozen=True, slots=True)
class BodyTorqueSpec:
    """Limits of an ideal body-torque actuator.

    Attributes
    ----------
    max_torque_Nm : per-axis bound ``|tau_i| <= max_torque_Nm[i]`` (N m, B axes), 3 positive
        values (or one for all axes), or ``None`` for no per-axis bound
    max_norm_Nm : bound on the Euclidean norm ``|tau|`` (N m), or ``None``; at least one of the two
        must be given
    """

    max_torque_Nm: tuple | None = None
    max_norm_Nm: float | None = None

    def __post_init__(self):
        if self.max_torque_Nm is None and self.max_norm_Nm is None:
            raise SpecError("a body-torque actuator needs a torque limit: give max_torque_Nm "
                            "(per axis, N m) and/or max_norm_Nm (norm, N m)",
                            field="max_torque_Nm")
        if self.max_norm_Nm is not None:
            try:
                ok = np.ndim(self.max_norm_Nm) == 0 and np.isfinite(float(self.max_norm_Nm)) \
                    and float(self.max_norm_Nm) > 0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise SpecError(f"torque norm limit must be one positive finite number (N m), "
                                f"got {self.max_norm_Nm!r}", field="max_norm_Nm")
            object.__setattr__(self, "max_norm_Nm", float(self.max_norm_Nm))
        if self.max_torque_Nm is None:
            return
        t = np.broadcast_to(np.asarray(self.max_torque_Nm, dtype=float), (3,)) \
            if np.ndim(self.max_torque_Nm) == 0 else np.asarray(self.max_torque_Nm, dtype=float)
        if t.shape != (3,):
            raise DimensionError(f"expected 3 per-axis torque limits, got {t.shape[0]}",
                                 field="max_torque_Nm")
        if not np.all(np.isfinite(t)) or np.any(t <= 0):
            raise SpecError(f"per-axis torque limits must be positive and finite (N m), got "
                            f"{t.tolist()}", field="max_torque_Nm")
        object.__setattr__(self, "max_torque_Nm", tuple(float(v) for v in t))

    @property
    def box_Nm(self) -> np.ndarray:
        """Effective per-axis bound (N m, B axes): ``max_torque_Nm``, each capped by
        ``max_norm_Nm`` (which implies ``|tau_i| <= max_norm_Nm``)."""
        box = np.full(3, np.inf) if self.max_torque_Nm is None else np.array(self.max_torque_Nm)
        return box if self.max_norm_Nm is None else np.minimum(box, self.max_norm_Nm)


def body_torque_part(spec: BodyTorqueSpec, name: str = "torque") -> ActuatorPart:
    """The :class:`ActuatorPart` of an ideal body-torque actuator (input block ``tau_B``)."""
    q, w = ca.SX.sym("q_BN", 4), ca.SX.sym("omega_B", 3)
    xa, ua, t = ca.SX.sym("x_a", 0), ca.SX.sym("tau_B", 3), ca.SX.sym("t")
    dyn = ca.Function("body_torque", [q, w, xa, ua, t], [ua, ca.SX.zeros(3), ca.SX.zeros(0)],
                      ["q_BN", "omega_B", "x_a", "u_a", "t"], ["torque_B", "h_B", "x_a_dot"])
    tmax = spec.box_Nm
    cons = ()
    if spec.max_norm_Nm is not None:
        g = ca.Function("norm", [q, w, xa, ua, t], [ca.dot(ua, ua)])
        cons = (PathConstraint("torque_norm_sq", g, (0.0,), (spec.max_norm_Nm**2,), "N^2 m^2"),)
    eff = ca.Function("effort", [xa, ua], [ca.dot(ua, ua)])
    return ActuatorPart(name, (), (Block("tau_B", 3, -tmax, tmax, "N m"),), dyn, cons, eff)

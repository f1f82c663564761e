"""Rigid spacecraft body: validated inertia spec and the Euler equations with internal momentum.

Conventions: :mod:`attopt.dynamics`. Inertia ``J`` about the centre of mass in ``B`` (kg m^2);
body rate ``omega_B`` (rad/s); internal momentum ``h_B`` (N m s, in B); torques in N m, in B.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt._deprecation import renamed_fields
from attopt.arrays import readonly
from attopt.errors import DimensionError, SpecError

__all__ = ["RigidBodySpec", "euler_function", "euler_rhs", "kinetic_energy"]


@dataclass(frozen=True, slots=True, eq=False)
class RigidBodySpec:
    """Inertia of the spacecraft about its centre of mass, in B (kg m^2).

    Validated: 3x3, finite, symmetric (to 1e-9 relative), positive definite, and the principal
    moments satisfy the triangle inequality (``I1 + I2 >= I3`` etc., to 1e-9 relative) that every
    physical body obeys.

    Attributes
    ----------
    inertia_kg_m2 : 3 x 3 inertia matrix about the centre of mass, in B (kg m^2); 3 principal
        moments are taken as a diagonal matrix (the YAML key ``spacecraft.inertia_kg_m2``;
        formerly ``inertia_B``)
    """

    inertia_kg_m2: np.ndarray

    def __post_init__(self):
        J = np.asarray(self.inertia_kg_m2, dtype=float)
        if J.shape == (3,):
            J = np.diag(J)
        if J.shape != (3, 3):
            raise DimensionError(f"inertia must be a 3x3 matrix or 3 principal moments, got "
                                 f"shape {J.shape}", field="inertia_kg_m2")
        if not np.all(np.isfinite(J)):
            raise SpecError("inertia has non-finite entries", field="inertia_kg_m2")
        scale = np.max(np.abs(J))
        if scale == 0:
            raise SpecError("inertia is zero", field="inertia_kg_m2")
        if np.max(np.abs(J - J.T)) > 1e-9 * scale:
            raise SpecError("inertia matrix is not symmetric (J[i][j] != J[j][i])",
                            field="inertia_kg_m2")
        J = 0.5 * (J + J.T)
        ev = np.linalg.eigvalsh(J)
        if ev[0] <= 0:
            raise SpecError(f"inertia is not positive definite (eigenvalues {ev.tolist()} kg m^2)",
                            field="inertia_kg_m2")
        if ev[0] + ev[1] < ev[2] * (1 - 1e-9):
            raise SpecError(f"principal moments {ev.tolist()} violate the triangle inequality "
                            "I1 + I2 >= I3; no physical body has this inertia", field="inertia_kg_m2")
        object.__setattr__(self, "inertia_kg_m2", readonly(J))

    @property
    def is_diagonal(self) -> bool:
        J = self.inertia_kg_m2
        return bool(np.all(J == np.diag(np.diag(J))))

    def __eq__(self, other):
        return isinstance(other, RigidBodySpec) and np.array_equal(self.inertia_kg_m2,
                                                                   other.inertia_kg_m2)

    def __hash__(self):
        return hash(self.inertia_kg_m2.tobytes())


# former name of inertia_kg_m2 (the YAML key), kept with a DeprecationWarning
renamed_fields(RigidBodySpec, {"inertia_B": "inertia_kg_m2"})


def euler_rhs(J, omega_B, h_B=None, torque_B=None, hdot_B=None):
    """Numeric body acceleration (rad/s^2), numpy, vectorised over leading axes.

    ``J wdot = -w x (J w + h_B) - hdot_B + torque_B`` with internal momentum ``h_B`` (N m s, B)
    and its body-frame rate ``hdot_B`` (the reaction ``-hdot_B`` acts on the body).
    """
    J = np.asarray(J, dtype=float)
    w = np.asarray(omega_B, dtype=float)
    H = w @ J.T + (0 if h_B is None else np.asarray(h_B, dtype=float))
    rhs = -np.cross(w, H)
    if torque_B is not None:
        rhs = rhs + torque_B
    if hdot_B is not None:
        rhs = rhs - hdot_B
    return np.linalg.solve(J, rhs[..., None])[..., 0] if rhs.ndim > 1 else np.linalg.solve(J, rhs)


def euler_function(spec: RigidBodySpec) -> ca.Function:
    """``Function('euler', [omega_B, h_B, hdot_B, torque_B], [omega_dot_B])`` (SI, frame B).

    ``J wdot = -w x (J w + h_B) - hdot_B + torque_B``.
    """
    w, h, hd, tq = (ca.SX.sym(n, 3) for n in ("omega_B", "h_B", "hdot_B", "torque_B"))
    J = ca.DM(spec.inertia_kg_m2)
    wdot = ca.solve(J, -ca.cross(w, J @ w + h) - hd + tq)
    return ca.Function("euler", [w, h, hd, tq], [wdot], ["omega_B", "h_B", "hdot_B", "torque_B"],
                       ["omega_dot_B"])


def kinetic_energy(J, omega_B):
    """Rotational kinetic energy ``0.5 w^T J w`` (J) of the body alone."""
    w = np.asarray(omega_B, dtype=float)
    return 0.5 * np.einsum("...i,ij,...j->...", w, np.asarray(J), w)

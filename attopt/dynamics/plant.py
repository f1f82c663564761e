"""Assembly of the spacecraft plant: rigid body + actuator parts + external torques.

Every actuator (body torque, reaction wheels, CMGs, magnetorquers, thrusters) contributes an
:class:`ActuatorPart`: its own states and inputs (named, bounded blocks) and one
``casadi.Function`` ``dynamics(q_BN, omega_B, x_a, u_a, t) -> (torque_B, h_B, x_a_dot)`` where

* ``torque_B`` (N m, in B) is the torque the actuator exerts on the spacecraft body, *not*
  counting the gyroscopic term of its internal momentum (for wheels ``-A_w tau_w``, for CMGs
  ``-B(delta) delta_dot``, for magnetorquers ``m x B_B``, for thrusters ``sum r x F``);
* ``h_B`` (N m s, in B) is the actuator's internal angular momentum (zero for external
  actuators) -- for wheels the rotors' absolute spin momentum ``A_w h_w``, so the body inertia
  ``J`` excludes the rotors' spin inertia (it includes their transverse inertia and mass);
* ``x_a_dot`` the derivative of the actuator states.

:func:`assemble_plant` combines the parts with the Euler equations of
:mod:`attopt.dynamics` (``J wdot = -w x (J w + sum h_B) + sum torque_B + T_ext``) into a
:class:`Plant`: a state ``x = [q_BN, omega_B, x_a...]`` and input ``u = [u_a...]`` with named
slices (:class:`Layout`), box bounds, path constraints and an effort integrand. The same
``Plant`` feeds the slew OCP, an NMPC and code generation.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import casadi as ca
import numpy as np

from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.dynamics.symbolic import quat_kinematics_expr
from attopt.errors import DimensionError, SpecError

__all__ = ["Block", "Layout", "PathConstraint", "ActuatorPart", "ExternalTorque", "Plant",
           "assemble_plant"]


def _bounds(values, size, name, default):
    if values is None:
        return (default,) * size
    arr = np.broadcast_to(np.asarray(values, dtype=float), (size,))
    return tuple(float(v) for v in arr)


@dataclass(frozen=True, slots=True)
class Block:
    """A named slice of a state or input vector with box bounds (SI units, stated in ``unit``)."""

    name: str
    size: int
    lower: tuple = None
    upper: tuple = None
    unit: str = ""

    def __post_init__(self):
        if self.size < 1:
            raise DimensionError(f"block '{self.name}' must have size >= 1, got {self.size}")
        object.__setattr__(self, "lower", _bounds(self.lower, self.size, self.name, -np.inf))
        object.__setattr__(self, "upper", _bounds(self.upper, self.size, self.name, np.inf))
        if any(lo > up for lo, up in zip(self.lower, self.upper)):
            raise SpecError(f"lower bound above upper bound in block '{self.name}'")


@dataclass(frozen=True)
class Layout:
    """Named slices of a flat vector: ``layout['omega_B'] -> slice(4, 7)``."""

    blocks: tuple

    def __post_init__(self):
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise SpecError(f"duplicate block names in layout: {names}")

    @property
    def size(self) -> int:
        return sum(b.size for b in self.blocks)

    @property
    def names(self) -> tuple:
        return tuple(b.name for b in self.blocks)

    def __getitem__(self, name: str) -> slice:
        start = 0
        for b in self.blocks:
            if b.name == name:
                return slice(start, start + b.size)
            start += b.size
        raise KeyError(f"no block '{name}' in layout {self.names}")

    def __contains__(self, name) -> bool:
        return name in self.names

    @property
    def lower(self) -> np.ndarray:
        return np.concatenate([b.lower for b in self.blocks]) if self.blocks else np.zeros(0)

    @property
    def upper(self) -> np.ndarray:
        return np.concatenate([b.upper for b in self.blocks]) if self.blocks else np.zeros(0)

    def split(self, v) -> dict:
        """Dictionary ``name -> v[..., slice]`` of a numeric array (last axis = layout)."""
        v = np.asarray(v)
        return {b.name: v[..., self[b.name]] for b in self.blocks}


@dataclass(frozen=True)
class PathConstraint:
    """``lower <= fn(q_BN, omega_B, x_a, u_a, t) <= upper`` along the trajectory.

    ``fn`` has the same five inputs as :attr:`ActuatorPart.dynamics` (for a plant-level
    constraint ``x_a``/``u_a`` are the whole state and input vectors, see :class:`Plant`).
    ``needs_inputs`` says whether ``fn`` depends on ``u_a`` (then it is enforced where the inputs
    are defined, otherwise also between nodes).
    """

    name: str
    fn: ca.Function
    lower: tuple
    upper: tuple
    unit: str = ""
    needs_inputs: bool = True


@dataclass(frozen=True)
class ActuatorPart:
    """Symbolic contribution of one actuator set (see module docstring for the contract)."""

    name: str
    states: tuple
    inputs: tuple
    dynamics: ca.Function
    constraints: tuple = ()
    effort: ca.Function | None = None  # (x_a, u_a) -> scalar effort rate (e.g. sum u^2)
    initial_state: dict = field(default_factory=dict)  # state block name -> initial value

    def __post_init__(self):
        nx = sum(b.size for b in self.states)
        nu = sum(b.size for b in self.inputs)
        f = self.dynamics
        if f.n_in() != 5 or f.n_out() != 3:
            raise DimensionError(f"actuator '{self.name}': dynamics must map (q_BN, omega_B, x_a,"
                                 " u_a, t) -> (torque_B, h_B, x_a_dot)")
        if f.size1_in(2) != nx and nx > 0 or f.size1_in(3) != nu and nu > 0:
            raise DimensionError(f"actuator '{self.name}': dynamics input sizes do not match "
                                 f"its blocks (x_a {nx}, u_a {nu})")


@dataclass(frozen=True)
class ExternalTorque:
    """An external torque ``fn(q_BN, omega_B, t) -> T_B`` (N m, in B)."""

    name: str
    fn: ca.Function


@dataclass(frozen=True)
class Plant:
    """Assembled spacecraft model; build it with :func:`assemble_plant`.

    Attributes
    ----------
    body : the rigid-body spec (inertia in B, kg m^2)
    x_layout, u_layout : named slices of the state ``x`` and input ``u``
    ode : ``Function('ode', [x, u, t], [xdot])``
    momentum : ``Function('momentum', [x], [H_B, H_N])``, total angular momentum (N m s)
    constraints : plant-level path constraints ``fn(x, u, t)`` with bounds
    effort : ``Function('effort', [x, u], [e])``, sum of the actuators' effort rates
    parts, external : the pieces it was assembled from
    """

    body: RigidBodySpec
    x_layout: Layout
    u_layout: Layout
    ode: ca.Function
    momentum: ca.Function
    constraints: tuple
    effort: ca.Function
    parts: tuple
    external: tuple

    @property
    def n_x(self) -> int:
        return self.x_layout.size

    @property
    def n_u(self) -> int:
        return self.u_layout.size


def assemble_plant(body: RigidBodySpec, parts: Sequence[ActuatorPart],
                   external: Sequence[ExternalTorque] = ()) -> Plant:
    """Combine a rigid body, actuator parts and external torques into a :class:`Plant`.

    The state is ``[q_BN (4), omega_B (3, rad/s), <actuator states in part order>]`` and the
    input the concatenation of the parts' inputs. ``q_BN`` is not renormalised by the ODE.
    """
    parts = tuple(parts)
    names = [p.name for p in parts]
    if len(set(names)) != len(names):
        raise SpecError(f"actuator names must be unique, got {names}")
    x_blocks = [Block("q_BN", 4, -1.0, 1.0, "-"), Block("omega_B", 3, None, None, "rad/s")]
    u_blocks = []
    for p in parts:
        x_blocks += list(p.states)
        u_blocks += list(p.inputs)
    x_layout, u_layout = Layout(tuple(x_blocks)), Layout(tuple(u_blocks))

    x = ca.SX.sym("x", x_layout.size)
    u = ca.SX.sym("u", u_layout.size)
    t = ca.SX.sym("t")
    q, w = x[0:4], x[4:7]
    J = ca.DM(body.inertia_kg_m2)
    torque = ca.SX.zeros(3)
    h_int = ca.SX.zeros(3)
    xdot_a = []
    effort = ca.SX(0)
    constraints = []
    ix, iu = 7, 0
    for p in parts:
        nx = sum(b.size for b in p.states)
        nu = sum(b.size for b in p.inputs)
        xa, ua = x[ix:ix + nx], u[iu:iu + nu]
        tq, hb, xad = p.dynamics(q, w, xa, ua, t)
        torque += tq
        h_int += hb
        if nx:
            xdot_a.append(xad)
        if p.effort is not None:
            effort += p.effort(xa, ua)
        for c in p.constraints:
            g = c.fn(q, w, xa, ua, t)
            constraints.append(PathConstraint(
                f"{p.name}.{c.name}", ca.Function(f"{p.name}_{c.name}", [x, u, t], [g],
                                                  ["x", "u", "t"], ["g"]),
                c.lower, c.upper, c.unit, c.needs_inputs))
        ix += nx
        iu += nu
    for e in external:
        torque += e.fn(q, w, t)
    H_B = J @ w + h_int
    wdot = ca.solve(J, -ca.cross(w, H_B) + torque) if not body.is_diagonal else \
        (-ca.cross(w, H_B) + torque) / ca.DM(np.diag(body.inertia_kg_m2))
    # A_BN^T H_B: inertial components of the total momentum
    from attopt.dynamics.symbolic import quat_to_dcm_expr
    H_N = quat_to_dcm_expr(q).T @ H_B
    xdot = ca.vertcat(quat_kinematics_expr(q, w), wdot, *xdot_a)
    ode = ca.Function("ode", [x, u, t], [xdot], ["x", "u", "t"], ["xdot"])
    mom = ca.Function("momentum", [x], [H_B, H_N], ["x"], ["H_B", "H_N"])
    eff = ca.Function("effort", [x, u], [effort], ["x", "u"], ["e"])
    return Plant(body, x_layout, u_layout, ode, mom, tuple(constraints), eff, parts,
                 tuple(external))

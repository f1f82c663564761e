"""Validated, immutable slew-problem specifications (the Python API behind the YAML files).

Everything here is SI: radians, rad/s, N m, seconds. Attitudes are ``q_BN`` scalar-last
quaternions (conventions in :mod:`attopt.dynamics`). Build a problem in code::

    problem = SlewProblem(
        body=RigidBodySpec(np.eye(3)),
        actuators=(BodyTorqueSpec((1.0, 1.0, 1.0)),),
        initial=BoundaryCondition.rest(identity),
        final=BoundaryCondition.rest(Attitude.from_axis_angle([0, 0, 1], np.pi).q_BN),
        objective=Objective(ObjectiveKind.MINIMUM_TIME))

or load one with :func:`attopt.problem.load_problem`. Change one with ``dataclasses.replace``.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from attopt.arrays import FrozenMap
from attopt.dynamics.quaternion import (check_unit_quaternion, quat_from_axis_angle,
                                        quat_rotate_to_inertial)
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.environment.orbit import KeplerOrbit
from attopt.errors import DimensionError, InfeasibleError, SpecError

__all__ = ["ActuatorSet", "Attitude", "BoundaryCondition", "Cone", "ConeKind", "RateLimit", "ObjectiveKind",
           "Objective", "Method", "SolverOptions", "Environment", "SlewProblem", "MIN_FINAL_TIME_S",
           "MAX_FINAL_TIME_S"]

MIN_FINAL_TIME_S = 1e-3
"""Shortest final time the slew NLP represents (its lower bound on a free ``t_f``, s)."""

MAX_FINAL_TIME_S = 1e9
"""Longest final time accepted (s, about 32 years)."""


def _vec(v, n, field_name, *, unit=False, positive=False):
    a = np.asarray(v, dtype=float)
    if a.shape != (n,):
        raise DimensionError(f"expected {n} components, got shape {a.shape}", field=field_name)
    if not np.all(np.isfinite(a)):
        raise SpecError("components must be finite", field=field_name)
    if positive and np.any(a <= 0):
        raise SpecError(f"components must be positive, got {a.tolist()}", field=field_name)
    if unit:
        big = np.max(np.abs(a))
        if big == 0:
            raise SpecError("direction must be a non-zero vector", field=field_name)
        a = a / big  # scale first: the norm of [1e308, 0, 0] overflows, of [1e-200, 0, 0] is 0
        a = a / np.linalg.norm(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, slots=True, eq=False)
class Attitude:
    """An attitude ``q_BN`` (unit quaternion, scalar last). Use the named constructors."""

    q_BN: np.ndarray

    def __post_init__(self):
        q = check_unit_quaternion(self.q_BN, field="quaternion")
        q = np.array(q)
        q.setflags(write=False)
        object.__setattr__(self, "q_BN", q)

    @classmethod
    def from_quaternion(cls, q, *, tol: float = 1e-6) -> "Attitude":
        """From ``[q1, q2, q3, q4]`` (scalar last); normalised if within ``tol`` of unit norm,
        refused otherwise."""
        return cls(check_unit_quaternion(q, tol=tol, field="quaternion"))

    @classmethod
    def from_axis_angle(cls, axis, angle_rad: float) -> "Attitude":
        """Rotation of B from N by ``angle_rad`` (rad) about ``axis`` (any non-zero 3-vector)."""
        axis = _vec(axis, 3, "axis", unit=True)
        return cls(quat_from_axis_angle(axis, angle_rad))

    @classmethod
    def identity(cls) -> "Attitude":
        """``B`` aligned with ``N``: ``q_BN = [0, 0, 0, 1]``."""
        return cls(np.array([0.0, 0.0, 0.0, 1.0]))


@dataclass(frozen=True, slots=True, eq=False)
class BoundaryCondition:
    """Attitude and body rate at one end of the slew (``omega_B`` in rad/s, frame B).

    ``actuator_states`` maps actuator state blocks of the plant (e.g. ``'h_w'`` wheel momenta in
    N m s, ``'delta'`` CMG gimbal angles in rad) to values: at the initial end they override the
    actuators' own initial states, at the final end they are imposed (absent blocks are free).
    """

    attitude: Attitude
    omega_B: np.ndarray = field(default_factory=lambda: np.zeros(3))
    actuator_states: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.attitude, Attitude):
            object.__setattr__(self, "attitude", Attitude(self.attitude))
        object.__setattr__(self, "omega_B", _vec(self.omega_B, 3, "rate"))
        states = {}
        for k, v in dict(self.actuator_states).items():
            a = np.atleast_1d(np.asarray(v, dtype=float))
            if a.ndim != 1 or not np.all(np.isfinite(a)):
                raise SpecError("must be a finite vector", field=str(k))
            a.setflags(write=False)
            states[str(k)] = a
        object.__setattr__(self, "actuator_states", FrozenMap(states))

    @classmethod
    def rest(cls, attitude) -> "BoundaryCondition":
        """At rest (``omega_B = 0``) in ``attitude`` (an :class:`Attitude` or a ``q_BN``)."""
        return cls(attitude if isinstance(attitude, Attitude) else Attitude(attitude))


@dataclass(frozen=True, slots=True, eq=False)
class ActuatorSet:
    """One actuator set of a problem: its spec (e.g. :class:`BodyTorqueSpec`,
    ``WheelArraySpec``) and problem-level options for its plant part (e.g. ``min_singularity``
    for CMGs). A bare spec given to :class:`SlewProblem` is wrapped with no options."""

    spec: object
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "options", FrozenMap(dict(self.options)))


class ConeKind(enum.Enum):
    """Whether a body boresight must stay out of, or within, a cone about an inertial direction."""

    KEEP_OUT = "keep_out"  # boresight must stay MORE than half_angle away from the direction
    KEEP_IN = "keep_in"    # boresight must stay WITHIN half_angle of the direction


@dataclass(frozen=True, slots=True, eq=False)
class Cone:
    """A pointing constraint between a body-fixed boresight and an inertial direction.

    ``boresight_B`` (unit, B) and ``direction_N`` (unit, N) are normalised on construction;
    ``half_angle_rad`` in (0, pi).
    """

    name: str
    kind: ConeKind
    boresight_B: np.ndarray
    direction_N: np.ndarray
    half_angle_rad: float

    def __post_init__(self):
        object.__setattr__(self, "boresight_B", _vec(self.boresight_B, 3, "boresight_B",
                                                     unit=True))
        object.__setattr__(self, "direction_N", _vec(self.direction_N, 3, "direction_N",
                                                     unit=True))
        if not (np.isfinite(self.half_angle_rad) and 0 < self.half_angle_rad < np.pi):
            raise SpecError(f"half angle must be in (0, 180) deg, got "
                            f"{np.degrees(self.half_angle_rad):.6g} deg", field="half_angle")
        if not isinstance(self.kind, ConeKind):
            raise SpecError(f"kind must be a ConeKind, got {self.kind!r}", field="kind")

    def margin_rad(self, q_BN) -> np.ndarray:
        """Signed margin (rad): > 0 where the constraint holds, for attitudes ``(..., 4)``."""
        b_N = quat_rotate_to_inertial(q_BN, self.boresight_B)
        ang = np.arccos(np.clip(b_N @ self.direction_N, -1.0, 1.0))
        return ang - self.half_angle_rad if self.kind is ConeKind.KEEP_OUT \
            else self.half_angle_rad - ang


@dataclass(frozen=True, slots=True, eq=False)
class RateLimit:
    """Body-rate limits: ``|omega_i| <= max_rad_s[i]`` per body axis and/or ``|omega| <= norm``."""

    max_rad_s: np.ndarray | None = None
    max_norm_rad_s: float | None = None

    def __post_init__(self):
        if self.max_rad_s is not None:
            v = np.broadcast_to(np.asarray(self.max_rad_s, dtype=float), (3,)) \
                if np.ndim(self.max_rad_s) == 0 else self.max_rad_s
            object.__setattr__(self, "max_rad_s", _vec(v, 3, "max_rate", positive=True))
        if self.max_norm_rad_s is not None and not (np.isfinite(self.max_norm_rad_s)
                                                     and self.max_norm_rad_s > 0):
            raise SpecError("rate norm limit must be positive and finite", field="max_rate_norm")


class ObjectiveKind(enum.Enum):
    """What a slew minimises (see :class:`Objective`)."""

    MINIMUM_TIME = "minimum_time"
    MINIMUM_ENERGY = "minimum_energy"
    WEIGHTED = "weighted"


@dataclass(frozen=True, slots=True)
class Objective:
    """What the slew minimises.

    * ``MINIMUM_TIME``: the final time ``t_f`` (s), free in ``(0, max_final_time_s]``.
    * ``MINIMUM_ENERGY``: ``integral of the actuators' effort rate`` (for body torques
      ``|tau|^2``, N^2 m^2 s) over the fixed ``final_time_s``.
    * ``WEIGHTED``: ``time_weight * t_f + energy_weight * energy`` with ``t_f`` free.
    """

    kind: ObjectiveKind
    final_time_s: float | None = None
    max_final_time_s: float | None = None
    time_weight: float = 1.0
    energy_weight: float = 0.0

    def __post_init__(self):
        if not isinstance(self.kind, ObjectiveKind):
            raise SpecError(f"unknown objective {self.kind!r}", field="type")
        if self.kind is ObjectiveKind.MINIMUM_ENERGY:
            if self.final_time_s is None:
                raise SpecError("a minimum-energy slew needs final_time_s", field="final_time_s")
        elif self.final_time_s is not None:
            raise SpecError(f"final_time_s is fixed only for minimum_energy; a {self.kind.value}"
                            " slew has a free final time (use max_final_time_s to bound it)",
                            field="final_time_s")
        for name in ("final_time_s", "max_final_time_s"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and MIN_FINAL_TIME_S <= v <= MAX_FINAL_TIME_S):
                raise SpecError(f"must be a time in [{MIN_FINAL_TIME_S:g}, {MAX_FINAL_TIME_S:g}] s "
                                f"(the range the slew NLP represents), got {v:.6g}", field=name)
        for name in ("time_weight", "energy_weight"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise SpecError(f"objective weights must be finite and non-negative, got {v:.6g}",
                                field=name)
        if self.kind is ObjectiveKind.WEIGHTED and self.time_weight == 0:
            raise SpecError("a weighted objective needs time_weight > 0 (else use "
                            "minimum_energy with a fixed final time)", field="time_weight")


class Method(enum.Enum):
    """Transcription: direct multiple shooting (RK4) or Legendre direct collocation."""

    MULTIPLE_SHOOTING = "multiple_shooting"
    COLLOCATION = "collocation"


@dataclass(frozen=True, slots=True)
class SolverOptions:
    """Discretisation and solver settings.

    Attributes
    ----------
    method : transcription (multiple shooting with RK4, or Legendre collocation)
    intervals : number of control intervals N (piecewise-constant inputs)
    substeps : RK4 steps per interval (shooting) -- path constraints are also enforced there
    collocation_degree : polynomial degree (collocation)
    multistart : number of initial guesses for free-final-time problems (eigenaxis + perturbed)
    refine : refine a bang-bang solution by switching-time optimisation (or by mesh doubling
        where the solution is not bang-bang) so that the reported t_f converges
    max_iterations, tolerance : IPOPT settings
    verify_tolerance : largest accepted re-integration defect and constraint violation
    """

    method: Method = Method.MULTIPLE_SHOOTING
    intervals: int = 100
    substeps: int = 1
    collocation_degree: int = 3
    multistart: int = 6
    refine: bool = True
    max_iterations: int = 3000
    tolerance: float = 1e-8
    verify_tolerance: float = 1e-5

    def __post_init__(self):
        if not isinstance(self.method, Method):
            raise SpecError(f"unknown method {self.method!r}", field="method")
        checks = {"intervals": (2, 10000), "substeps": (1, 100), "collocation_degree": (1, 9),
                  "multistart": (1, 100), "max_iterations": (1, 10**6)}
        for name, (lo, hi) in checks.items():
            v = getattr(self, name)
            if not (isinstance(v, int) and lo <= v <= hi):
                raise SpecError(f"must be an integer in [{lo}, {hi}], got {v!r}", field=name)
        for name in ("tolerance", "verify_tolerance"):
            if not 1e-14 <= getattr(self, name) < 1:
                raise SpecError("must be in [1e-14, 1)", field=name)


@dataclass(frozen=True, slots=True)
class Environment:
    """Orbit and external torques. ``disturbance_Nm`` is constant in ``disturbance_frame``."""

    orbit: KeplerOrbit | None = None
    gravity_gradient: bool = False
    disturbance_Nm: tuple | None = None
    disturbance_frame: str = "B"

    def __post_init__(self):
        if self.gravity_gradient and self.orbit is None:
            raise SpecError("gravity gradient needs an orbit", field="gravity_gradient")
        if self.disturbance_Nm is not None:
            object.__setattr__(self, "disturbance_Nm",
                               tuple(_vec(self.disturbance_Nm, 3, "disturbance_Nm")))
        if self.disturbance_frame not in ("B", "N"):
            raise SpecError("must be 'B' or 'N'", field="disturbance_frame")


@dataclass(frozen=True, slots=True, eq=False)
class SlewProblem:
    """A complete slew problem. Validated on construction, including the infeasibilities that
    can be seen before solving: an end attitude inside a keep-out or outside a keep-in cone, an
    end rate above its limit; actuator boundary states are checked against their blocks and
    bounds when the plant is built (:meth:`plant`)."""

    body: RigidBodySpec
    actuators: tuple
    initial: BoundaryCondition
    final: BoundaryCondition
    objective: Objective
    cones: tuple = ()
    rate_limit: RateLimit | None = None
    environment: Environment = field(default_factory=Environment)
    solver: SolverOptions = field(default_factory=SolverOptions)
    name: str = "slew"
    description: str = ""
    source: str | None = None

    def __post_init__(self):
        if not isinstance(self.body, RigidBodySpec):
            object.__setattr__(self, "body", RigidBodySpec(self.body))
        acts = tuple(a if isinstance(a, ActuatorSet) else ActuatorSet(a)
                     for a in self.actuators)
        if not acts:
            raise SpecError("at least one actuator is needed", field="actuators")
        object.__setattr__(self, "actuators", acts)
        object.__setattr__(self, "cones", tuple(self.cones))
        names = [c.name for c in self.cones]
        if len(set(names)) != len(names):
            raise SpecError(f"cone names must be unique, got {names}", field="constraints")
        for end, bc in (("initial", self.initial), ("final", self.final)):
            for i, c in enumerate(self.cones):
                m = float(c.margin_rad(bc.attitude.q_BN))
                if m < 0:
                    where = "inside keep-out" if c.kind is ConeKind.KEEP_OUT else "outside keep-in"
                    raise InfeasibleError(
                        f"the {end} attitude puts boresight {c.boresight_B.tolist()} {where} cone "
                        f"'{c.name}' by {np.degrees(-m):.3f} deg; no slew can satisfy it",
                        field=f"constraints.{c.kind.value}[{i}]")
            if self.rate_limit is not None and self.rate_limit.max_rad_s is not None:
                over = np.abs(bc.omega_B) > self.rate_limit.max_rad_s
                if np.any(over):
                    raise InfeasibleError(
                        f"the {end} body rate {bc.omega_B.tolist()} rad/s exceeds the rate limit "
                        f"{self.rate_limit.max_rad_s.tolist()} rad/s", field=f"{end}.rate")
            if self.rate_limit is not None and self.rate_limit.max_norm_rad_s is not None:
                if np.linalg.norm(bc.omega_B) > self.rate_limit.max_norm_rad_s:
                    raise InfeasibleError(f"the {end} body rate norm exceeds the rate norm limit",
                                          field=f"{end}.rate")
        self._check_rate_limit_reach()

    def _check_rate_limit_reach(self):
        """A rate limit too low to turn through the slew angle within the longest final time
        is infeasible (a necessary condition: the angle is at most ``|omega|_max t_f``)."""
        rl = self.rate_limit
        if rl is None:
            return
        bounds = []
        if rl.max_rad_s is not None:
            bounds.append((float(np.linalg.norm(rl.max_rad_s)), "constraints.max_rate"))
        if rl.max_norm_rad_s is not None:
            bounds.append((float(rl.max_norm_rad_s), "constraints.max_rate_norm"))
        w_max, field_name = min(bounds)
        c = abs(float(np.dot(self.initial.attitude.q_BN, self.final.attitude.q_BN)))
        angle = 2.0 * float(np.arccos(min(1.0, c)))
        o = self.objective
        t_max = (o.final_time_s if o.final_time_s is not None
                 else o.max_final_time_s if o.max_final_time_s is not None else MAX_FINAL_TIME_S)
        if angle > w_max * t_max * (1 + 1e-9):
            raise InfeasibleError(
                f"the rate limit ({w_max:.3g} rad/s at most) cannot turn the {np.degrees(angle):.4g}"
                f" deg slew within {t_max:.3g} s", field=field_name)

    @classmethod
    def from_yaml(cls, path) -> "SlewProblem":
        """Load and validate a problem file (:func:`attopt.problem.loader.load_problem`)."""
        from attopt.problem.loader import load_problem
        return load_problem(path)

    def plant(self):
        """The assembled :class:`attopt.dynamics.plant.Plant` of this problem (cached)."""
        cached = _PLANTS.get(id(self))
        if cached is not None and cached[0] is self:
            return cached[1]
        from attopt.problem.build import build_plant
        plant = build_plant(self)
        _PLANTS[id(self)] = (self, plant)
        if len(_PLANTS) > 64:
            _PLANTS.pop(next(iter(_PLANTS)))
        return plant


_PLANTS: dict = {}

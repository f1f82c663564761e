"""The validated NMPC specification (:class:`NMPCSpec`) and its enums.

All quantities are SI (s, rad, rad/s) and in the frames of :mod:`attopt.dynamics` (``B`` body,
``N`` inertial). Weights multiply squared SI residuals:

* ``attitude`` on ``|qe_v|^2`` where ``qe = q_ref^-1 (x) q`` (dimensionless; ``|qe_v|^2 =
  sin^2(theta/2)`` depends only on the rotation angle, so ``q`` and ``-q`` cost the same),
* ``rate`` on ``|omega_B - omega_ref|^2`` ((rad/s)^-2),
* ``input`` on ``|u - u_ref|^2`` (per input unit squared),
* ``states`` (block name -> weight, e.g. ``{'h_w': 0.1}``) on ``|x_block - x_ref_block|^2``,
* ``terminal_*`` the same at the last node.

Build from Python (``NMPCSpec(horizon_intervals=20, dt_s=0.5, ...)``) or from YAML / a mapping
through the strict schema of :mod:`attopt.mpc.nmpc.schema` (``NMPCSpec.from_yaml(path)``),
documented in ``docs/nmpc-schema.md``.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from attopt.actuators._validate import finite_array, per_actuator
from attopt.errors import SpecError

__all__ = ["NMPCSolver", "QPBackend", "NMPCWeights", "KeepOutCone", "FallbackLaw", "NMPCSpec"]


class NMPCSolver(enum.Enum):
    """How each control step is solved.

    RTI: one Gauss-Newton SQP iteration per step (real-time iteration, preparation/feedback
    split), warm-started from the shifted previous solution.
    SQP_GAUSS_NEWTON: the same Gauss-Newton QPs iterated to convergence (tolerance
    ``tolerance``, at most ``max_iterations``) on the selected ``qp_backend``.
    SQP_EXACT: CasADi ``sqpmethod`` with the exact Hessian of the Lagrangian.
    SQPMETHOD_GAUSS_NEWTON: CasADi ``sqpmethod`` with the Gauss-Newton Hessian of the
    least-squares cost (given through its ``hess_lag`` option; QP solver ``qrqp``).
    IPOPT: CasADi ``ipopt`` (interior point, exact Hessian).
    """

    RTI = "rti"
    SQP_GAUSS_NEWTON = "sqp_gauss_newton"
    SQP_EXACT = "sqp_exact"
    SQPMETHOD_GAUSS_NEWTON = "sqpmethod_gauss_newton"
    IPOPT = "ipopt"


class QPBackend(enum.Enum):
    """QP solver of the RTI and of the Gauss-Newton SQP.

    AUTO: the default -- C where a C compiler is found and ``compiled`` is true, else DAQP
    (the two fastest by the B2 benchmark, ``docs/nmpc-schema.md``); the engine chosen is
    ``NMPC.qp_backend``.
    C: the generated C preparation (CasADi-generated linearisation, condensing) and dense
    active-set QP of :mod:`attopt.codegen` (the flight code), called through ctypes: the same
    QP as DAQP's, solved to the same KKT tolerance.
    DAQP: dense condensed QP, DAQP's direct API (the default without a compiler).
    QPSOLVERS: the same dense condensed QP through ``qpsolvers.solve_qp(..., solver='daqp')``.
    HPIPM: sparse multiple-shooting QP (OCP structure) through CasADi's ``hpipm`` conic plugin.
    OSQP: the same sparse QP through CasADi's ``osqp`` conic plugin.
    """

    AUTO = "auto"
    C = "c"
    DAQP = "daqp"
    QPSOLVERS = "qpsolvers"
    HPIPM = "hpipm"
    OSQP = "osqp"


def _num(v, name, *, positive=False, nonneg=False):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise SpecError(f"expected a number, got {v!r}", field=name)
    v = float(v)
    if not math.isfinite(v):
        raise SpecError(f"must be finite, got {v}", field=name)
    if positive and v <= 0:
        raise SpecError(f"must be > 0, got {v}", field=name)
    if nonneg and v < 0:
        raise SpecError(f"must be >= 0, got {v}", field=name)
    return v


def _int(v, name, lo=1):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
        raise SpecError(f"expected an integer >= {lo}, got {v!r}", field=name)
    return int(v)


def _vec3(v, name):
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise SpecError(f"expected 3 finite numbers, got {v!r}", field=name)
    n = np.linalg.norm(a)
    if n < 1e-12:
        raise SpecError("direction has zero length", field=name)
    return tuple(float(x) for x in a / n)


@dataclass(frozen=True, slots=True)
class NMPCWeights:
    """Least-squares weights (units in the module docstring); all >= 0.

    ``states`` / ``terminal_states``: mapping state block name -> weight (scalar, or one per
    component), for actuator states such as wheel momenta ``h_w`` (momentum management).
    """

    attitude: float = 100.0
    rate: float = 10.0
    input: float = 1.0
    terminal_attitude: float = 1000.0
    terminal_rate: float = 100.0
    states: tuple = ()
    terminal_states: tuple = ()

    def __post_init__(self):
        for name in ("attitude", "rate", "input", "terminal_attitude", "terminal_rate"):
            object.__setattr__(self, name, _num(getattr(self, name), f"weights.{name}",
                                                nonneg=True))
        for name in ("states", "terminal_states"):
            val = getattr(self, name)
            items = val.items() if isinstance(val, dict) else tuple(val)
            out = []
            for item in items:
                if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)):
                    raise SpecError(f"expected state block name -> weight, got {item!r}",
                                    field=f"weights.{name}")
                k, w = item
                if k in ("q_BN", "omega_B"):
                    raise SpecError("q_BN and omega_B are weighted by attitude/rate",
                                    field=f"weights.{name}.{k}")
                arr = np.atleast_1d(finite_array(w, f"weights.{name}.{k}"))
                if arr.ndim != 1 or np.any(arr < 0):
                    raise SpecError(f"expected weights >= 0, got {w!r}", field=f"weights.{name}.{k}")
                out.append((str(k), tuple(float(x) for x in arr)))
            object.__setattr__(self, name, tuple(out))


@dataclass(frozen=True, slots=True)
class KeepOutCone:
    """Soft keep-out cone: the body boresight ``boresight_B`` must stay more than
    ``half_angle_rad`` (+ ``margin_rad``, used by the controller only) away from the inertial
    direction ``direction_N`` (e.g. the Sun). Enforced at nodes 1..N as
    ``b_N . d_N <= cos(half_angle + margin) + s``, ``s >= 0`` with an exact L1 penalty."""

    boresight_B: tuple
    direction_N: tuple
    half_angle_rad: float
    margin_rad: float = 0.0
    name: str = "keep_out"

    def __post_init__(self):
        object.__setattr__(self, "boresight_B", _vec3(self.boresight_B, "boresight_B"))
        object.__setattr__(self, "direction_N", _vec3(self.direction_N, "direction_N"))
        h = _num(self.half_angle_rad, "half_angle_rad", positive=True)
        m = _num(self.margin_rad, "margin_rad", nonneg=True)
        if h + m >= math.pi:
            raise SpecError("half angle + margin must be below 180 deg", field="half_angle_rad")
        object.__setattr__(self, "half_angle_rad", h)
        object.__setattr__(self, "margin_rad", m)


@dataclass(frozen=True, slots=True)
class FallbackLaw:
    """Safe law used when no optimised or shifted plan is available: rate damping
    ``omega_dot_des = -rate_gain_1_s * omega_B`` mapped to the actuator inputs by the
    pseudo-inverse of ``d omega_dot / d u`` and scaled (direction kept) into the input box.
    ``max_shifted_steps``: how many consecutive steps the shifted previous plan may be used
    (at most N-1) before the safe law takes over."""

    rate_gain_1_s: float = 0.2
    max_shifted_steps: int = 5

    def __post_init__(self):
        object.__setattr__(self, "rate_gain_1_s", _num(self.rate_gain_1_s,
                                                       "fallback.rate_gain_1_s", positive=True))
        object.__setattr__(self, "max_shifted_steps", _int(self.max_shifted_steps,
                                                           "fallback.max_shifted_steps", lo=0))


@dataclass(frozen=True, slots=True)
class NMPCSpec:
    """Receding-horizon controller settings (SI units).

    Attributes
    ----------
    horizon_intervals : N, number of shooting intervals
    dt_s : interval length (s), also the control period
    rk4_substeps : RK4 steps per interval in the prediction model
    weights : :class:`NMPCWeights`
    solver : :class:`NMPCSolver`
    qp_backend : :class:`QPBackend` (RTI and Gauss-Newton SQP)
    max_iterations : iteration cap of the converged solvers (SQP / IPOPT)
    tolerance : KKT tolerance of the converged solvers
    qp_max_iterations : iteration cap of the QP solver
    soft_penalty : exact L1 penalty ``rho`` on keep-out slacks (must exceed the largest
        multiplier for exactness; the default is large for the default weights)
    soft_quadratic : small quadratic weight on the slacks (keeps the QP strictly convex)
    max_rate_rad_s : body-rate limit per axis ``|omega_i| <= max`` (rad/s) at nodes 1..N, or None
    keep_out : tuple of :class:`KeepOutCone`
    cmg_min_singularity : lower bound on the CMG singularity measure ``det(B^ B^T)``
        (dimensionless, as :func:`attopt.actuators.cmg.cmg_part`) at nodes 1..N, or None
    fallback : :class:`FallbackLaw`
    quaternion_tolerance : a state whose ``| |q| - 1 |`` exceeds this is refused
    compiled : evaluate the linearisations through C compiled once and cached
        (:mod:`attopt.mpc.nmpc.compiled`; the same maths, falls back to CasADi's virtual machine
        without a compiler)
    """

    horizon_intervals: int = 20
    dt_s: float = 0.5
    rk4_substeps: int = 1
    weights: NMPCWeights = field(default_factory=NMPCWeights)
    solver: NMPCSolver = NMPCSolver.RTI
    qp_backend: QPBackend = QPBackend.AUTO
    max_iterations: int = 50
    tolerance: float = 1e-8
    qp_max_iterations: int = 1000
    soft_penalty: float = 1e4
    soft_quadratic: float = 1e-2
    max_rate_rad_s: tuple | None = None
    keep_out: tuple = ()
    cmg_min_singularity: float | None = None
    fallback: FallbackLaw = field(default_factory=FallbackLaw)
    quaternion_tolerance: float = 1e-3
    compiled: bool = True

    def __post_init__(self):
        s = object.__setattr__
        s(self, "horizon_intervals", _int(self.horizon_intervals, "horizon_intervals", lo=1))
        s(self, "dt_s", _num(self.dt_s, "dt_s", positive=True))
        s(self, "rk4_substeps", _int(self.rk4_substeps, "rk4_substeps", lo=1))
        if not isinstance(self.weights, NMPCWeights):
            raise SpecError("expected an NMPCWeights", field="weights")
        for name, enum_t in (("solver", NMPCSolver), ("qp_backend", QPBackend)):
            v = getattr(self, name)
            if not isinstance(v, enum_t):
                try:
                    s(self, name, enum_t(v))
                except ValueError:
                    raise SpecError(f"expected one of {[e.value for e in enum_t]}, got {v!r}",
                                    field=name) from None
        s(self, "max_iterations", _int(self.max_iterations, "max_iterations", lo=1))
        s(self, "tolerance", _num(self.tolerance, "tolerance", positive=True))
        s(self, "qp_max_iterations", _int(self.qp_max_iterations, "qp_max_iterations", lo=1))
        s(self, "soft_penalty", _num(self.soft_penalty, "soft_penalty", positive=True))
        s(self, "soft_quadratic", _num(self.soft_quadratic, "soft_quadratic", positive=True))
        if self.max_rate_rad_s is not None:  # one limit for all axes, or one per axis
            r = per_actuator(self.max_rate_rad_s, 3, "max_rate_rad_s", unit="rad/s")
            s(self, "max_rate_rad_s", tuple(float(x) for x in r))
        cones = tuple(self.keep_out)
        for i, c in enumerate(cones):
            if not isinstance(c, KeepOutCone):
                raise SpecError("expected a KeepOutCone", field=f"keep_out[{i}]")
        s(self, "keep_out", cones)
        if self.cmg_min_singularity is not None:
            s(self, "cmg_min_singularity", _num(self.cmg_min_singularity, "cmg_min_singularity",
                                                nonneg=True))
        if not isinstance(self.fallback, FallbackLaw):
            raise SpecError("expected a FallbackLaw", field="fallback")
        if not isinstance(self.compiled, bool):
            raise SpecError(f"expected true or false, got {self.compiled!r}", field="compiled")
        s(self, "quaternion_tolerance", _num(self.quaternion_tolerance, "quaternion_tolerance",
                                             positive=True))

    @property
    def horizon_s(self) -> float:
        """Prediction horizon ``N dt`` (s)."""
        return self.horizon_intervals * self.dt_s

    @classmethod
    def from_dict(cls, data, source: str = "<dict>") -> "NMPCSpec":
        """Build from a parsed YAML mapping (schema in ``docs/nmpc-schema.md``); every error
        is a :class:`~attopt.errors.SpecError` naming the source and the key."""
        from attopt.mpc.nmpc.schema import spec_from_dict
        return spec_from_dict(data, source)

    @classmethod
    def from_yaml(cls, path) -> "NMPCSpec":
        """Read a controller file (``docs/nmpc-schema.md``) strictly."""
        from attopt.problem.yaml_io import read_yaml
        return cls.from_dict(read_yaml(path), str(path))

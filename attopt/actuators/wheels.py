"""Reaction and momentum wheel arrays: validated spec, numeric twin and symbolic part.

Conventions (:mod:`attopt.dynamics`): the columns of ``A`` (``axes_B``, 3 x n) are the wheel spin
axes in ``B``; ``h_w`` (N m s) are the wheels' spin momenta about them and ``tau_w`` (N m) the
motor torques **on** the wheels. The array contributes ``h_B = A h_w`` to the total momentum
``H_B = J omega_B + A h_w`` and ``-A hdot_w`` to the body torque, with

    hdot_w = tau_w + tau_f,    tau_f = -c_v Omega - tau_c tanh(Omega / Omega_s)

where ``Omega = h_w / I_s - A^T omega_B`` is the wheel speed relative to the body (rad/s) and
``tau_f`` the bearing friction (viscous ``c_v`` and Coulomb ``tau_c``, the latter in the smooth
``tanh`` form with smoothing speed ``Omega_s``, used by both the symbolic part and the numeric
twin so that they agree). Friction is internal: it changes ``h_w`` and the body rate but not
the total momentum.

``h_w`` is the wheel's *absolute* spin momentum ``I_s (Omega + a^T omega_B)``, so the rigid-body
inertia ``J`` paired with it excludes the wheels' spin inertia about their axes
(``J = J_total - sum I_s a a^T``); for small wheels the difference is negligible.

Motor torque-speed characteristic (course notes, "saturation speed"): the torque available to
*accelerate* a wheel is ``tau_max`` up to a knee speed, then falls linearly to zero at the
saturation speed ``Omega_sat``; braking is always available up to ``tau_max``. Written as the
linear (hence optimiser-friendly) constraint ``-k Omega_sat <= tau + k Omega <= k Omega_sat``
with ``k = tau_max / (Omega_sat - Omega_knee)``, together with ``|tau| <= tau_max``.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section
"Inertia and reaction wheels" (p. 42); see docs/references.md.
"""
from __future__ import annotations

import dataclasses
import operator
from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt._deprecation import renamed_fields
from attopt.actuators._validate import (directions, make_part, per_actuator, rank_report,
                                        readonly, scalar, spec_equal, unit_columns)
from attopt.dynamics.plant import ActuatorPart, Block, PathConstraint
from attopt.errors import DimensionError, InfeasibleError, SpecError
from attopt.validate import checked

__all__ = ["WheelArraySpec", "WheelControllability", "wheel_part", "zonotope_radius",
           "PYRAMID_ELEVATION_RAD"]

#: elevation of the notes' (and benchmark B2/B3's) pyramid axes above the B x-y plane:
#: ``atan(1/sqrt(2))`` = 35.26 deg, i.e. all axis components equal to ``1/sqrt(3)`` in magnitude.
PYRAMID_ELEVATION_RAD = float(np.arctan(1 / np.sqrt(2)))


@dataclass(frozen=True, slots=True)
class WheelControllability:
    """What a wheel array can do about the three body axes.

    Attributes
    ----------
    rank : rank of ``A`` (3 means full three-axis control)
    three_axis : ``rank == 3``
    uncontrollable_B : 3 x (3 - rank) orthonormal basis (in B) of torque directions the array
        cannot produce
    min_singular_value : smallest singular value of ``A`` (0 when rank < 3); a small value means
        a nearly degenerate geometry
    message : plain-language summary
    """

    rank: int
    three_axis: bool
    uncontrollable_B: np.ndarray
    min_singular_value: float
    message: str


@dataclass(frozen=True, slots=True, eq=False)
class WheelArraySpec:
    """A set of reaction (or momentum) wheels with arbitrary spin axes.

    Attributes
    ----------
    axes_B : 3 x n spin axes in B (columns, normalised here; zero length refused)
    spin_inertia_kg_m2 : rotor inertia about its spin axis (kg m^2), n values or one for all
    max_torque_Nm : motor torque limit ``|tau_w| <= max_torque_Nm`` (N m)
    max_momentum_Nms : momentum limit ``|h_w| <= max_momentum_Nms`` (N m s); the speed limit is
        ``max_momentum_Nms / spin_inertia_kg_m2`` (rad/s)
    saturation_speed_rad_s : speed at which the motor can no longer accelerate the wheel
        (rad/s, relative to the body); ``None`` for an ideal motor
    knee_speed_rad_s : speed up to which the full torque is available (rad/s), below
        ``saturation_speed_rad_s``; default 0 (pure back-EMF line)
    viscous_friction_Nms : viscous friction coefficient ``c_v`` (N m s/rad), >= 0
    coulomb_friction_Nm : Coulomb friction torque ``tau_c`` (N m), >= 0
    coulomb_smoothing_rad_s : speed ``Omega_s`` of the ``tanh`` smoothing of Coulomb friction
    bias_momentum_Nms : nominal wheel momenta (N m s), e.g. a momentum-bias wheel; the default
        initial state and the target of momentum management
    require_three_axis : refuse a geometry that cannot produce torque about every body axis
        (set False only on purpose, e.g. a single momentum wheel; :meth:`without` says when it
        is needed)
    """

    axes_B: np.ndarray
    spin_inertia_kg_m2: np.ndarray
    max_torque_Nm: np.ndarray
    max_momentum_Nms: np.ndarray
    saturation_speed_rad_s: np.ndarray | None = None
    knee_speed_rad_s: np.ndarray | None = None
    viscous_friction_Nms: np.ndarray | float = 0.0
    coulomb_friction_Nm: np.ndarray | float = 0.0
    coulomb_smoothing_rad_s: float = 0.5
    bias_momentum_Nms: np.ndarray | float = 0.0
    require_three_axis: bool = True

    def __post_init__(self):
        A = unit_columns(self.axes_B, "axes_B")
        n = A.shape[1]
        s = object.__setattr__
        s(self, "axes_B", A)
        s(self, "spin_inertia_kg_m2", per_actuator(self.spin_inertia_kg_m2, n, "spin_inertia_kg_m2",
                                                  unit="(kg m^2)"))
        s(self, "max_torque_Nm", per_actuator(self.max_torque_Nm, n, "max_torque_Nm",
                                              unit="(N m)"))
        s(self, "max_momentum_Nms", per_actuator(self.max_momentum_Nms, n, "max_momentum_Nms",
                                                 unit="(N m s)"))
        if self.saturation_speed_rad_s is not None:
            sat = per_actuator(self.saturation_speed_rad_s, n, "saturation_speed_rad_s",
                               unit="(rad/s)")
            knee = per_actuator(0.0 if self.knee_speed_rad_s is None else self.knee_speed_rad_s,
                                n, "knee_speed_rad_s", allow_zero=True, unit="(rad/s)")
            if np.any(knee >= sat):
                raise SpecError(f"knee speed {knee.tolist()} must be below the saturation speed "
                                f"{sat.tolist()} (rad/s)", field="knee_speed_rad_s")
            s(self, "saturation_speed_rad_s", sat)
            s(self, "knee_speed_rad_s", knee)
        elif self.knee_speed_rad_s is not None:
            raise SpecError("a knee speed needs a saturation speed", field="knee_speed_rad_s")
        s(self, "viscous_friction_Nms", per_actuator(self.viscous_friction_Nms, n,
                                                     "viscous_friction_Nms", allow_zero=True))
        s(self, "coulomb_friction_Nm", per_actuator(self.coulomb_friction_Nm, n,
                                                    "coulomb_friction_Nm", allow_zero=True))
        s(self, "coulomb_smoothing_rad_s", scalar(self.coulomb_smoothing_rad_s,
                                                  "coulomb_smoothing_rad_s", unit="(rad/s)"))
        bias = per_actuator(self.bias_momentum_Nms, n, "bias_momentum_Nms", positive=False)
        if np.any(np.abs(bias) > self.max_momentum_Nms):
            raise SpecError(f"bias momentum {bias.tolist()} exceeds the momentum limit "
                            f"{self.max_momentum_Nms.tolist()} (N m s)", field="bias_momentum_Nms")
        s(self, "bias_momentum_Nms", bias)
        if self.require_three_axis:
            c = self.controllability()
            if not c.three_axis:
                raise SpecError(c.message + " (pass require_three_axis=False to accept it)",
                                field="axes_B")

    # ------------------------------------------------------------------ presets
    @classmethod
    def orthogonal3(cls, **kw) -> "WheelArraySpec":
        """Three wheels along the B axes x, y, z (limits etc. as keyword arguments)."""
        return cls(axes_B=np.eye(3), **kw)

    @classmethod
    def orthogonal3_skew1(cls, **kw) -> "WheelArraySpec":
        """The notes' 3 + 1 set: wheels on x, y, z and a fourth along ``[1, 1, 1]/sqrt(3)``."""
        A = np.hstack([np.eye(3), np.full((3, 1), 1 / np.sqrt(3))])
        return cls(axes_B=A, **kw)

    @classmethod
    def pyramid4(cls, elevation_rad: float = PYRAMID_ELEVATION_RAD, **kw) -> "WheelArraySpec":
        """Four wheels on a pyramid about B z, axes at azimuths 225, 315, 45, 135 deg.

        Axis ``i`` is ``[cos e cos az_i, cos e sin az_i, sin e]`` with elevation ``e`` above the
        x-y plane (rad). The default ``e = atan(1/sqrt(2))`` gives the notes' (and benchmark
        B2's) matrix with all entries ``+-1/sqrt(3)``; a larger ``e`` favours torque about z.
        """
        e = scalar(elevation_rad, "elevation_rad", positive=False)
        if not 0 < e < np.pi / 2:
            raise SpecError(f"pyramid elevation must be in (0, pi/2) rad, got {e}",
                            field="elevation_rad")
        az = np.deg2rad([225.0, 315.0, 45.0, 135.0])
        A = np.vstack([np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.full(4, np.sin(e))])
        return cls(axes_B=A, **kw)

    # ------------------------------------------------------------------ geometry
    @property
    def n(self) -> int:
        """Number of wheels."""
        return self.axes_B.shape[1]

    @property
    def max_speed_rad_s(self) -> np.ndarray:
        """Speed limit ``max_momentum / spin_inertia`` (rad/s)."""
        return readonly(self.max_momentum_Nms / self.spin_inertia_kg_m2)

    @checked
    def pinv(self) -> np.ndarray:
        """Moore-Penrose pseudo-inverse ``A^* = A^T (A A^T)^-1`` (n x 3), the notes' allocation."""
        return readonly(np.linalg.pinv(self.axes_B))

    @checked
    def controllability(self) -> WheelControllability:
        """Rank of the spin-axis matrix and the torque directions (in B) it cannot reach."""
        r, null, smin = rank_report(self.axes_B)
        if r == 3:
            msg = f"{self.n} wheels span all three body axes (smallest singular value {smin:.3g})"
        else:
            dirs = "; ".join(np.array2string(v, precision=3) for v in null.T)
            msg = (f"{self.n} wheel(s) span only {r} dimension(s): three-axis control is lost; "
                   f"no torque can be produced along {dirs} (B)")
        return WheelControllability(r, r == 3, readonly(null), float(smin if r == 3 else 0.0),
                                    msg)

    def without(self, index: int, *, allow_underactuated: bool = False) -> "WheelArraySpec":
        """The array with wheel ``index`` (0-based) removed, e.g. after a wheel failure.

        Raises
        ------
        InfeasibleError
            if the remaining wheels cannot control all three axes and ``allow_underactuated``
            is False; the message names the lost torque direction(s).
        """
        try:
            index = operator.index(index)
        except TypeError:
            raise SpecError(f"wheel index must be an integer, got {index!r}",
                            field="index") from None
        if not -self.n <= index < self.n:
            raise SpecError(f"no wheel {index} in an array of {self.n}", field="index")
        if self.n == 1:
            raise InfeasibleError("cannot remove the only wheel", field="index")
        keep = np.delete(np.arange(self.n), index)

        def sub(v):
            return None if v is None else np.asarray(v)[keep]

        kw = dict(axes_B=self.axes_B[:, keep], spin_inertia_kg_m2=sub(self.spin_inertia_kg_m2),
                  max_torque_Nm=sub(self.max_torque_Nm),
                  max_momentum_Nms=sub(self.max_momentum_Nms),
                  saturation_speed_rad_s=sub(self.saturation_speed_rad_s),
                  knee_speed_rad_s=sub(self.knee_speed_rad_s),
                  viscous_friction_Nms=sub(self.viscous_friction_Nms),
                  coulomb_friction_Nm=sub(self.coulomb_friction_Nm),
                  coulomb_smoothing_rad_s=self.coulomb_smoothing_rad_s,
                  bias_momentum_Nms=sub(self.bias_momentum_Nms), require_three_axis=False)
        out = WheelArraySpec(**kw)
        c = out.controllability()
        if not c.three_axis and not allow_underactuated:
            raise InfeasibleError(f"after removing wheel {index % self.n}: {c.message}",
                                  field="axes_B")
        return dataclasses.replace(out, require_three_axis=c.three_axis)

    @checked(nonzero=('direction_B',))
    def max_torque_along(self, direction_B) -> np.ndarray:
        """Largest body torque magnitude (N m) the motors can give exactly along unit
        direction(s) ``d`` (B): the largest ``s`` with ``A tau = s d``, ``|tau_i| <= tau_max_i``.

        This is what a direction-preserving allocator can deliver along ``d`` (the radial
        function of the torque zonotope, :func:`zonotope_radius`); shape ``(...)`` for
        directions of shape ``(..., 3)``. For the notes' pyramid it is ``4 tau_max / sqrt(3)``
        along each body axis.
        """
        return zonotope_radius(self.axes_B, self.max_torque_Nm, direction_B)

    @checked(nonzero=('direction_B',))
    def max_momentum_along(self, direction_B) -> np.ndarray:
        """Largest array momentum magnitude (N m s) storable exactly along unit direction(s)
        ``d`` (B): the distance from the origin to the momentum envelope, the boundary of the
        zonotope ``{A h : |h_i| <= h_max_i}``, along ``d`` (:func:`zonotope_radius`)."""
        return zonotope_radius(self.axes_B, self.max_momentum_Nms, direction_B)

    @checked(nonzero=('direction_B',))
    def torque_support(self, direction_B) -> np.ndarray:
        """Support function of the torque zonotope, ``max d . (A tau) = sum_i |d . a_i|
        tau_max_i`` (N m): the largest torque *component* along ``d`` (the torque then generally
        points elsewhere); an upper bound of :meth:`max_torque_along`."""
        return np.abs(directions(direction_B, "direction_B") @ self.axes_B) @ self.max_torque_Nm

    @checked(nonzero=('direction_B',))
    def momentum_support(self, direction_B) -> np.ndarray:
        """Support function of the momentum envelope, ``sum_i |d . a_i| h_max_i`` (N m s): the
        largest momentum component along ``d``; an upper bound of :meth:`max_momentum_along`."""
        return np.abs(directions(direction_B, "direction_B") @ self.axes_B) @ \
            self.max_momentum_Nms

    # ------------------------------------------------------------------ numeric twin
    @checked
    def relative_speed(self, h_w, omega_B) -> np.ndarray:
        """Wheel speeds relative to the body ``h_w / I_s - A^T omega_B`` (rad/s)."""
        h_w = np.asarray(h_w, dtype=float)
        return h_w / self.spin_inertia_kg_m2 - np.asarray(omega_B, dtype=float) @ self.axes_B

    @checked
    def friction_torque(self, speed_rad_s) -> np.ndarray:
        """Bearing friction on the wheels (N m), smooth form (module docstring)."""
        w = np.asarray(speed_rad_s, dtype=float)
        return -self.viscous_friction_Nms * w - self.coulomb_friction_Nm * np.tanh(
            w / self.coulomb_smoothing_rad_s)

    @checked
    def torque_bounds(self, h_w, omega_B) -> tuple[np.ndarray, np.ndarray]:
        """Motor torque interval ``[lo, hi]`` (N m) available now, per wheel.

        ``|tau| <= tau_max`` intersected with the torque-speed characteristic; always contains 0.
        """
        tmax = np.asarray(self.max_torque_Nm)
        lo, hi = -tmax.copy(), tmax.copy()
        if self.saturation_speed_rad_s is not None:
            w = self.relative_speed(h_w, omega_B)
            k = self._emf_gain()
            hi = np.minimum(hi, np.maximum(k * (self.saturation_speed_rad_s - w), 0.0))
            lo = np.maximum(lo, np.minimum(-k * (self.saturation_speed_rad_s + w), 0.0))
        return lo, hi

    @checked
    def saturate(self, tau_cmd, h_w, omega_B) -> np.ndarray:
        """Commanded motor torques clipped to :meth:`torque_bounds` (what the motors deliver)."""
        lo, hi = self.torque_bounds(h_w, omega_B)
        return np.clip(np.asarray(tau_cmd, dtype=float), lo, hi)

    def dynamics(self, q_BN, omega_B, h_w, tau_w, t=0.0):
        """Numeric twin of :attr:`ActuatorPart.dynamics` (numpy, single sample).

        Returns ``(torque_B [N m], h_B [N m s], hdot_w [N m])`` for motor torques ``tau_w``
        (taken as given; apply :meth:`saturate` first to model the motor limits).
        """
        h_w = np.asarray(h_w, dtype=float)
        if h_w.shape != (self.n,):
            raise DimensionError(f"expected {self.n} wheel momenta, got shape {h_w.shape}")
        hdot = np.asarray(tau_w, dtype=float) + self.friction_torque(
            self.relative_speed(h_w, omega_B))
        return -self.axes_B @ hdot, self.axes_B @ h_w, hdot

    def _emf_gain(self) -> np.ndarray:
        return self.max_torque_Nm / (self.saturation_speed_rad_s - self.knee_speed_rad_s)

    def __eq__(self, other):
        return spec_equal(self, other)

    __hash__ = None


@checked(nonneg=('limits',), nonzero=('direction_B',))
def zonotope_radius(M, limits, direction_B) -> np.ndarray:
    """Largest ``s >= 0`` with ``M u = s d``, ``|u_i| <= limits_i``, for unit direction(s) ``d``.

    ``M`` is 3 x n. With rank 3, closed form over the facet normals ``c`` (cross products of
    pairs of columns): ``s = min_{c . d > 0} h(c) / (c . d)`` with the support function
    ``h(c) = sum_i |c . m_i| limits_i``. A rank-deficient ``M`` (e.g. a single momentum wheel)
    is handled by a linear program per direction (0 off the span).
    """
    d = directions(direction_B, "direction_B")
    M = np.asarray(M, dtype=float)
    lim = np.asarray(limits, dtype=float)
    D = d.reshape(-1, 3)
    r, _, _ = rank_report(M)
    if r == 3:
        i, j = np.triu_indices(M.shape[1], 1)
        C = np.cross(M[:, i].T, M[:, j].T)
        nrm = np.linalg.norm(C, axis=1)
        C = C[nrm > 1e-12 * nrm.max()] / nrm[nrm > 1e-12 * nrm.max(), None]
        C = np.vstack([C, -C])
        h = np.abs(C @ M) @ lim
        cd = D @ C.T  # (directions, facets)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(cd > 1e-12, h[None, :] / cd, np.inf)
        out = ratio.min(axis=1)
    else:
        from scipy.optimize import linprog

        n = M.shape[1]
        out = np.empty(len(D))
        for k, dk in enumerate(D):
            res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([M, -dk[:, None]]),
                          b_eq=np.zeros(3), bounds=[(-v, v) for v in lim] + [(0, None)],
                          method="highs")
            out[k] = abs(res.fun) if res.status == 0 else 0.0
    return out.reshape(d.shape[:-1])


def wheel_part(spec: WheelArraySpec, name: str = "wheels") -> ActuatorPart:
    """The :class:`ActuatorPart` of a wheel array.

    State block ``h_w`` (n, N m s, bounded by ``max_momentum_Nms``), input block ``tau_w`` (n,
    N m, motor torque on the wheels, bounded by ``max_torque_Nm``); dynamics as in the module
    docstring; effort ``sum tau_w^2`` (N^2 m^2). With a saturation speed, a path constraint
    ``motor_torque_speed``: ``-k Omega_sat <= tau_w + k Omega <= k Omega_sat`` per wheel.

    Parameters
    ----------
    spec : the wheel array
    name : part name (prefix of its constraints in the assembled plant)
    """
    n = spec.n
    q, w = ca.SX.sym("q_BN", 4), ca.SX.sym("omega_B", 3)
    h, tau, t = ca.SX.sym("h_w", n), ca.SX.sym("tau_w", n), ca.SX.sym("t")
    A = ca.DM(spec.axes_B)
    Is = ca.DM(spec.spin_inertia_kg_m2)
    speed = h / Is - A.T @ w
    fric = -ca.DM(spec.viscous_friction_Nms) * speed - ca.DM(spec.coulomb_friction_Nm) * ca.tanh(
        speed / spec.coulomb_smoothing_rad_s)
    hdot = tau + fric
    dyn = ca.Function(f"{name}_dynamics", [q, w, h, tau, t], [-A @ hdot, A @ h, hdot],
                      ["q_BN", "omega_B", "x_a", "u_a", "t"], ["torque_B", "h_B", "x_a_dot"])
    cons = []
    if spec.saturation_speed_rad_s is not None:
        k = spec._emf_gain()
        g = ca.Function(f"{name}_torque_speed", [q, w, h, tau, t], [tau + ca.DM(k) * speed])
        bound = k * spec.saturation_speed_rad_s
        cons.append(PathConstraint("motor_torque_speed", g, tuple(-bound), tuple(bound), "N m"))
    eff = ca.Function(f"{name}_effort", [h, tau], [ca.dot(tau, tau)])
    hmax, tmax = spec.max_momentum_Nms, spec.max_torque_Nm
    return make_part(name, (Block("h_w", n, -hmax, hmax, "N m s"),),
                     (Block("tau_w", n, -tmax, tmax, "N m"),), dyn, cons, eff,
                     initial_state={"h_w": spec.bias_momentum_Nms})


# former name of spin_inertia_kg_m2 (the YAML key), kept with a DeprecationWarning
renamed_fields(WheelArraySpec, {"spin_inertia_kgm2": "spin_inertia_kg_m2"})


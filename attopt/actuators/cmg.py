"""Single-gimbal control moment gyroscopes (SGCMGs): spec, Jacobian, singularity, envelope,
steering laws and the symbolic part.

Conventions (:mod:`attopt.dynamics`): CMG ``i`` has gimbal axis ``g_i`` and, at gimbal angle
``delta_i = 0``, rotor momentum direction ``s_i`` (both in B, orthonormal); with the transverse
axis ``t_i = g_i x s_i`` its momentum is ``h_i(delta) = H_i (s_i cos delta_i + t_i sin delta_i)``
(N m s). The array momentum is ``h_B = sum h_i`` and ``dh_B/dt = B(delta) delta_dot`` with the
Jacobian columns ``b_i = g_i x h_i(delta) = H_i (-s_i sin delta_i + t_i cos delta_i)``; the body
feels ``-B delta_dot`` (plus the gyroscopic term of the plant). Rotor spin rates are constant
and the gimbal inertia is neglected (the notes' ``I_dot omega`` term).

Singularity measure ``m(delta) = det(B^ B^T)`` with ``B^ = B / H_ref`` (``H_ref`` the mean
rotor momentum), dimensionless: 0 at a singular configuration (all ``b_i`` in one plane, no
torque along its normal), ``16 sin^2(beta) cos^4(beta)`` for the pyramid at ``delta = 0``.

Pyramid preset (course notes, "Control moment gyroscopes"): pyramid axis along body x, skew
angle ``beta``, columns exactly the notes' ``h_CMG`` and ``B`` matrices.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section
"Control moment gyroscopes" (p. 48); see docs/references.md.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from attopt._deprecation import renamed_fields
from attopt.actuators._validate import (directions, make_part, per_actuator, readonly, scalar,
                                        spec_equal, unit_columns)
from attopt.dynamics.plant import ActuatorPart, Block, PathConstraint
from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.validate import checked

__all__ = ["CMGArraySpec", "cmg_part", "steer_pinv", "steer_sr", "steer_null_motion",
           "PYRAMID_SKEW_RAD"]

#: the skew angle that makes the pyramid's momentum envelope nearly spherical (54.74 deg)
PYRAMID_SKEW_RAD = float(np.arccos(1 / np.sqrt(3)))


@dataclass(frozen=True, slots=True, eq=False)
class CMGArraySpec:
    """An array of single-gimbal CMGs.

    Attributes
    ----------
    gimbal_axes_B : 3 x n gimbal axes in B (normalised)
    spin_axes_B : 3 x n rotor momentum directions at zero gimbal angle, normal to the gimbal
        axes (normalised; refused if not normal to 1e-6)
    rotor_momentum_Nms : rotor angular momentum ``H_i`` (N m s), > 0
    max_gimbal_rate_rad_s : gimbal rate limit (rad/s), > 0
    gimbal_angles_rad : gimbal angles at the start (rad), default 0 (the YAML key
        ``initial.gimbal_angles_rad``; formerly ``initial_gimbal_rad``)
    require_three_axis : refuse arrays that cannot give three-axis torque at the initial gimbal
        angles (fewer than 3 CMGs, or a singular start)
    """

    gimbal_axes_B: np.ndarray
    spin_axes_B: np.ndarray
    rotor_momentum_Nms: np.ndarray
    max_gimbal_rate_rad_s: np.ndarray
    gimbal_angles_rad: np.ndarray | float = 0.0
    require_three_axis: bool = True
    transverse_axes_B: np.ndarray = field(init=False, repr=False)
    """``t_i = g_i x s_i`` (3 x n), derived."""

    def __post_init__(self):
        s = object.__setattr__
        G = unit_columns(self.gimbal_axes_B, "gimbal_axes_B")
        n = G.shape[1]
        S = unit_columns(self.spin_axes_B, "spin_axes_B")
        if S.shape != G.shape:
            raise DimensionError(f"spin_axes_B must be 3 x {n} like gimbal_axes_B, got "
                                 f"{S.shape}", field="spin_axes_B")
        dots = np.abs(np.sum(G * S, axis=0))
        if np.any(dots > 1e-6):
            i = int(np.argmax(dots))
            raise SpecError(f"spin axis {i} is not normal to its gimbal axis (cos = {dots[i]:.3g})",
                            field="spin_axes_B")
        s(self, "gimbal_axes_B", G)
        s(self, "spin_axes_B", S)
        s(self, "transverse_axes_B", readonly(np.cross(G.T, S.T).T))
        s(self, "rotor_momentum_Nms", per_actuator(self.rotor_momentum_Nms, n,
                                                   "rotor_momentum_Nms", unit="(N m s)"))
        s(self, "max_gimbal_rate_rad_s", per_actuator(self.max_gimbal_rate_rad_s, n,
                                                      "max_gimbal_rate_rad_s", unit="(rad/s)"))
        s(self, "gimbal_angles_rad", per_actuator(self.gimbal_angles_rad, n,
                                                   "gimbal_angles_rad", positive=False))
        if self.require_three_axis:
            if n < 3:
                raise SpecError(f"{n} CMG(s) cannot give three-axis torque (at least 3 needed)",
                                field="gimbal_axes_B")
            m = self.singularity_measure(self.gimbal_angles_rad)
            if m < 1e-9:
                raise SpecError(f"the initial gimbal angles are singular (det(B B^T)/H^6 = "
                                f"{m:.3g}): no torque about some axis", field="gimbal_angles_rad")

    @classmethod
    def pyramid4(cls, beta_rad: float = PYRAMID_SKEW_RAD, *, rotor_momentum_Nms,
                 max_gimbal_rate_rad_s, **kw) -> "CMGArraySpec":
        """The notes' 4-CMG pyramid (pyramid axis body x, skew angle ``beta``, zero momentum at
        ``delta = 0``): ``h_1 = H [sb sd1, -cd1, -cb sd1]``, ``h_2 = H [sb sd2, cb sd2, -cd2]``,
        ``h_3 = H [sb sd3, cd3, cb sd3]``, ``h_4 = H [sb sd4, -cb sd4, cd4]``."""
        b = scalar(beta_rad, "beta_rad", positive=False)
        if not 0 < b < np.pi / 2:
            raise SpecError(f"skew angle must be in (0, pi/2) rad, got {b}", field="beta_rad")
        cb, sb = np.cos(b), np.sin(b)
        S = np.array([[0, -1, 0], [0, 0, -1], [0, 1, 0], [0, 0, 1]], float).T
        T = np.array([[sb, 0, -cb], [sb, cb, 0], [sb, 0, cb], [sb, -cb, 0]]).T
        G = np.cross(S.T, T.T).T  # g = s x t for the right-handed triad (s, t, g)
        return cls(gimbal_axes_B=G, spin_axes_B=S, rotor_momentum_Nms=rotor_momentum_Nms,
                   max_gimbal_rate_rad_s=max_gimbal_rate_rad_s, **kw)

    # ------------------------------------------------------------------ geometry
    @property
    def n(self) -> int:
        """Number of CMGs."""
        return self.gimbal_axes_B.shape[1]

    @property
    def h_ref(self) -> float:
        """Mean rotor momentum (N m s), the scale of the singularity measure."""
        return float(np.mean(self.rotor_momentum_Nms))

    def _delta(self, delta):
        d = np.asarray(delta, dtype=float)
        if d.shape != (self.n,):
            raise DimensionError(f"expected {self.n} gimbal angles, got shape {d.shape}")
        if not np.all(np.isfinite(d)):
            raise NonFiniteError("gimbal angles are not finite")
        return d

    @checked
    def momentum_columns(self, delta) -> np.ndarray:
        """Individual momenta ``h_i(delta)`` as columns (3 x n, N m s, B)."""
        d = self._delta(delta)
        return self.rotor_momentum_Nms * (self.spin_axes_B * np.cos(d)
                                          + self.transverse_axes_B * np.sin(d))

    @checked
    def momentum(self, delta) -> np.ndarray:
        """Array momentum ``h_B = sum h_i(delta)`` (N m s, B)."""
        return self.momentum_columns(delta).sum(axis=1)

    @checked
    def jacobian(self, delta) -> np.ndarray:
        """``B(delta) = dh_B/d delta`` (3 x n, N m s / rad)."""
        d = self._delta(delta)
        return self.rotor_momentum_Nms * (-self.spin_axes_B * np.sin(d)
                                          + self.transverse_axes_B * np.cos(d))

    @checked
    def singularity_measure(self, delta) -> float:
        """``det(B^ B^T)``, ``B^ = B / H_ref`` (dimensionless, 0 when singular)."""
        Bh = self.jacobian(delta) / self.h_ref
        return float(np.linalg.det(Bh @ Bh.T))

    @checked
    def singular_direction(self, delta) -> np.ndarray:
        """Unit vector (B) of the direction with the least torque capability at ``delta``."""
        U, _, _ = np.linalg.svd(self.jacobian(delta))
        return U[:, -1]

    @checked(nonzero=('directions_B',))
    def momentum_envelope(self, directions_B) -> np.ndarray:
        """Support function of the momentum envelope (N m s): the largest component of the
        array momentum along unit direction(s) ``u``, ``max_delta u . h_B(delta)``.

        Each CMG's momentum sweeps the circle normal to its gimbal axis, so its largest
        projection on ``u`` is ``H_i sqrt(1 - (u . g_i)^2)``:
        ``H_env(u) = sum_i H_i sqrt(1 - (u . g_i)^2)``. It is attained at the saturation
        configuration :meth:`saturation_gimbal_angles` ``(u)``, the point of the envelope (the
        outer saturation surface) whose outward normal is ``u``; where the envelope is not
        convex (dimples about the gimbal axes) the momentum storable exactly along ``u`` is
        smaller. Internal singular surfaces lie inside the envelope and are not part of it.
        """
        u = directions(directions_B, "directions_B")
        c = u @ self.gimbal_axes_B
        return np.sqrt(np.clip(1.0 - c**2, 0.0, None)) @ self.rotor_momentum_Nms

    @checked(nonzero=('normal_B',))
    def saturation_gimbal_angles(self, normal_B) -> np.ndarray:
        """Gimbal angles (rad, n) putting every rotor momentum along the projection of the unit
        vector ``n`` on its gimbal plane: ``delta_i = atan2(t_i . n, s_i . n)``.

        ``momentum(delta)`` is then the envelope point with outward normal ``n``,
        ``n . momentum(delta) = momentum_envelope(n)``, and the configuration is singular
        (every ``b_i`` normal to ``n``: no torque along ``n``). A CMG whose gimbal axis is
        along ``n`` contributes nothing along ``n`` at any angle; it gets 0.
        """
        n = directions(normal_B, "normal_B")
        if n.shape != (3,):
            raise DimensionError(f"expected one direction (3,), got shape {n.shape}",
                                 field="normal_B")
        sn, tn = n @ self.spin_axes_B, n @ self.transverse_axes_B
        small = np.hypot(sn, tn) < 1e-12
        return np.where(small, 0.0, np.arctan2(tn, np.where(small, 1.0, sn)))

    def dynamics(self, q_BN, omega_B, delta, delta_dot, t=0.0):
        """Numeric twin: ``(torque_B = -B delta_dot [N m], h_B [N m s], delta_dot [rad/s])``."""
        dd = np.asarray(delta_dot, dtype=float)
        return -self.jacobian(delta) @ dd, self.momentum(delta), dd

    def __eq__(self, other):
        return spec_equal(self, other)

    __hash__ = None


# ---------------------------------------------------------------------- steering laws
def _hdot(hdot_B):
    h = np.asarray(hdot_B, dtype=float)
    if h.shape != (3,) or not np.all(np.isfinite(h)):
        raise NonFiniteError(f"commanded momentum rate must be 3 finite values, got {h}")
    return h


@checked
def steer_pinv(spec: CMGArraySpec, delta, hdot_B) -> np.ndarray:
    """Moore-Penrose steering ``delta_dot = B^T (B B^T)^-1 hdot`` (rad/s).

    ``hdot_B`` (N m, B) is the commanded array momentum rate, i.e. minus the torque the CMGs
    must put on the body (the notes' ``delta_dot = -B^* [M_c + omega x A h_r]``). Unbounded
    near singularity; at an exact singularity the least-squares (``pinv``) answer.
    """
    return np.linalg.pinv(spec.jacobian(delta)) @ _hdot(hdot_B)


@checked(nonneg=('lambda0', 'mu'))
def steer_sr(spec: CMGArraySpec, delta, hdot_B, lambda0: float = 0.01, mu: float = 10.0
             ) -> np.ndarray:
    """Singularity-robust inverse ``delta_dot = B^T (B B^T + lambda H_ref^2 I)^-1 hdot``.

    ``lambda = lambda0 exp(-mu m(delta))`` grows as the singularity measure ``m`` falls (Wie's
    schedule). Bounded everywhere: ``|delta_dot| <= |hdot| / (2 sqrt(lambda) H_ref)``; the price
    is a torque error near singularity (and it does not escape an exact one by itself).
    """
    B = spec.jacobian(delta)
    lam = float(lambda0) * np.exp(-float(mu) * spec.singularity_measure(delta))
    return B.T @ np.linalg.solve(B @ B.T + lam * spec.h_ref**2 * np.eye(3), _hdot(hdot_B))


def _measure_gradient(spec, delta, step=1e-6):
    d = np.asarray(delta, dtype=float)
    g = np.zeros(spec.n)
    for i in range(spec.n):
        e = np.zeros(spec.n)
        e[i] = step
        g[i] = (spec.singularity_measure(d + e) - spec.singularity_measure(d - e)) / (2 * step)
    return g


@checked
def steer_null_motion(spec: CMGArraySpec, delta, hdot_B, gain: float = 1.0) -> np.ndarray:
    """Pseudo-inverse plus null motion ``delta_dot = B^+ hdot + k (I - B^+ B) grad m``.

    The null-motion term (notes: ``B delta_dot_n = 0``) leaves the torque unchanged and moves the
    gimbals up the gradient of the singularity measure, away from singular configurations
    (``gain`` in rad/s per unit measure gradient).
    """
    B = spec.jacobian(delta)
    Bp = np.linalg.pinv(B)
    null = (np.eye(spec.n) - Bp @ B) @ _measure_gradient(spec, delta)
    return Bp @ _hdot(hdot_B) + float(gain) * null


# ---------------------------------------------------------------------- symbolic part
def _lincomb(C, v):
    """``C @ v`` for a constant matrix ``C`` (numpy) and an SX vector ``v``, written with few
    operations: exact zeros of ``C`` skipped and, in each row, the entries of one magnitude
    summed (with their signs) before a single multiplication (none for magnitude 1). The same
    value as the plain product up to the order of the floating-point sums."""
    C = np.asarray(C, dtype=float)
    rows = []
    for r in C:
        groups = {}
        for j in np.flatnonzero(r):
            groups.setdefault(abs(float(r[j])), []).append(j)
        acc = None
        for mag, js in groups.items():
            pos = [v[j] for j in js if r[j] > 0]
            neg = [v[j] for j in js if r[j] < 0]
            e = pos[0] if pos else -neg[0]
            for x in pos[1:]:
                e = e + x
            for x in (neg if pos else neg[1:]):
                e = e - x
            term = e if mag == 1.0 else mag * e
            acc = term if acc is None else acc + term
        rows.append(ca.SX(0) if acc is None else acc)
    return ca.vertcat(*rows)


def _singularity_expr(spec: CMGArraySpec, c, s):
    """``det(B^ B^T)`` by the Cauchy-Binet formula: the sum over the gimbal triples ``i < j < k``
    of ``det[b^_i b^_j b^_k]^2`` (for ``n = 3`` the square of the one determinant, for ``n < 3``
    zero, as ``det(B^ B^T)`` of a rank-deficient ``B^``).

    ``b^_i = (H_i / H_ref) (t_i cos delta_i - s_i sin delta_i)`` is linear in
    ``(cos delta_i, sin delta_i)``, so each 3 x 3 minor is a trilinear form in the three gimbals'
    cosines and sines whose eight coefficients are constant scalar triple products of the unit
    vectors ``t`` and ``-s`` (computed here in numpy; exact zeros dropped), evaluated in nested
    (Horner) form. Far smaller value, Jacobian and Hessian expressions than ``det`` of the
    symbolic 3 x 3 product, same value to round-off."""
    Hn = spec.rotor_momentum_Nms / spec.h_ref
    V = (spec.transverse_axes_B, -spec.spin_axes_B)  # b^_i / Hn_i = V0_i cos + V1_i sin
    trig = [(c[i], s[i]) for i in range(spec.n)]
    total = None
    for i, j, k in itertools.combinations(range(spec.n), 3):
        scale = Hn[i] * Hn[j] * Hn[k]
        minor = None
        for ai in (0, 1):
            mid = None
            for aj in (0, 1):
                w = np.cross(V[ai][:, i], V[aj][:, j])
                co = np.array([[scale * float(w @ V[ak][:, k]) for ak in (0, 1)]])
                if not np.any(co):
                    continue
                term = trig[j][aj] * _lincomb(co, ca.vertcat(*trig[k]))[0]
                mid = term if mid is None else mid + term
            if mid is not None:
                term = trig[i][ai] * mid
                minor = term if minor is None else minor + term
        if minor is not None:
            total = minor * minor if total is None else total + minor * minor
    return ca.SX(0) if total is None else total


@checked(nonneg=('min_singularity',), nonfinite_out=True)  # inf bounds = unbounded
def cmg_part(spec: CMGArraySpec, min_singularity: float | None = None, name: str = "cmg"
             ) -> ActuatorPart:
    """The :class:`ActuatorPart` of a CMG array.

    State block ``delta`` (n gimbal angles, rad), input block ``delta_dot`` (n, rad/s, bounded
    by ``max_gimbal_rate_rad_s``); ``torque_B = -B(delta) delta_dot`` (N m, B),
    ``h_B = sum h_i(delta)`` (N m s, B); effort ``sum delta_dot^2``. With ``min_singularity`` a
    path constraint ``singularity``: ``det(B^ B^T) >= min_singularity`` (dimensionless,
    :class:`CMGArraySpec`) keeps the slew away from singular configurations.

    The expressions are written for cheap derivatives (the slew NLP evaluates their Hessians):
    ``cos delta`` and ``sin delta`` computed once and shared, the rotor momenta folded into the
    constant axes, equal constants factored out of the sums, and the singularity measure as the
    Cauchy-Binet sum of squared 3 x 3 minors of ``B^`` (:func:`_singularity_expr`); values equal
    the numeric twin (:meth:`CMGArraySpec.dynamics`, :meth:`~CMGArraySpec.singularity_measure`)
    to round-off.
    """
    n = spec.n
    q, w = ca.SX.sym("q_BN", 4), ca.SX.sym("omega_B", 3)
    d, dd, t = ca.SX.sym("delta", n), ca.SX.sym("delta_dot", n), ca.SX.sym("t")
    H = spec.rotor_momentum_Nms
    SH, TH = spec.spin_axes_B * H, spec.transverse_axes_B * H  # H_i s_i, H_i t_i (N m s)
    cd, sd = ca.cos(d), ca.sin(d)
    h_B = _lincomb(np.hstack([SH, TH]), ca.vertcat(cd, sd))  # sum H_i (s_i cos + t_i sin)
    # -B delta_dot = sum H_i (s_i sin - t_i cos) delta_dot_i
    torque = _lincomb(np.hstack([SH, -TH]), ca.vertcat(sd * dd, cd * dd))
    dyn = ca.Function(f"{name}_dynamics", [q, w, d, dd, t], [torque, h_B, dd],
                      ["q_BN", "omega_B", "x_a", "u_a", "t"], ["torque_B", "h_B", "x_a_dot"])
    cons = []
    if min_singularity is not None:
        min_singularity = scalar(min_singularity, "min_singularity", allow_zero=True,
                                 unit="(dimensionless)")
        g = ca.Function(f"{name}_singularity", [q, w, d, dd, t], [_singularity_expr(spec, cd, sd)])
        cons.append(PathConstraint("singularity", g, (float(min_singularity),), (np.inf,), "-",
                                   needs_inputs=False))
    eff = ca.Function(f"{name}_effort", [d, dd], [ca.dot(dd, dd)])
    rmax = spec.max_gimbal_rate_rad_s
    return make_part(name, (Block("delta", n, None, None, "rad"),),
                     (Block("delta_dot", n, -rmax, rmax, "rad/s"),), dyn, cons, eff,
                     initial_state={"delta": spec.gimbal_angles_rad})


# former name of gimbal_angles_rad (the YAML key), kept with a DeprecationWarning
renamed_fields(CMGArraySpec, {"initial_gimbal_rad": "gimbal_angles_rad"})

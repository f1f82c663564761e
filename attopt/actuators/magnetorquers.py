"""Magnetorquers: dipole limits, torque ``m x B`` along the orbit, the notes' control laws,
B-dot detumbling and wheel momentum dumping.

Conventions (:mod:`attopt.dynamics`): coil ``i`` has axis ``c_i`` (columns of ``axes_B``, B) and
dipole ``d_i`` (A m^2, ``|d_i| <= max_dipole``); the spacecraft dipole is ``m_B = C d`` and the
torque ``T_B = m_B x B_B`` (N m) with the geomagnetic field in body axes
``B_B = A_BN(q_BN) B_N(r_N(t), t)`` (T) from :class:`attopt.environment.magnetic_field.TiltedDipole`
(the one field model of attopt) along a :class:`attopt.environment.orbit.KeplerOrbit`.

Control laws (course notes, "Magnetic actuators"), all numpy, for a commanded torque ``M``:

* :func:`cross_product_law` ``m = B x M / |B|^2`` (gives only the part of ``M`` normal to ``B``);
* :func:`two_axis_law` one coil unused (the notes' ``D_x = 0``: ``D_z = M_y / B_x``,
  ``D_y = -M_z / B_x``) with the residual torque on the unused axis;
* :func:`hybrid_law` x/y coils + a wheel on z, the notes' nonsingular allocation
  ``[D_x, D_y, -hdot_z] = (1/B_z) [[0,-1,0],[1,0,0],[B_x,B_y,B_z]] M`` (valid while ``B_z != 0``);
* :func:`bdot_law` ``m = -k dB_B/dt`` (and its bang-bang form) for detumbling;
* :func:`dumping_sign_law` (the notes: wheels braked at a constant torque ``-T sign(h)`` with
  the magnetorquers asked for ``-T sign(h)``) and :func:`dumping_proportional_law`
  (``T_des = -k h_B``; the wheels absorb exactly the magnetic torque, so the body is not
  disturbed and ``|h_B|`` never grows: ``d|h_B|^2/dt = -2 k |h_perp|^2``).

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section
"Magnetic actuators" (p. 53); see docs/references.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt.actuators._validate import (make_part, per_actuator, rank_report, scalar, spec_equal,
                                        unit_columns)
from attopt.dynamics.plant import ActuatorPart, Block
from attopt.dynamics.quaternion import quat_rotate_to_body
from attopt.dynamics.symbolic import quat_to_dcm_expr
from attopt.environment.magnetic_field import TiltedDipole
from attopt.environment.orbit import KeplerOrbit
from attopt.errors import DimensionError, InfeasibleError, NonFiniteError, SpecError
from attopt.validate import checked

__all__ = ["MagnetorquerArraySpec", "MagnetorquerSpec", "magnetorquer_part", "cross_product_law", "two_axis_law",
           "hybrid_law", "bdot_law", "bdot_bang_bang", "dumping_sign_law",
           "dumping_proportional_law", "field_body"]


@dataclass(frozen=True, slots=True, eq=False)
class MagnetorquerArraySpec:
    """A set of magnetorquer coils (torque rods).

    Attributes
    ----------
    max_dipole_Am2 : dipole limit per coil (A m^2), > 0
    axes_B : 3 x k coil axes in B (default: the three body axes)
    require_three_axis : refuse coil sets whose dipoles do not span 3-D (e.g. two rods) unless
        False; note that even three coils give torque only normal to B at any instant
    """

    max_dipole_Am2: np.ndarray
    axes_B: np.ndarray = None
    require_three_axis: bool = True

    def __post_init__(self):
        C = unit_columns(np.eye(3) if self.axes_B is None else self.axes_B, "axes_B")
        object.__setattr__(self, "axes_B", C)
        object.__setattr__(self, "max_dipole_Am2", per_actuator(
            self.max_dipole_Am2, C.shape[1], "max_dipole_Am2", unit="(A m^2)"))
        if self.require_three_axis:
            r, null, _ = rank_report(C)
            if r < 3:
                raise SpecError(f"{C.shape[1]} coil(s) span only {r} dipole direction(s); "
                                "pass require_three_axis=False for a deliberate 2-axis set",
                                field="axes_B")

    @property
    def n(self) -> int:
        """Number of coils."""
        return self.axes_B.shape[1]

    @checked
    def dipole_B(self, d) -> np.ndarray:
        """Spacecraft dipole ``m_B = C d`` (A m^2, B) for coil dipoles ``d`` (..., k)."""
        return np.asarray(d, dtype=float) @ self.axes_B.T

    @checked
    def torque_B(self, d, field_B) -> np.ndarray:
        """Torque ``(C d) x B_B`` (N m, B) for coil dipoles ``d`` and field ``B_B`` (T)."""
        return np.cross(self.dipole_B(d), np.asarray(field_B, dtype=float))

    @checked
    def saturate(self, d, *, keep_direction: bool = True) -> np.ndarray:
        """Coil dipoles within the limits: scaled together (default) or clipped per coil."""
        d = np.asarray(d, dtype=float)
        lim = self.max_dipole_Am2
        if keep_direction:
            r = np.max(np.abs(d) / lim, axis=-1, keepdims=True)
            return d / np.maximum(r, 1.0)
        return np.clip(d, -lim, lim)

    @checked
    def coil_dipoles(self, m_B) -> np.ndarray:
        """Coil dipoles giving (the reachable part of) a body dipole ``m_B`` (least squares)."""
        return np.asarray(m_B, dtype=float) @ np.linalg.pinv(self.axes_B).T

    def dynamics(self, q_BN, omega_B, x_a, d, t, orbit: KeplerOrbit,
                 field: TiltedDipole = TiltedDipole()):
        """Numeric twin of the part: ``(torque_B [N m], h_B = 0, x_a_dot = [])``."""
        return self.torque_B(d, field_body(q_BN, t, orbit, field)), np.zeros(3), np.zeros(0)

    def __eq__(self, other):
        return spec_equal(self, other)

    __hash__ = None


@checked
def field_body(q_BN, t, orbit: KeplerOrbit, field: TiltedDipole = TiltedDipole()) -> np.ndarray:
    """Geomagnetic field in body axes ``A_BN(q) B_N(r_N(t), t)`` (T) along ``orbit``."""
    r_N, _ = orbit.state(t)
    return quat_rotate_to_body(np.asarray(q_BN, dtype=float), field.field_N(r_N, t))


def magnetorquer_part(spec: MagnetorquerArraySpec, orbit: KeplerOrbit,
                      field: TiltedDipole = TiltedDipole(), name: str = "magnetorquers"
                      ) -> ActuatorPart:
    """The :class:`ActuatorPart` of a magnetorquer set flying ``orbit`` in ``field``.

    Input block ``m`` (k coil dipoles, A m^2, bounded by ``max_dipole_Am2``), no states;
    ``torque_B = (C m) x A_BN(q) B_N(r_N(t), t)``; effort ``sum m^2`` (coil power ~ current^2).
    Time ``t`` (s) is the orbit's and the field's time from their epoch.

    Parameters
    ----------
    spec : the coils
    orbit : the orbit giving ``r_N(t)`` (its ``state_function``)
    field : any field model with ``field_N(r_N, t)`` and ``field_function()`` (T, in N);
        the tilted dipole by default (an IGRF model with the same two methods plugs in)
    name : part name
    """
    if not callable(getattr(field, "field_function", None)):
        raise SpecError(f"{type(field).__name__} has no symbolic field_function(), so it cannot "
                        "be used in the optimiser; use TiltedDipole there (the numeric twin "
                        "MagnetorquerArraySpec.dynamics accepts any model with field_N)",
                        field="field")
    k = spec.n
    q, w = ca.SX.sym("q_BN", 4), ca.SX.sym("omega_B", 3)
    xa, m, t = ca.SX.sym("x_a", 0), ca.SX.sym("m", k), ca.SX.sym("t")
    r_N, _ = orbit.state_function()(t)
    B_N = field.field_function()(r_N, t)
    B_B = quat_to_dcm_expr(q) @ B_N
    torque = ca.cross(ca.DM(spec.axes_B) @ m, B_B)
    dyn = ca.Function(f"{name}_dynamics", [q, w, xa, m, t], [torque, ca.SX.zeros(3),
                                                             ca.SX.zeros(0)],
                      ["q_BN", "omega_B", "x_a", "u_a", "t"], ["torque_B", "h_B", "x_a_dot"])
    eff = ca.Function(f"{name}_effort", [xa, m], [ca.dot(m, m)])
    lim = spec.max_dipole_Am2
    return make_part(name, (), (Block("m", k, -lim, lim, "A m^2"),), dyn, (), eff)


# ---------------------------------------------------------------------- control laws
def _vec(v, name):
    v = np.asarray(v, dtype=float)
    if v.shape[-1:] != (3,):
        raise DimensionError(f"{name} must have shape (..., 3), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise NonFiniteError(f"{name} is not finite")
    return v


@checked
def cross_product_law(torque_cmd_B, field_B) -> np.ndarray:
    """The notes' law ``m = B x M_c / |B|^2`` (A m^2, B); achieved torque = ``M_c`` normal to B."""
    M, B = _vec(torque_cmd_B, "torque_cmd_B"), _vec(field_B, "field_B")
    b2 = np.sum(B * B, axis=-1, keepdims=True)
    if np.any(b2 == 0):
        raise InfeasibleError("zero magnetic field: no magnetic torque possible", field="field_B")
    return np.cross(B, M) / b2


@checked(within={'unused_axis': (0, 2)}, positive=('tol_T',))
def two_axis_law(torque_cmd_B, field_B, unused_axis: int = 0, tol_T: float = 1e-12):
    """Two coils, one body axis unused (notes: ``D_x = 0``).

    With ``(i, j, k)`` the cyclic order starting at ``unused_axis = i``:
    ``D_k = M_j / B_i``, ``D_j = -M_k / B_i``, so the torque about ``j`` and ``k`` is exact and
    about ``i`` a residual ``D_j B_k - D_k B_j`` remains.

    Returns
    -------
    (m_B, residual) : body dipole (A m^2) and the residual torque about the unused axis (N m)
    """
    M, B = _vec(torque_cmd_B, "torque_cmd_B"), _vec(field_B, "field_B")
    i = int(unused_axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    if abs(B[i]) <= tol_T:
        raise InfeasibleError(f"field component along axis {i} vanishes: the two-axis law is "
                              "singular here", field="field_B")
    m = np.zeros(3)
    m[k] = M[j] / B[i]
    m[j] = -M[k] / B[i]
    return m, float(m[j] * B[k] - m[k] * B[j])


@checked(positive=('tol_T',))
def hybrid_law(torque_cmd_B, field_B, tol_T: float = 1e-12):
    """x/y magnetorquers + a wheel on +z: the notes' nonsingular allocation.

    Returns
    -------
    (m_B, tau_wheel) : dipole ``[D_x, D_y, 0]`` (A m^2) and the motor torque on the z wheel
        (N m, attopt convention: the wheel's body torque is ``-tau_wheel`` about z, i.e. the
        notes' ``-hdot_z``), reproducing ``M_c`` exactly while ``B_z != 0``.
    """
    M, B = _vec(torque_cmd_B, "torque_cmd_B"), _vec(field_B, "field_B")
    if abs(B[2]) <= tol_T:
        raise InfeasibleError("B_z vanishes: the magnetorquer + z-wheel allocation is singular",
                              field="field_B")
    K = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [B[0], B[1], B[2]]]) / B[2]
    Dx, Dy, minus_hdot = K @ M
    return np.array([Dx, Dy, 0.0]), float(-minus_hdot)


@checked(nonneg=('gain',))
def bdot_law(Bdot_B, gain: float, spec: MagnetorquerArraySpec | None = None) -> np.ndarray:
    """B-dot detumbling ``m = -k dB_B/dt`` (A m^2); with ``spec``, scaled into the limits.

    ``gain`` in A m^2 s / T. For a tumbling body ``dB_B/dt ~ -omega x B_B`` and the torque
    ``m x B = -k |B|^2 omega_perp`` removes kinetic energy.
    """
    m = -scalar(gain, "gain", allow_zero=True, unit="(A m^2 s / T)") * _vec(Bdot_B, "Bdot_B")
    if spec is None:
        return m
    return spec.dipole_B(spec.saturate(spec.coil_dipoles(m)))


@checked
def bdot_bang_bang(Bdot_B, spec: MagnetorquerArraySpec) -> np.ndarray:
    """Bang-bang B-dot ``d_i = -d_max,i sign(c_i . dB/dt)`` (body dipole, A m^2)."""
    Bd = _vec(Bdot_B, "Bdot_B")
    d = -spec.max_dipole_Am2 * np.sign(Bd @ spec.axes_B)
    return spec.dipole_B(d)


@checked(nonneg=('torque_Nm',))
def dumping_sign_law(h_w, wheel_axes_B, field_B, torque_Nm: float, spec: MagnetorquerArraySpec):
    """The notes' momentum-dumping law.

    Wheels braked at ``tau_w = -T sign(h_w)`` and the magnetorquers asked for the torque
    ``-T A sign(h_w)`` (per body axis for wheels on the body axes, the notes'
    ``T_sc = -T sign(h_r)``), realised with the cross-product law and the dipole limits.

    Returns
    -------
    (m_B, tau_w, net_torque_B) : dipole (A m^2), wheel motor torques (N m) and the resulting
        net torque on the body (N m): the component of the demand along B is lost, so the body
        is disturbed.
    """
    A = np.asarray(wheel_axes_B, dtype=float)
    h = np.asarray(h_w, dtype=float)
    B = _vec(field_B, "field_B")
    tau_w = -float(torque_Nm) * np.sign(h)
    T_des = A @ tau_w
    m = spec.dipole_B(spec.saturate(spec.coil_dipoles(cross_product_law(T_des, B))))
    net = np.cross(m, B) - A @ tau_w
    return m, tau_w, net


@checked(nonneg=('gain_per_s',))
def dumping_proportional_law(h_w, wheel_axes_B, field_B, gain_per_s: float,
                             spec: MagnetorquerArraySpec):
    """Proportional momentum dumping ``T_des = -k A h_w`` with the wheels absorbing it.

    ``m = B x T_des / |B|^2`` within the limits, ``T_mag = m x B`` and ``tau_w = A^* T_mag`` so
    the net body torque ``T_mag - A tau_w`` is zero (for a 3-axis wheel set) and the wheel
    momentum changes by ``T_mag = -k h_perp``: it never grows.

    Returns
    -------
    (m_B, tau_w, net_torque_B) as :func:`dumping_sign_law`.
    """
    A = np.asarray(wheel_axes_B, dtype=float)
    h_B = A @ np.asarray(h_w, dtype=float)
    B = _vec(field_B, "field_B")
    T_des = -float(gain_per_s) * h_B
    m = spec.dipole_B(spec.saturate(spec.coil_dipoles(cross_product_law(T_des, B))))
    T_mag = np.cross(m, B)
    tau_w = np.linalg.pinv(A) @ T_mag
    return m, tau_w, T_mag - A @ tau_w


MagnetorquerSpec = MagnetorquerArraySpec
"""Deprecated name of :class:`MagnetorquerArraySpec` (spec classes of actuator sets are named
``<Device>ArraySpec``); kept so existing code keeps working."""

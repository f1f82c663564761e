"""External torques on the spacecraft, as :class:`attopt.dynamics.plant.ExternalTorque` parts.

All torques are in N m, body components (B). ``t`` is time in seconds since the orbit epoch.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from attopt.dynamics.plant import ExternalTorque
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.dynamics.symbolic import quat_to_dcm_expr
from attopt.environment.orbit import KeplerOrbit
from attopt.errors import DimensionError, SpecError
from attopt.validate import checked

__all__ = ["gravity_gradient", "gravity_gradient_numeric", "constant_disturbance",
           "rotor_spin_inertia_B", "residual_dipole", "solar_pressure", "aerodynamic_drag",
           "SOLAR_PRESSURE_N_M2"]

#: solar radiation pressure at 1 AU, ``Phi / c = 1361 W/m^2 / 299792458 m/s`` (N/m^2)
SOLAR_PRESSURE_N_M2 = 1361.0 / 299792458.0


def _sym():
    return ca.SX.sym("q_BN", 4), ca.SX.sym("omega_B", 3), ca.SX.sym("t")


def rotor_spin_inertia_B(wheel_specs) -> np.ndarray:
    """``sum_i I_s,i a_i a_i^T`` (kg m^2, B) of the wheel arrays' rotors about their spin axes.

    The plant's ``J`` excludes this term (``h_w`` is the rotors' absolute momentum,
    :mod:`attopt.actuators.wheels`); torques that depend on the whole mass distribution, such as
    the gravity gradient, need ``J + sum I_s a a^T``. Any object with ``axes_B`` (3 x n) and
    ``spin_inertia_kg_m2`` (n,) counts; others (CMG, thrusters...) are ignored.
    """
    out = np.zeros((3, 3))
    for spec in wheel_specs:
        A = getattr(spec, "axes_B", None)
        Is = getattr(spec, "spin_inertia_kg_m2", None)
        if A is None or Is is None:
            continue
        A = np.asarray(A, dtype=float)
        out += (A * np.asarray(Is, dtype=float)) @ A.T
    return out


def gravity_gradient(body: RigidBodySpec, orbit: KeplerOrbit, rotor_inertia_B=None
                     ) -> ExternalTorque:
    """Gravity-gradient torque ``T = 3 mu / r^3  r_hat_B x (J_tot r_hat_B)`` along ``orbit``.

    ``r_hat_B = A_BN(q) r_N / |r_N|`` with ``r_N(t)`` from the (circular or Keplerian) orbit.
    ``J_tot = J + rotor_inertia_B`` is the inertia of the *whole* spacecraft (kg m^2, B):
    the plant's ``J`` excludes the wheels' spin inertia, so pass
    :func:`rotor_spin_inertia_B` of the wheel arrays (default: none). The term is isotropic
    (invisible) for pyramid or orthogonal sets of equal rotors, not for a 3+1 skew set.
    """
    q, w, t = _sym()
    r_N, _ = orbit.state_function()(t)
    r = ca.norm_2(r_N)
    rh_B = quat_to_dcm_expr(q) @ (r_N / r)
    Jt = np.asarray(body.inertia_kg_m2, dtype=float)
    if rotor_inertia_B is not None:
        R = np.asarray(rotor_inertia_B, dtype=float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise DimensionError(f"rotor_inertia_B must be a finite 3x3 matrix, got shape "
                                 f"{R.shape}", field="rotor_inertia_B")
        Jt = Jt + R
    J = ca.DM(Jt)
    T = 3 * orbit.mu_m3_s2 / r**3 * ca.cross(rh_B, J @ rh_B)
    fn = ca.Function("gravity_gradient", [q, w, t], [T], ["q_BN", "omega_B", "t"], ["T_B"])
    return ExternalTorque("gravity_gradient", fn)


def gravity_gradient_numeric(J, q_BN, r_N, mu=None):
    """Numpy twin of :func:`gravity_gradient` for given positions ``r_N`` (m); returns N m in B.

    ``J`` is the total inertia (kg m^2, B), rotors included."""
    from attopt.dynamics.quaternion import quat_rotate_to_body
    from attopt.environment.orbit import MU_EARTH
    mu = MU_EARTH if mu is None else mu
    r_N = np.asarray(r_N, dtype=float)
    r = np.linalg.norm(r_N, axis=-1, keepdims=True)
    rh = quat_rotate_to_body(q_BN, r_N / r)
    return 3 * mu / r**3 * np.cross(rh, rh @ np.asarray(J).T)


def constant_disturbance(torque_Nm, frame: str = "B", name: str = "disturbance") -> ExternalTorque:
    """A constant disturbance torque (N m), fixed in the body (``frame='B'``) or inertially
    fixed (``frame='N'``, rotated into B with the attitude)."""
    T = np.asarray(torque_Nm, dtype=float)
    if T.shape != (3,):
        raise DimensionError(f"disturbance torque needs 3 components, got shape {T.shape}",
                             field="torque_Nm")
    if not np.all(np.isfinite(T)):
        raise SpecError("disturbance torque must be finite", field="torque_Nm")
    q, w, t = _sym()
    if frame == "B":
        expr = ca.DM(T) + 0 * q[0]
    elif frame == "N":
        expr = quat_to_dcm_expr(q) @ ca.DM(T)
    else:
        raise SpecError(f"frame must be 'B' or 'N', got {frame!r}", field="frame")
    fn = ca.Function(name, [q, w, t], [expr], ["q_BN", "omega_B", "t"], ["T_B"])
    return ExternalTorque(name, fn)


def _vec3(v, field):
    a = np.asarray(v, dtype=float)
    if a.shape != (3,):
        raise DimensionError(f"needs 3 components, got shape {a.shape}", field=field)
    if not np.all(np.isfinite(a)):
        raise SpecError("must be finite", field=field)
    return a


def _required(**values):
    """The numbers the ``checked`` decorator does not see when absent (None): refused."""
    for name, v in values.items():
        if v is None:
            raise SpecError("a number is required, got None", field=name)


def residual_dipole(dipole_B_Am2, orbit: KeplerOrbit, field=None) -> ExternalTorque:
    """Torque of a residual magnetic dipole ``m_res`` (A m^2, fixed in B) in the geomagnetic
    field: ``T = m_res x A_BN(q) B_N(r_N(t), t)`` (N m, B). ``field`` needs a symbolic
    ``field_function()`` (default: the tilted dipole of :mod:`attopt.environment.magnetic_field`).
    """
    from attopt.environment.magnetic_field import TiltedDipole
    m = _vec3(dipole_B_Am2, "dipole_B_Am2")
    field = TiltedDipole() if field is None else field
    q, w, t = _sym()
    r_N, _ = orbit.state_function()(t)
    B_B = quat_to_dcm_expr(q) @ field.field_function()(r_N, t)
    fn = ca.Function("residual_dipole", [q, w, t], [ca.cross(ca.DM(m), B_B)],
                     ["q_BN", "omega_B", "t"], ["T_B"])
    return ExternalTorque("residual_dipole", fn)


@checked(positive=("pressure_N_m2",), nonneg=("area_m2",), within={"reflectivity": (0.0, 1.0)},
         skip=("sun_function",))
def solar_pressure(sun_N, area_m2: float, cp_offset_B_m, reflectivity: float = 0.3,
                   pressure_N_m2: float = SOLAR_PRESSURE_N_M2, *,
                   sun_function: ca.Function | None = None) -> ExternalTorque:
    """Simple solar-radiation-pressure torque (flat "cannonball" model, no eclipse, Sun
    direction fixed in N over the run): force ``F_B = -P A (1 + rho) s_B`` away from the Sun
    (``s_B = A_BN sun_N``, unit), applied at the centre of pressure ``r_cp`` (m, B, from the
    centre of mass): ``T = r_cp x F_B`` (N m, B). ``reflectivity`` ``rho`` in [0, 1].
    ``sun_function``: a ``casadi.Function`` of the time ``t`` (s) returning the unit Sun
    direction in N (3,) and the illuminated fraction ``nu`` in [0, 1] (eclipse); when given,
    ``F_B = -nu P A (1 + rho) s_B(t)`` replaces the fixed ``sun_N``."""
    s_N = _vec3(sun_N, "sun_N")
    n = np.linalg.norm(s_N)
    if n == 0:
        raise SpecError("Sun direction must be non-zero", field="sun_N")
    r = _vec3(cp_offset_B_m, "cp_offset_B_m")
    _required(area_m2=area_m2, reflectivity=reflectivity, pressure_N_m2=pressure_N_m2)
    q, w, t = _sym()
    s_t, nu = (ca.DM(s_N / n), 1.0) if sun_function is None else sun_function(t)
    s_B = quat_to_dcm_expr(q) @ s_t
    F = -pressure_N_m2 * area_m2 * (1 + reflectivity) * nu * s_B
    fn = ca.Function("solar_pressure", [q, w, t], [ca.cross(ca.DM(r), F)],
                     ["q_BN", "omega_B", "t"], ["T_B"])
    return ExternalTorque("solar_pressure", fn)


@checked(positive=("scale_height_m",), nonneg=("area_m2", "drag_coefficient", "density_kg_m3",
                                              "rho0_kg_m3"), skip=("orbit",))
def aerodynamic_drag(orbit: KeplerOrbit, area_m2: float, cp_offset_B_m, drag_coefficient: float
                     = 2.2, density_kg_m3: float | None = None, scale_height_m: float = 60e3,
                     rho0_kg_m3: float = 2.8e-12, h0_m: float = 500e3) -> ExternalTorque:
    """Simple aerodynamic torque: ``F_B = -1/2 rho C_D A |v| v_B`` (flat plate, constant area,
    velocity relative to a non-rotating atmosphere, ``v_B = A_BN v_N``) at the centre of
    pressure ``r_cp`` (m, B): ``T = r_cp x F_B`` (N m, B). Density: the given constant, or an
    exponential atmosphere ``rho0 exp(-(h - h0) / H)`` (defaults ~ mean solar activity near
    500 km)."""
    from attopt.environment.orbit import R_EARTH
    r = _vec3(cp_offset_B_m, "cp_offset_B_m")
    _required(area_m2=area_m2, drag_coefficient=drag_coefficient, scale_height_m=scale_height_m,
              rho0_kg_m3=rho0_kg_m3, h0_m=h0_m)
    q, w, t = _sym()
    r_N, v_N = orbit.state_function()(t)
    if density_kg_m3 is None:
        rho = rho0_kg_m3 * ca.exp(-(ca.norm_2(r_N) - R_EARTH - h0_m) / scale_height_m)
    else:
        rho = density_kg_m3           # finite and >= 0: checked by the decorator
    v_B = quat_to_dcm_expr(q) @ v_N
    F = -0.5 * rho * drag_coefficient * area_m2 * ca.norm_2(v_B) * v_B
    fn = ca.Function("aerodynamic_drag", [q, w, t], [ca.cross(ca.DM(r), F)],
                     ["q_BN", "omega_B", "t"], ["T_B"])
    return ExternalTorque("aerodynamic_drag", fn)

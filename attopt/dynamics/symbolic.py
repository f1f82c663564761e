"""CasADi twins of :mod:`attopt.dynamics.quaternion` (conventions in :mod:`attopt.dynamics`).

The ``*_expr`` functions build expressions from CasADi symbols (SX or MX) or numbers, for use
inside optimal-control problems and code generation; the ``*_function`` builders return named
``casadi.Function`` objects (SX-based, so they can be code-generated). Quaternions are 4-vectors
``[q1, q2, q3, q4]`` with the scalar last.
"""
from __future__ import annotations

import casadi as ca

__all__ = [
    "skew_expr", "quat_mul_expr", "quat_conj_expr", "quat_to_dcm_expr", "quat_kinematics_expr",
    "quat_error_expr", "mrp_from_quat_expr", "mrp_kinematics_expr", "quat_rotate_to_body_expr",
    "quat_mul_function", "quat_to_dcm_function", "quat_kinematics_function",
    "quat_error_function", "mrp_from_quat_function", "mrp_kinematics_function",
]


def skew_expr(v):
    """``[v x]`` as a 3x3 CasADi matrix."""
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]),
                      ca.horzcat(-v[1], v[0], 0))


def quat_conj_expr(q):
    """Conjugate ``[-qv, q4]``."""
    return ca.vertcat(-q[0], -q[1], -q[2], q[3])


def quat_mul_expr(p, q):
    """Hamilton product ``p (x) q``, scalar last."""
    pv, p4 = p[0:3], p[3]
    qv, q4 = q[0:3], q[3]
    return ca.vertcat(p4 * qv + q4 * pv + ca.cross(pv, qv), p4 * q4 - ca.dot(pv, qv))


def quat_to_dcm_expr(q):
    """Attitude matrix ``A_BN`` (inertial to body components)."""
    qv, q4 = q[0:3], q[3]
    return (q4**2 - ca.dot(qv, qv)) * ca.DM.eye(3) + 2 * (qv @ qv.T) - 2 * q4 * skew_expr(qv)


def quat_rotate_to_body_expr(q, v_N):
    """``v_B = A_BN(q) v_N``."""
    return quat_to_dcm_expr(q) @ v_N


def quat_kinematics_expr(q, w_B):
    """``qdot = 0.5 q (x) [w_B, 0]`` for body rate ``w_B`` (rad/s, in B)."""
    qv, q4 = q[0:3], q[3]
    return 0.5 * ca.vertcat(q4 * w_B + ca.cross(qv, w_B), -ca.dot(qv, w_B))


def quat_error_expr(q_ref, q):
    """``q_ref^-1 (x) q``; vector part = attitude error in B."""
    return quat_mul_expr(quat_conj_expr(q_ref), q)


def mrp_from_quat_expr(q):
    """``sigma = qv / (1 + q4)`` (no shadow switching: valid while q4 > -1)."""
    return q[0:3] / (1 + q[3])


def mrp_error_expr(q_ref, q):
    """MRP ``sigma`` of ``q_ref^-1 (x) q`` the short way (the sign flip keeps ``|sigma| <= 1``):
    the attitude error of B relative to the reference (dimensionless, in B)."""
    qe = quat_error_expr(q_ref, q)
    qe = ca.if_else(qe[3] < 0, -qe, qe)
    return mrp_from_quat_expr(qe)


def mrp_kinematics_expr(sigma, w_B):
    """``sigma_dot = 1/4 [(1 - s^2) I + 2 [s x] + 2 s s^T] w_B``."""
    s2 = ca.dot(sigma, sigma)
    return 0.25 * ((1 - s2) * w_B + 2 * ca.cross(sigma, w_B) + 2 * sigma * ca.dot(sigma, w_B))


def _fn(name, ins, outs, in_names, out_names):
    return ca.Function(name, ins, outs, in_names, out_names)


def quat_mul_function() -> ca.Function:
    """``quat_mul(p, q) -> pq``."""
    p, q = ca.SX.sym("p", 4), ca.SX.sym("q", 4)
    return _fn("quat_mul", [p, q], [quat_mul_expr(p, q)], ["p", "q"], ["pq"])


def quat_to_dcm_function() -> ca.Function:
    """``quat_to_dcm(q_BN) -> A_BN``."""
    q = ca.SX.sym("q_BN", 4)
    return _fn("quat_to_dcm", [q], [quat_to_dcm_expr(q)], ["q_BN"], ["A_BN"])


def quat_kinematics_function() -> ca.Function:
    """``quat_kinematics(q_BN, omega_B [rad/s]) -> qdot [1/s]``."""
    q, w = ca.SX.sym("q_BN", 4), ca.SX.sym("omega_B", 3)
    return _fn("quat_kinematics", [q, w], [quat_kinematics_expr(q, w)], ["q_BN", "omega_B"],
               ["qdot"])


def quat_error_function() -> ca.Function:
    """``quat_error(q_ref, q_BN) -> q_err = q_ref^-1 q``."""
    r, q = ca.SX.sym("q_ref", 4), ca.SX.sym("q_BN", 4)
    return _fn("quat_error", [r, q], [quat_error_expr(r, q)], ["q_ref", "q_BN"], ["q_err"])


def mrp_from_quat_function() -> ca.Function:
    """``mrp_from_quat(q_BN) -> sigma_BN``."""
    q = ca.SX.sym("q_BN", 4)
    return _fn("mrp_from_quat", [q], [mrp_from_quat_expr(q)], ["q_BN"], ["sigma_BN"])


def mrp_kinematics_function() -> ca.Function:
    """``mrp_kinematics(sigma_BN, omega_B [rad/s]) -> sigma_dot [1/s]``."""
    s, w = ca.SX.sym("sigma_BN", 3), ca.SX.sym("omega_B", 3)
    return _fn("mrp_kinematics", [s, w], [mrp_kinematics_expr(s, w)], ["sigma_BN", "omega_B"],
               ["sigma_dot"])

"""Controllers of the closed loop behind one small interface, and their guidance references.

Interface (:class:`Controller`)::

    controller.rate_hz            # its own rate (Hz); must divide the loop rate
    controller.needs              # Need flags: what the estimate must carry
    controller.step(t_s, est) -> Command
    controller.reset()

An :class:`Estimate` carries the navigation output (attitude ``q_BN``, rate ``omega_B`` in B,
the actuator states from telemetry by block name, the measured field ``B_B`` in tesla, the full
plant state ``x`` in ``plant.x_layout`` order). A :class:`Command` is a body torque to allocate
(``torque_B``, N m in B) and/or actuator inputs by input-block name (``inputs['tau_w']`` N m,
``inputs['m']`` A m^2 coil dipoles, ...), which the loop adds up over controllers.

Guidance (:class:`Guidance`) gives the reference frame R at time t: ``q_RN``, ``omega_RN_N``
(rad/s) and ``domega_RN_N`` (rad/s^2, inertial derivative), all inertial components.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from attopt.errors import SpecError

__all__ = ["Need", "Estimate", "Command", "Controller", "Guidance", "HoldGuidance",
           "NadirGuidance", "SolutionGuidance", "MRPFeedback", "BDot", "MomentumDumping",
           "attitude_error"]


class Need(enum.Flag):
    """What a controller needs from navigation."""

    NONE = 0
    ATTITUDE = enum.auto()
    RATE = enum.auto()
    FIELD = enum.auto()             # magnetometer measurement B_B (T)
    ACTUATOR_STATES = enum.auto()   # wheel momenta, gimbal angles (telemetry)
    FULL_STATE = enum.auto()        # x in plant order (NMPC)


@dataclass(frozen=True)
class Estimate:
    """Navigation output at ``t_s`` (s). Units SI, vectors in B unless the name says N."""

    t_s: float
    q_BN: np.ndarray
    omega_B: np.ndarray
    actuator_states: dict = field(default_factory=dict)
    field_B_T: np.ndarray | None = None
    x: np.ndarray | None = None


@dataclass(frozen=True)
class Command:
    """Controller output: ``torque_B`` (N m, B) for the allocator and/or direct ``inputs``
    (input-block name -> values in that block's unit). ``detail`` is free text for the log;
    ``fallback`` names a fallback the controller used (counted by the loop)."""

    torque_B: np.ndarray | None = None
    inputs: dict = field(default_factory=dict)
    detail: str = ""
    fallback: str | None = None


class Controller:
    """Base class: a controller at ``rate_hz`` needing ``needs``; see the module docstring."""

    name = "controller"
    needs = Need.NONE

    def __init__(self, rate_hz: float):
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise SpecError(f"must be a positive rate (Hz), got {rate_hz!r}", field="rate_hz")
        self.rate_hz = float(rate_hz)

    def step(self, t_s: float, est: Estimate) -> Command:  # pragma: no cover - interface
        raise NotImplementedError

    def reset(self) -> None:
        """Forget internal state (integrators, previous samples)."""


# --------------------------------------------------------------------------- guidance
class Guidance:
    """Reference frame R: ``at(t) -> (q_RN, omega_RN_N [rad/s], domega_RN_N [rad/s^2])``."""

    def at(self, t_s: float):  # pragma: no cover - interface
        raise NotImplementedError


class HoldGuidance(Guidance):
    """Inertial hold of ``q_RN`` (a slew to a target with a PD law is a hold of the target)."""

    def __init__(self, q_RN):
        q = np.asarray(q_RN, dtype=float)
        self.q_RN = q / np.linalg.norm(q)

    def at(self, t_s):
        return self.q_RN, np.zeros(3), np.zeros(3)


class NadirGuidance(Guidance):
    """Nadir pointing along a circular/Keplerian orbit: R = LVLH (z to nadir, y to minus the
    orbit normal, x completing; the conventions' O frame), ``omega_RN = (r x v)/|r|^2``."""

    def __init__(self, orbit):
        self.orbit = orbit

    def at(self, t_s):
        from attopt.dynamics.quaternion import dcm_to_quat
        r, v = self.orbit.state(float(t_s))
        z = -r / np.linalg.norm(r)
        hv = np.cross(r, v)
        y = -hv / np.linalg.norm(hv)
        x = np.cross(y, z)
        q = dcm_to_quat(np.vstack([x, y, z]))
        w = hv / np.dot(r, r)
        # d/dt (r x v / r^2) = -2 (r . v) / r^2 * w  (r x a = 0 for a central force)
        dw = -2 * np.dot(r, v) / np.dot(r, r) * w
        return q, w, dw


class SolutionGuidance(Guidance):
    """Reference along a slew :class:`~attopt.mpc.slew.solution.Solution` (from ``t0_s``):
    ``q`` slerped between its nodes, ``omega`` linear between nodes (rotated into N),
    ``domega`` the difference quotient; holds the final state after ``t_f``. Also gives the
    solution's feed-forward inputs (:meth:`inputs`, held on each interval)."""

    def __init__(self, solution, t0_s: float = 0.0):
        from attopt.dynamics.quaternion import quat_rotate_to_inertial
        self.t = np.asarray(solution.t, dtype=float) + t0_s
        q = np.array(solution.x["q_BN"], dtype=float)
        for k in range(1, len(q)):          # continuous sign
            if np.dot(q[k], q[k - 1]) < 0:
                q[k] = -q[k]
        self.q = q
        self.w_N = quat_rotate_to_inertial(q, np.asarray(solution.x["omega_B"], dtype=float))
        self.u = {k: np.asarray(v, dtype=float) for k, v in solution.u.items()}

    def _k(self, t):
        return int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2))

    def at(self, t_s):
        from scipy.spatial.transform import Rotation, Slerp
        t = float(np.clip(t_s, self.t[0], self.t[-1]))
        k = self._k(t)
        s = Slerp(self.t[k:k + 2], Rotation.from_quat(self.q[k:k + 2]))
        q = s([t]).as_quat()[0]
        if np.dot(q, self.q[k]) < 0:
            q = -q
        dt = self.t[k + 1] - self.t[k]
        a = (t - self.t[k]) / dt
        w = (1 - a) * self.w_N[k] + a * self.w_N[k + 1]
        dw = (self.w_N[k + 1] - self.w_N[k]) / dt if t_s < self.t[-1] else np.zeros(3)
        return q, w, dw

    def inputs(self, t_s) -> dict:
        """Feed-forward inputs of the solution at ``t_s`` (zero outside its time span)."""
        if t_s < self.t[0] or t_s >= self.t[-1]:
            return {k: np.zeros(v.shape[1]) for k, v in self.u.items()}
        k = self._k(t_s)
        return {kk: v[k].copy() for kk, v in self.u.items()}


_GUID_FN = None


def _guidance_function():
    """Compiled twin of :func:`attitude_error` (symbolic quaternion helpers of
    :mod:`attopt.dynamics.symbolic`); one call instead of a dozen small numpy operations."""
    global _GUID_FN
    if _GUID_FN is None:
        import casadi as ca

        from attopt.dynamics.symbolic import mrp_error_expr, quat_rotate_to_body_expr
        q, w, qr = ca.SX.sym("q_BN", 4), ca.SX.sym("omega_B", 3), ca.SX.sym("q_RN", 4)
        wr, dwr = ca.SX.sym("omega_RN_N", 3), ca.SX.sym("domega_RN_N", 3)
        sigma = mrp_error_expr(qr, q)                     # short way: |sigma| <= 1
        w_rn = quat_rotate_to_body_expr(q, wr)
        _GUID_FN = ca.Function("attitude_guidance", [q, w, qr, wr, dwr],
                               [sigma, w - w_rn, w_rn, quat_rotate_to_body_expr(q, dwr)],
                               ["q_BN", "omega_B", "q_RN", "omega_RN_N", "domega_RN_N"],
                               ["sigma_BR", "omega_BR_B", "omega_RN_B", "domega_RN_B"])
    return _GUID_FN


def attitude_error(q_BN, omega_B, guidance: Guidance, t_s: float):
    """Basilisk's attitude-guidance message from an estimate and a reference:
    ``sigma_BR`` (MRP of ``q_RN^-1 (x) q_BN``, short way, |sigma| <= 1), ``omega_BR_B``,
    ``omega_RN_B``, ``domega_RN_B`` (rad/s, rad/s^2, B components)."""
    q_RN, w_RN_N, dw_RN_N = guidance.at(t_s)
    out = _guidance_function()(q_BN, omega_B, q_RN, w_RN_N, dw_RN_N)
    return tuple(np.asarray(o).ravel() for o in out)


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


# --------------------------------------------------------------------------- laws
class MRPFeedback(Controller):
    """Basilisk's ``mrpFeedback`` (Schaub & Junkins, Analytical Mechanics of Space Systems,
    sec. 8.4; the control law of Basilisk's ``fswAlgorithms/attControl/mrpFeedback``), term by
    term, in attopt's conventions::

        int_sigma += K dt sigma_BR            (each component clipped to integral_limit)
        z = int_sigma + I omega_BR            (only when Ki > 0, else z = 0)
        Lr = K sigma_BR + P omega_BR + P Ki z
             - (omega_RN + Ki z) x (I omega + A h_w)      (control_law_type 0; 1: omega x ...)
             + I (omega x omega_RN - domega_RN) + L_known
        torque_B = -Lr                        (the control torque on the body)

    ``I`` is the inertia the controller uses (kg m^2, B; Basilisk's ``ISCPntB_B``), ``A h_w``
    the wheels' momentum ``sum Js (g . omega + Omega) g`` (N m s) from telemetry, ``dt`` the
    time since the previous call (0 at the first call, and also at the second when the first
    was at t = 0, as in Basilisk). Gains: ``K`` (N m), ``P`` (N m s), ``Ki``
    (1/s; 0 switches the integral off), ``integral_limit`` (N m s, per component of
    ``int_sigma``; Basilisk's ``integralLimit``).
    """

    name = "mrp_feedback"
    needs = Need.ATTITUDE | Need.RATE | Need.ACTUATOR_STATES

    def __init__(self, K: float, P: float, *, inertia_B, guidance: Guidance, rate_hz: float,
                 Ki: float = 0.0, integral_limit: float = np.inf, wheel_axes_B=None,
                 known_torque_B=(0.0, 0.0, 0.0), control_law_type: int = 0):
        super().__init__(rate_hz)
        for name, v in (("K", K), ("P", P), ("Ki", Ki)):
            if not (np.isfinite(v) and v >= 0):
                raise SpecError(f"must be a finite gain >= 0, got {v!r}", field=name)
        self.K, self.P, self.Ki = float(K), float(P), float(Ki)
        self.integral_limit = float(integral_limit)
        self.I = np.asarray(inertia_B, dtype=float)
        self.A = None if wheel_axes_B is None else np.asarray(wheel_axes_B, dtype=float)
        self.L = np.asarray(known_torque_B, dtype=float)
        self.guidance = guidance
        self.control_law_type = int(control_law_type)
        self.reset()

    def reset(self):
        self.int_sigma = np.zeros(3)
        self._t_prev = None

    def torque(self, t_s, q_BN, omega_B, h_w=None):
        """The control torque on the body (N m, B); advances the integral state."""
        # Basilisk: dt = 0 while its priorTime is 0, i.e. at the first call and, when that
        # was at t = 0, at the second as well
        dt = 0.0 if not self._t_prev else t_s - self._t_prev
        self._t_prev = t_s
        sigma, w_BR, w_RN, dw_RN = attitude_error(q_BN, omega_B, self.guidance, t_s)
        w = np.asarray(omega_B, dtype=float)
        z = np.zeros(3)
        if self.Ki > 0:
            self.int_sigma = self.int_sigma + self.K * dt * sigma
            big = np.abs(self.int_sigma) > self.integral_limit
            self.int_sigma[big] *= self.integral_limit / np.abs(self.int_sigma[big])
            z = self.int_sigma + self.I @ w_BR
        Lr = self.K * sigma + self.P * w_BR + self.P * self.Ki * z
        H = self.I @ w
        if self.A is not None and h_w is not None:
            H = H + self.A @ np.asarray(h_w, dtype=float)
        v8 = w_RN + self.Ki * z if self.control_law_type == 0 else w
        Lr = Lr - _cross(v8, H) + self.I @ (_cross(w, w_RN) - dw_RN) + self.L
        return -Lr

    def step(self, t_s, est):
        h = est.actuator_states.get("h_w")
        return Command(torque_B=self.torque(t_s, est.q_BN, est.omega_B, h))


class SlewTracking(Controller):
    """A slew :class:`Solution` executed by tracking: the solution's own inputs as
    feed-forward (held on its intervals, by input-block name) plus a PD law on the tracking
    errors about its reference (:class:`SolutionGuidance`)::

        torque_B = -(K sigma_BR + P omega_BR)       (through the allocator)
        inputs   = u_solution(t)                     (added by the loop)

    (not :class:`MRPFeedback`, whose model-based feed-forward ``I domega_RN + omega_RN x H``
    would count the manoeuvre's torque twice). Gains ``K`` (N m), ``P`` (N m s)."""

    name = "slew_tracking"
    needs = Need.ATTITUDE | Need.RATE

    def __init__(self, solution, K, P, *, rate_hz: float, t0_s: float = 0.0,
                 feedforward: bool = True, **_ignored):
        super().__init__(rate_hz)
        for name, v in (("K", K), ("P", P)):
            if not (np.isfinite(v) and v >= 0):
                raise SpecError(f"must be a finite gain >= 0, got {v!r}", field=name)
        self.K, self.P = float(K), float(P)
        self.reference = SolutionGuidance(solution, t0_s)
        self.feedforward = feedforward

    def step(self, t_s, est):
        sigma, w_BR, _, _ = attitude_error(est.q_BN, est.omega_B, self.reference, t_s)
        ff = self.reference.inputs(t_s) if self.feedforward else {}
        return Command(torque_B=-(self.K * sigma + self.P * w_BR), inputs=ff)


class BDot(Controller):
    """B-dot detumbling ``m = -k dB_B/dt`` from successive magnetometer samples (finite
    difference over the controller period; the first call only stores the sample), through
    :func:`attopt.actuators.magnetorquers.bdot_law` into the coil limits (``bang_bang``:
    :func:`~attopt.actuators.magnetorquers.bdot_bang_bang`). ``gain`` in A m^2 s / T."""

    name = "bdot"
    needs = Need.FIELD

    def __init__(self, gain: float, magnetorquers, *, rate_hz: float, bang_bang: bool = False):
        super().__init__(rate_hz)
        if not (np.isfinite(gain) and gain >= 0):
            raise SpecError(f"must be >= 0 (A m^2 s / T), got {gain!r}", field="gain")
        self.gain, self.spec, self.bang_bang = float(gain), magnetorquers, bang_bang
        self.reset()

    def reset(self):
        self._prev = None

    def step(self, t_s, est):
        from attopt.actuators.magnetorquers import bdot_bang_bang, bdot_law
        B = est.field_B_T
        if B is None or not np.all(np.isfinite(B)):
            return Command(inputs={"m": np.zeros(self.spec.n)}, detail="no field sample")
        prev, self._prev = self._prev, (t_s, np.array(B, dtype=float))
        if prev is None or t_s <= prev[0]:
            return Command(inputs={"m": np.zeros(self.spec.n)})
        Bdot = (B - prev[1]) / (t_s - prev[0])
        m_B = bdot_bang_bang(Bdot, self.spec) if self.bang_bang else bdot_law(Bdot, self.gain,
                                                                              self.spec)
        return Command(inputs={"m": self.spec.saturate(self.spec.coil_dipoles(m_B))})


class MomentumDumping(Controller):
    """Magnetic momentum dumping beside the attitude controller (cross-product law):
    :func:`attopt.actuators.magnetorquers.dumping_proportional_law` -- dipole
    ``m = B x (-k A h_w) / |B|^2`` within the limits and the wheel torques ``A^+ (m x B)`` that
    cancel its body torque, so the net body torque is zero and ``|A h_w|`` decays.
    ``gain_per_s`` (1/s); ``bias_Nms`` the wheel momenta to dump towards."""

    name = "momentum_dumping"
    needs = Need.FIELD | Need.ACTUATOR_STATES

    def __init__(self, gain_per_s: float, magnetorquers, wheels, *, rate_hz: float):
        super().__init__(rate_hz)
        if not (np.isfinite(gain_per_s) and gain_per_s >= 0):
            raise SpecError(f"must be >= 0 (1/s), got {gain_per_s!r}", field="gain_per_s")
        self.gain, self.mtq, self.wheels = float(gain_per_s), magnetorquers, wheels

    def step(self, t_s, est):
        from attopt.actuators.magnetorquers import dumping_proportional_law
        B = est.field_B_T
        h = est.actuator_states.get("h_w")
        if B is None or h is None or not np.all(np.isfinite(B)) or not np.any(B):
            return Command(detail="no field sample")
        dh = np.asarray(h, dtype=float) - self.wheels.bias_momentum_Nms
        m_B, tau_w, _ = dumping_proportional_law(dh, self.wheels.axes_B, B, self.gain, self.mtq)
        return Command(inputs={"m": self.mtq.saturate(self.mtq.coil_dipoles(m_B)),
                               "tau_w": tau_w})

"""Attitude thrusters: configuration matrices, the notes' generalized inverse, on/off modulation,
propellant use and thrusting on a spinning spacecraft.

Conventions (:mod:`attopt.dynamics`): thruster ``i`` sits at ``r_i`` (m, in B) and pushes the
spacecraft along the unit vector ``f_i`` (in B) with thrust ``F_i`` (N, ``0 <= F_i <= F_max``).
About the centre of mass ``c`` the set gives the body torque ``T_B = R F`` and force
``F_B = D F`` with the torque matrix ``R = [(r_i - c) x f_i]`` (3 x n, the notes' ``[R^]``) and
the direction matrix ``D = [f_i]``. Propellant mass flow ``sum F_i / (Isp_i g0)`` (kg/s).

Generalized inverse (course notes, "Attitude thruster configurations"): with the pseudo-inverse
``R^*`` and a null-space vector ``w > 0`` (``R w = 0``),
``F = R^* T + gamma w``, ``gamma = max_i (-(R^* T)_i / w_i)`` is the smallest shift that makes
every thrust non-negative (one thruster ends at zero). The notes print the ratio without the
minus sign; with it, ``F >= 0`` as the notes require.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), sections
"Thrusters for attitude control", "Use of thruster on spinning satellites" and "Attitude
Thruster configurations" (pp. 39-41); see docs/references.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt._deprecation import renamed_fields
from attopt.actuators._validate import (finite_array, make_part, per_actuator, readonly, scalar,
                                        spec_equal, unit_columns)
from attopt.dynamics.plant import ActuatorPart, Block
from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.validate import checked

__all__ = ["G0", "ThrusterArraySpec", "ThrusterSetSpec", "thruster_part", "generalized_inverse",
           "positive_null_vector", "pwm_on_times", "PWPFModulator", "firing_arc_efficiency",
           "spin_pulse_impulse"]

G0 = 9.80665  # m/s^2, standard gravity (defines Isp in seconds)


@checked(positive=('tol',))
def positive_null_vector(R, tol: float = 1e-9) -> np.ndarray | None:
    """A vector ``w > 0`` with ``R w = 0`` (max-normalised), or ``None`` if none exists.

    Found by the LP ``min sum w : R w = 0, w >= 1`` (scipy HiGHS). Its existence means the
    columns of ``R`` positively span their range: with non-negative thrusts every torque in that
    range can be produced.
    """
    from scipy.optimize import linprog

    R = np.asarray(R, dtype=float)
    n = R.shape[1]
    res = linprog(np.ones(n), A_eq=R, b_eq=np.zeros(R.shape[0]), bounds=[(1.0, None)] * n,
                  method="highs")
    if res.status != 0:
        return None
    w = res.x / np.max(res.x)
    if np.max(np.abs(R @ w)) > tol * max(1.0, np.max(np.abs(R))):
        return None
    return readonly(w)


@checked(positive=('w',))
def generalized_inverse(R, T, w=None) -> np.ndarray:
    """The notes' generalized inverse ``F = R^* T + gamma w`` with ``F >= 0`` (module docstring).

    Parameters
    ----------
    R : 3 x n torque matrix (m)
    T : commanded torque (3,), N m
    w : positive null-space vector of ``R`` (default: :func:`positive_null_vector`)

    Returns
    -------
    numpy.ndarray
        thrusts (n,), N, non-negative, reproducing ``T`` exactly (no upper limit applied).
    """
    R = np.asarray(R, dtype=float)
    T = np.asarray(T, dtype=float)
    if R.ndim != 2 or T.shape != (R.shape[0],):
        raise DimensionError(f"T must have {R.shape[0]} components for a torque matrix of "
                             f"shape {R.shape}, got {T.shape}", field="T")
    if not np.all(np.isfinite(T)):
        raise NonFiniteError(f"commanded torque is not finite: {T.tolist()}")
    if w is None:
        w = positive_null_vector(R)
        if w is None:
            raise SpecError("the torque matrix has no positive null-space vector: non-negative "
                            "thrusts cannot produce every torque", field="R")
    w = np.asarray(w, dtype=float)
    if w.shape != (R.shape[1],):
        raise DimensionError(f"w must have one entry per thruster ({R.shape[1]},), got "
                             f"{w.shape}", field="w")
    if np.any(w <= 0):
        raise SpecError("null-space vector must be strictly positive", field="w")
    if np.max(np.abs(R @ w)) > 1e-9 * np.max(np.abs(R)) * np.max(w):
        raise SpecError("w is not in the null space of R (R w != 0): the thrusts would not "
                        "reproduce the torque", field="w")
    F0 = np.linalg.pinv(R) @ T
    gamma = float(np.max(-F0 / w))
    F = F0 + gamma * w
    return np.maximum(F, 0.0)  # clears -1e-17 round-off at the zeroed thruster


@dataclass(frozen=True, slots=True, eq=False)
class ThrusterArraySpec:
    """A set of on/off or throttled attitude thrusters.

    Attributes
    ----------
    positions_m : 3 x n thruster positions in B (m) (formerly ``positions_B``)
    directions_B : 3 x n directions of the force on the spacecraft (normalised; zero refused)
    max_thrust_N : thrust when on / upper limit (N), > 0
    isp_s : specific impulse (s), > 0
    min_impulse_bit_Ns : smallest impulse a pulse can deliver (N s), >= 0
    com_m : centre of mass in B (m); torques are about it (formerly ``com_B``)
    require_three_axis : refuse sets that cannot produce every body torque with ``F >= 0``
        (rank-3 torque matrix with a strictly positive null-space vector)
    """

    positions_m: np.ndarray
    directions_B: np.ndarray
    max_thrust_N: np.ndarray
    isp_s: np.ndarray | float = 220.0
    min_impulse_bit_Ns: np.ndarray | float = 0.0
    com_m: np.ndarray = (0.0, 0.0, 0.0)
    require_three_axis: bool = True

    def __post_init__(self):
        s = object.__setattr__
        D = unit_columns(self.directions_B, "directions_B")
        n = D.shape[1]
        P = finite_array(self.positions_m, "positions_m")
        if P.ndim == 1 and P.shape == (3,):
            P = P[:, None]
        if P.shape != (3, n):
            raise DimensionError(f"positions_m must be 3 x {n} like directions_B, got shape "
                                 f"{P.shape}", field="positions_m")
        c = finite_array(self.com_m, "com_m")
        if c.shape != (3,):
            raise DimensionError(f"com_m must have 3 components, got {c.shape}", field="com_m")
        s(self, "directions_B", D)
        s(self, "positions_m", readonly(P))
        s(self, "com_m", readonly(c))
        s(self, "max_thrust_N", per_actuator(self.max_thrust_N, n, "max_thrust_N", unit="(N)"))
        s(self, "isp_s", per_actuator(self.isp_s, n, "isp_s", unit="(s)"))
        s(self, "min_impulse_bit_Ns", per_actuator(self.min_impulse_bit_Ns, n,
                                                   "min_impulse_bit_Ns", allow_zero=True,
                                                   unit="(N s)"))
        if self.require_three_axis:
            R = self.torque_matrix
            r = int(np.linalg.matrix_rank(R, tol=1e-9 * max(np.abs(R).max(), 1e-300)))
            if r < 3:
                raise SpecError(f"{n} thruster(s) give a torque matrix of rank {r}: three-axis "
                                "control needs rank 3 (pass require_three_axis=False to accept)",
                                field="positions_m/directions_B")
            if positive_null_vector(R) is None:
                raise SpecError(f"the {n} thrusters cannot produce every torque with "
                                "non-negative thrust (no positive null-space vector of the "
                                "torque matrix; add opposing thrusters)",
                                field="positions_m/directions_B")

    @classmethod
    def couples12(cls, arm_m: float, max_thrust_N, **kw) -> "ThrusterArraySpec":
        """Twelve thrusters forming six pure couples, two per body axis and sense.

        For axis ``a`` with ``(a, b, c)`` cyclic, the pair at ``+-arm_m`` along ``b`` pushes
        along ``+-c`` (torque ``+-2 arm F`` about ``a``, no net force). Order: x+, x-, y+, y-,
        z+, z- couples, two thrusters each.
        """
        L = scalar(arm_m, "arm_m")
        pos, dirs = [], []
        for ax in range(3):
            b, c = (ax + 1) % 3, (ax + 2) % 3
            for sgn in (1, -1):
                for side in (1, -1):
                    p, d = np.zeros(3), np.zeros(3)
                    p[b], d[c] = side * L, sgn * side
                    pos.append(p)
                    dirs.append(d)
        return cls(np.array(pos).T, np.array(dirs).T, max_thrust_N, **kw)

    @property
    def n(self) -> int:
        """Number of thrusters."""
        return self.directions_B.shape[1]

    @property
    def torque_matrix(self) -> np.ndarray:
        """``R = [(r_i - c) x f_i]`` (3 x n, m): body torque per newton of thrust."""
        arm = self.positions_m - self.com_m[:, None]
        return readonly(np.cross(arm.T, self.directions_B.T).T)

    @property
    def force_matrix(self) -> np.ndarray:
        """``D = [f_i]`` (3 x n): body force per newton of thrust."""
        return self.directions_B

    def positive_null_vector(self) -> np.ndarray | None:
        """Positive null-space vector of the torque matrix (pure couples), or ``None``."""
        return positive_null_vector(self.torque_matrix)

    @checked
    def generalized_inverse(self, torque_B) -> np.ndarray:
        """The notes' allocation ``F = R^* T + gamma w >= 0`` (N); upper limits not applied."""
        return generalized_inverse(self.torque_matrix, torque_B, self.positive_null_vector())

    @checked(nonneg=('thrust_N',))
    def propellant_rate(self, thrust_N) -> np.ndarray:
        """Propellant mass flow ``sum F_i / (Isp_i g0)`` (kg/s); thrusts shape (..., n)."""
        return np.asarray(thrust_N, dtype=float) @ (1.0 / (self.isp_s * G0))

    @property
    def min_on_time_s(self) -> np.ndarray:
        """Minimum pulse width ``MIB / F_max`` (s)."""
        return readonly(self.min_impulse_bit_Ns / self.max_thrust_N)

    def dynamics(self, q_BN, omega_B, x_a, thrust_N, t=0.0):
        """Numeric twin of the part: ``(torque_B [N m], h_B = 0, x_a_dot = [])``."""
        F = np.asarray(thrust_N, dtype=float)
        if F.shape != (self.n,):
            raise DimensionError(f"expected {self.n} thrusts, got shape {F.shape}")
        return self.torque_matrix @ F, np.zeros(3), np.zeros(0)

    def __eq__(self, other):
        return spec_equal(self, other)

    __hash__ = None


def thruster_part(spec: ThrusterArraySpec, name: str = "thrusters") -> ActuatorPart:
    """The :class:`ActuatorPart` of a thruster set (throttled model for the optimiser).

    Input block ``F`` (n, N, ``0 <= F <= max_thrust_N``), no states; ``torque_B = R F``;
    effort = propellant mass flow ``sum F / (Isp g0)`` (kg/s), so the integrated effort is the
    propellant used. On/off thrusters follow the optimised profile through
    :func:`pwm_on_times` or :class:`PWPFModulator`.
    """
    n = spec.n
    q, w = ca.SX.sym("q_BN", 4), ca.SX.sym("omega_B", 3)
    xa, F, t = ca.SX.sym("x_a", 0), ca.SX.sym("F", n), ca.SX.sym("t")
    R = ca.DM(spec.torque_matrix)
    dyn = ca.Function(f"{name}_dynamics", [q, w, xa, F, t], [R @ F, ca.SX.zeros(3),
                                                             ca.SX.zeros(0)],
                      ["q_BN", "omega_B", "x_a", "u_a", "t"], ["torque_B", "h_B", "x_a_dot"])
    eff = ca.Function(f"{name}_effort", [xa, F], [ca.dot(ca.DM(1.0 / (spec.isp_s * G0)), F)])
    return make_part(name, (), (Block("F", n, 0.0, spec.max_thrust_N, "N"),), dyn, (), eff)


# ---------------------------------------------------------------------- on/off modulation
@checked(positive=('max_thrust_N', 'period_s'), nonneg=('min_on_time_s',))
def pwm_on_times(thrust_N, max_thrust_N, period_s: float, min_on_time_s=0.0) -> np.ndarray:
    """Pulse-width modulation: on-time per period (s) delivering the mean thrust ``F``.

    ``t_on = F / F_max * period``, clipped to ``[0, period]``; pulses shorter than the minimum
    on-time ``t_min`` (``MIB / F_max``) are rounded to the nearest of 0 and ``t_min`` (the
    impulse-bit quantisation). A minimum on-time longer than the period cannot be delivered
    within it and is a :class:`SpecError`.
    """
    F = np.asarray(thrust_N, dtype=float)
    if not np.all(np.isfinite(F)):
        raise NonFiniteError("thrust command is not finite")
    period = scalar(period_s, "period_s", unit="(s)")
    fmax = finite_array(max_thrust_N, "max_thrust_N")
    if np.any(fmax <= 0):
        raise SpecError(f"must be positive (N), got {fmax.tolist()}", field="max_thrust_N")
    tmin = finite_array(min_on_time_s, "min_on_time_s")
    if np.any(tmin < 0):
        raise SpecError(f"must be >= 0 (s), got {tmin.tolist()}", field="min_on_time_s")
    if np.any(tmin > period):
        raise SpecError(f"a minimum on-time {np.max(tmin):g} s longer than the {period:g} s "
                        "period cannot be delivered", field="min_on_time_s")
    tmin = np.broadcast_to(tmin, F.shape)
    ton = np.clip(F / fmax, 0.0, 1.0) * period
    short = ton < tmin
    return np.where(short, np.where(ton >= 0.5 * tmin, tmin, 0.0), ton)


@dataclass(frozen=True, slots=True)
class PWPFModulator:
    """Pulse-width pulse-frequency modulator: first-order filter + Schmitt trigger.

    The filter ``Tm df/dt = Km (r/F_max - y) - f`` is driven by the error between the
    normalised command and the thruster output ``y in {0, 1}``; the trigger switches on when
    ``f > u_on`` and off when ``f < u_off``. Static characteristic for a constant normalised
    command ``r`` above the dead zone ``r < u_on / Km`` (continuous time, exact): the filter
    runs between the trigger levels toward ``Km (r - 1)`` while on and toward ``Km r`` while
    off, so ``T_on = Tm ln((u_on - Km (r-1)) / (u_off - Km (r-1)))``,
    ``T_off = Tm ln((Km r - u_off) / (Km r - u_on))``, and the duty cycle
    ``T_on / (T_on + T_off)`` is close to ``r - (u_on + u_off) / (2 Km)`` (filter state
    mid-hysteresis); the minimum pulse, at the dead-zone edge, is
    ``-Tm ln(1 - (u_on - u_off)/Km)``.

    Attributes
    ----------
    Km : filter gain (-), Tm : filter time constant (s), u_on > u_off >= 0 : trigger levels (-)
    """

    Km: float = 4.5
    Tm: float = 0.15
    u_on: float = 0.45
    u_off: float = 0.15

    def __post_init__(self):
        for f in ("Km", "Tm", "u_on"):
            scalar(getattr(self, f), f)
        scalar(self.u_off, "u_off", allow_zero=True)
        if self.u_off >= self.u_on:
            raise SpecError(f"u_off ({self.u_off}) must be below u_on ({self.u_on})",
                            field="u_off")

    @checked(nonneg=('command',), positive=('dt_s',))
    def simulate(self, command, dt_s: float) -> np.ndarray:
        """On/off sequence (0/1) for a sampled normalised command ``r / F_max`` (>= 0).

        Exact discretisation of the filter over each step of ``dt_s`` (s) with the output held.
        """
        r = np.asarray(command, dtype=float)
        if not np.all(np.isfinite(r)):
            raise NonFiniteError("command is not finite")
        dt = scalar(dt_s, "dt_s")
        a = np.exp(-dt / self.Tm)
        f, y = 0.0, 0.0
        out = np.zeros(r.shape)
        for i, ri in enumerate(r.ravel()):
            f = a * f + (1 - a) * self.Km * (ri - y)
            if y == 0.0 and f > self.u_on:
                y = 1.0
            elif y == 1.0 and f < self.u_off:
                y = 0.0
            out.flat[i] = y
        return out


# ---------------------------------------------------------------------- spinning spacecraft
@checked(within={'half_arc_rad': (0.0, np.pi)})
def firing_arc_efficiency(half_arc_rad):
    """Efficiency ``I_c / (R I_F) = sin(phi) / phi`` of firing over a spin arc ``2 phi``.

    Course notes, "Use of thruster on spinning satellites": the torque impulse along the mean
    direction divided by the arm times the force impulse; 1 for short pulses, 2/pi for a half
    spin (phi = pi/2), 0 for a full spin (phi = pi).
    """
    phi = np.asarray(half_arc_rad, dtype=float)
    return np.where(phi == 0.0, 1.0, np.sin(phi) / np.where(phi == 0.0, 1.0, phi))


def spin_pulse_impulse(force_N: float, arm_m: float, half_arc_rad: float, spin_rate_rad_s: float,
                       centre_angle_rad: float = 0.0, ignition_delay_s: float = 0.0):
    """Torque impulse (N m s) in the spin plane of one pulse on a spinning spacecraft.

    The thruster, at arm ``R`` from the spin axis, is commanded on for the spin-phase arc
    ``centre +- phi``; its torque direction turns with the spin. The impulse has magnitude
    ``2 F R sin(phi) / omega`` along the mean torque direction, which an ignition (and
    shut-down) delay ``tau`` rotates by ``omega tau`` in the spin direction (notes: the delay
    changes the direction of the torque, hence of ``h``, not its magnitude).

    Returns
    -------
    numpy.ndarray
        ``[I_x, I_y]`` in the inertial spin plane (N m s), angle measured from the spin phase 0.
    """
    w = scalar(spin_rate_rad_s, "spin_rate_rad_s", unit="(rad/s)")
    phi = scalar(half_arc_rad, "half_arc_rad", unit="(rad)")
    force_N = scalar(force_N, "force_N", unit="(N)")
    arm_m = scalar(arm_m, "arm_m", unit="(m)")
    centre_angle_rad = scalar(centre_angle_rad, "centre_angle_rad", positive=False)
    ignition_delay_s = scalar(ignition_delay_s, "ignition_delay_s", allow_zero=True, unit="(s)")
    if phi > np.pi:
        raise SpecError("half arc must be <= pi (one full spin)", field="half_arc_rad")
    mag = 2.0 * force_N * arm_m * np.sin(phi) / w
    ang = centre_angle_rad + w * ignition_delay_s
    return np.array([mag * np.cos(ang), mag * np.sin(ang)])


# former names of positions_m and com_m (the YAML keys), kept with a DeprecationWarning
renamed_fields(ThrusterArraySpec, {"positions_B": "positions_m", "com_B": "com_m"})

ThrusterSetSpec = ThrusterArraySpec
"""Deprecated name of :class:`ThrusterArraySpec` (spec classes of actuator sets are named
``<Device>ArraySpec``); kept so existing code keeps working."""

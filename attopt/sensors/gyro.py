"""Gyros: a rate-integrating IMU model (ARW + RRW bias, scale factor, misalignment), the
second-order dynamics of mechanical rate and rate-integrating gyros, and the Sagnac relation of
optical (ring-laser / fibre-optic) gyros.

Noise model (course notes, "Simple gyro noise modelling"; discretised as in Crassidis & Junkins,
*Optimal Estimation of Dynamic Systems*, 2nd ed., Sec. 7.2.1 -- the model the MEKF literature and
the Farrenkopf steady-state result assume)::

    omega_meas = G omega_S + b + eta_v,      G = I + diag(scale_factor) + cross_coupling
    b_dot = eta_u,   E[eta_v eta_v^T] = sigma_v^2 delta(t) I,
                     E[eta_u eta_u^T] = sigma_u^2 delta(t) I

with ``sigma_v = arw_rad_sqrt_s`` (angle random walk, rad/sqrt(s)) and
``sigma_u = rrw_rad_s_sqrt_s`` (rate random walk, rad/s/sqrt(s)). For samples ``dt`` apart,
each output is the average rate over the interval::

    b_{k+1} = b_k + sigma_u sqrt(dt) N_u
    omega_{k+1} = G omega_S + (b_{k+1} + b_k)/2 + sqrt(sigma_v^2/dt + sigma_u^2 dt/12) N_v

Sensor frame ``S``: the three input axes; ``omega_S = A_SB_true omega_B``; the output is
reported in ``B`` with the nominal mounting.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section
"Gyroscopes" (pp. 27-31); see docs/references.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.validate import checked
from attopt.sensors.base import (Measurement, MeasurementKind, Mounting, check_nonneg, check_positive, check_vector, prepare_inputs,
                                 quantise, readonly, saturate, check_scale_and_coupling)

__all__ = ["GyroSpec", "Gyro", "simulate_gyro", "allan_deviation", "MechanicalRateGyro",
           "RateIntegratingGyro", "sagnac_time_difference", "rate_from_sagnac",
           "SPEED_OF_LIGHT"]

SPEED_OF_LIGHT = 299_792_458.0  # m/s


@dataclass(frozen=True, slots=True, eq=False)
class GyroSpec:
    """Three-axis rate gyro (IMU) specification.

    Attributes
    ----------
    mounting : Mounting
        Input axes in ``B``.
    arw_rad_sqrt_s : float
        Angle random walk ``sigma_v`` (rad/sqrt(s)); 1 deg/sqrt(h) = 2.909e-4 rad/sqrt(s).
    rrw_rad_s_sqrt_s : float
        Rate random walk ``sigma_u`` of the bias (rad/s/sqrt(s)).
    bias0_rad_s : array (3,)
        Initial bias in ``S`` (rad/s).
    bias_sigma0_rad_s : float
        1-sigma of a random turn-on bias added to ``bias0_rad_s`` at the first sample (rad/s).
    scale_factor : array (3,)
        Scale-factor errors (dimensionless).
    cross_coupling : array (3, 3)
        Axis non-orthogonality (dimensionless, zero diagonal expected).
    lsb_rad_s : float
        Output quantisation (rad/s), 0 for none.
    range_rad_s : float
        Full-scale range per axis (rad/s); a saturated sample is invalid.
    rate_hz : float
        Sample rate (Hz).
    """

    mounting: Mounting = field(default_factory=Mounting)
    arw_rad_sqrt_s: float = 1e-5
    rrw_rad_s_sqrt_s: float = 1e-8
    bias0_rad_s: np.ndarray = (0.0, 0.0, 0.0)
    bias_sigma0_rad_s: float = 0.0
    scale_factor: np.ndarray = (0.0, 0.0, 0.0)
    cross_coupling: np.ndarray = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    lsb_rad_s: float = 0.0
    range_rad_s: float = np.deg2rad(300.0)
    rate_hz: float = 10.0

    def __post_init__(self):
        if not isinstance(self.mounting, Mounting):
            raise SpecError("must be a Mounting", field="mounting")
        for name in ("arw_rad_sqrt_s", "rrw_rad_s_sqrt_s", "bias_sigma0_rad_s", "lsb_rad_s"):
            check_nonneg(getattr(self, name), name)
        check_positive(self.range_rad_s, "range_rad_s")
        check_positive(self.rate_hz, "rate_hz")
        object.__setattr__(self, "bias0_rad_s",
                           readonly(check_vector(self.bias0_rad_s, 3, "bias0_rad_s")))
        check_scale_and_coupling(self)

    @property
    def gain_matrix(self) -> np.ndarray:
        """``G = I + diag(scale_factor) + cross_coupling``."""
        return np.eye(3) + np.diag(self.scale_factor) + self.cross_coupling


def _propagate(spec: GyroSpec, t_prev, b_prev_S, t, omega_B, rng):
    """Samples at times ``t`` (n,) after state (t_prev, b_prev_S); returns (omega_S, bias_S)."""
    t_all = np.concatenate([[t_prev], t])
    dt = np.diff(t_all)
    if np.any(dt <= 0):
        raise SpecError("gyro sample times must be strictly increasing", field="t_s")
    n = t.size
    su, sv = spec.rrw_rad_s_sqrt_s, spec.arw_rad_sqrt_s
    db = su * np.sqrt(dt)[:, None] * rng.standard_normal((n, 3))
    b = b_prev_S + np.cumsum(db, axis=0)
    b_mid = 0.5 * (b + np.vstack([b_prev_S[None], b[:-1]]))
    sig = np.sqrt(sv**2 / dt + su**2 * dt / 12.0)[:, None]
    w_S = omega_B @ (spec.gain_matrix @ spec.mounting.A_SB_true).T
    return w_S + b_mid + sig * rng.standard_normal((n, 3)), b


@checked
def simulate_gyro(spec: GyroSpec, t_s, omega_B, rng: np.random.Generator, bias0_S=None,
                  t_prev_s=None) -> Measurement:
    """Gyro output over a time history (vectorised).

    Parameters
    ----------
    spec : GyroSpec
    t_s : array (n,)
        Strictly increasing sample times (s).
    omega_B : array (n, 3) or (3,)
        True body rate ``omega_BN`` in ``B`` (rad/s), averaged over each sample interval.
    rng : numpy.random.Generator
    bias0_S : array (3,), optional
        Bias (``S``, rad/s) just before the first sample; ``spec.bias0_rad_s`` plus a
        ``bias_sigma0_rad_s`` draw if omitted.
    t_prev_s : float, optional
        Time of that bias state; ``t_s[0] - 1/rate_hz`` if omitted.

    Returns
    -------
    Measurement
        ``kind=RATE``; ``value`` (n, 3): measured rate in ``B`` (rad/s); ``valid``: no axis
        saturated; ``aux["bias_S"]`` (n, 3) the true bias in ``S`` at each sample and
        ``aux["bias_B"]`` the same in ``B`` (nominal mounting).
    """
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    if t.ndim != 1:
        raise DimensionError("t_s must be 1-D")
    w = np.broadcast_to(np.asarray(omega_B, dtype=float), t.shape + (3,))
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(w))):
        raise NonFiniteError("gyro inputs must be finite")
    if bias0_S is None:
        bias0_S = spec.bias0_rad_s + spec.bias_sigma0_rad_s * rng.standard_normal(3)
    b0 = check_vector(bias0_S, 3, "bias0_S")
    tp = t[0] - 1.0 / spec.rate_hz if t_prev_s is None else float(t_prev_s)
    w_S, b = _propagate(spec, tp, b0, t, w, rng)
    w_S, sat = saturate(quantise(w_S, spec.lsb_rad_s), spec.range_rad_s)
    return Measurement(t=t, value=spec.mounting.to_body(w_S), valid=~np.any(sat, -1),
                       kind=MeasurementKind.RATE,
                       aux={"bias_S": b, "bias_B": spec.mounting.to_body(b), "omega_S": w_S})


class Gyro:
    """Stateful gyro: carries the bias random walk from one ``measure`` call to the next.

    The spec is frozen (:class:`GyroSpec`); this object only holds the bias state and the time
    of the last sample, so a scenario runner can call ``measure`` sample by sample (or with a
    whole increasing time array at once).

    Parameters
    ----------
    spec : GyroSpec
    bias0_S : array (3,), optional
        Initial bias (rad/s, ``S``); drawn from the spec at the first call if omitted.
    """

    def __init__(self, spec: GyroSpec, bias0_S=None):
        if not isinstance(spec, GyroSpec):
            raise SpecError("must be a GyroSpec", field="spec")
        self.spec = spec
        self.rate_hz = spec.rate_hz
        self._bias_S = None if bias0_S is None else check_vector(bias0_S, 3, "bias0_S")
        self._t_last = None

    @property
    def bias_S(self):
        """Current true bias in ``S`` (rad/s), None before the first sample."""
        return None if self._bias_S is None else self._bias_S.copy()

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Rate measurement(s) at ``t_s`` (scalar or increasing array, later than the previous
        call); ``q_BN`` and ``env`` are validated but not needed. See :func:`simulate_gyro`."""
        t, _, w = prepare_inputs(t_s, q_BN, omega_B, env, need_env=False)
        scalar = t.ndim == 0
        b0 = self._bias_S
        if b0 is None:
            b0 = self.spec.bias0_rad_s + self.spec.bias_sigma0_rad_s * rng.standard_normal(3)
        m = simulate_gyro(self.spec, np.atleast_1d(t), np.atleast_2d(w), rng, bias0_S=b0,
                          t_prev_s=self._t_last)
        self._bias_S = np.array(m.aux["bias_S"][-1])
        self._t_last = float(np.atleast_1d(t)[-1])
        return m[0] if scalar else m


@checked(positive=('dt_s', 'm'))
def allan_deviation(rate, dt_s: float, m) -> np.ndarray:
    """Overlapping Allan deviation of a rate signal (rad/s) sampled every ``dt_s``.

    ``sigma^2(tau) = < (theta_{k+2m} - 2 theta_{k+m} + theta_k)^2 > / (2 tau^2)`` with
    ``tau = m dt`` and ``theta`` the integrated angle. For angle random walk
    ``sigma(tau) = N / sqrt(tau)``; for rate random walk ``sigma(tau) = K sqrt(tau / 3)``.

    Parameters
    ----------
    rate : array (n,) or (n, k)
    dt_s : float
    m : int or sequence of int
        Cluster sizes (samples per ``tau``).

    Returns
    -------
    array (len(m),) or (len(m), k)
    """
    r = np.asarray(rate, dtype=float)
    if r.ndim not in (1, 2):
        raise DimensionError(f"rate must have shape (n,) or (n, k), got {r.shape}", field="rate")
    theta = np.concatenate([np.zeros((1,) + r.shape[1:]), np.cumsum(r, axis=0) * dt_s])
    out = []
    for mi in np.atleast_1d(m):
        if mi != int(mi):
            raise SpecError(f"cluster sizes must be integers, got {mi}", field="m")
        mi = int(mi)
        if mi < 1 or 2 * mi >= theta.shape[0]:
            raise SpecError(f"cluster size {mi} out of range", field="m")
        d = theta[2 * mi:] - 2 * theta[mi:-mi] + theta[:-2 * mi]
        out.append(np.sqrt(np.mean(d**2, axis=0) / (2 * (mi * dt_s) ** 2)))
    return np.array(out)


def _lti_response(A, B, t, u, x0):
    """Exact zero-order-hold response of ``x' = A x + B u`` at times ``t`` with input ``u``
    held over each interval (value at its start)."""
    n = A.shape[0]
    x = np.empty((t.size, n))
    x[0] = x0
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[:n, n] = B
    cache = {}
    for k in range(t.size - 1):
        h = t[k + 1] - t[k]
        if h <= 0:
            raise SpecError("times must be strictly increasing", field="t_s")
        key = round(h, 15)
        if key not in cache:
            cache[key] = expm(M * h)
        E = cache[key]
        x[k + 1] = E[:n, :n] @ x[k] + E[:n, n] * u[k]
    return x


@dataclass(frozen=True, slots=True)
class MechanicalRateGyro:
    """Single-degree-of-freedom mechanical rate gyro (RG), course notes' model::

        J_z theta'' + c theta' + k theta = -h omega_x,      h = I_R omega_R

    Steady state ``theta_ss = -h omega_x / k``, so ``omega_x = -k theta / h``; bandwidth
    (undamped natural frequency) ``lambda = sqrt(k / J_z)``.

    Attributes
    ----------
    h_rotor_Nms : float
        Rotor angular momentum ``I_R omega_R`` (N m s).
    J_z_kgm2 : float
        Inertia of rotor + gimbal about the output axis (kg m^2).
    k_Nm_rad : float
        Restraining spring stiffness (N m/rad).
    c_Nms_rad : float
        Viscous damping (N m s/rad).
    """

    h_rotor_Nms: float
    J_z_kgm2: float
    k_Nm_rad: float
    c_Nms_rad: float

    def __post_init__(self):
        for name in ("h_rotor_Nms", "J_z_kgm2", "k_Nm_rad"):
            check_positive(getattr(self, name), name)
        check_nonneg(self.c_Nms_rad, "c_Nms_rad")

    @property
    def bandwidth_rad_s(self) -> float:
        """Undamped natural frequency ``sqrt(k / J_z)`` (rad/s)."""
        return float(np.sqrt(self.k_Nm_rad / self.J_z_kgm2))

    @property
    def damping_ratio(self) -> float:
        """``c / (2 sqrt(k J_z))``."""
        return float(self.c_Nms_rad / (2 * np.sqrt(self.k_Nm_rad * self.J_z_kgm2)))

    @checked
    def steady_state_angle(self, omega_x_rad_s):
        """Steady output angle ``-h omega_x / k`` (rad) for a constant input rate (rad/s)."""
        return -self.h_rotor_Nms * np.asarray(omega_x_rad_s, dtype=float) / self.k_Nm_rad

    @checked
    def rate_from_angle(self, theta_rad):
        """Input-rate estimate ``-k theta / h`` (rad/s) from the output angle (rad)."""
        return -self.k_Nm_rad * np.asarray(theta_rad, dtype=float) / self.h_rotor_Nms

    @checked
    def rebalance_torque(self, omega_x_rad_s):
        """Torque (N m) that holds ``theta = 0`` (torque-rebalanced mode): ``h omega_x``."""
        return self.h_rotor_Nms * np.asarray(omega_x_rad_s, dtype=float)

    @checked
    def simulate(self, t_s, omega_x_rad_s, theta0_rad: float = 0.0, theta_dot0_rad_s: float = 0.0):
        """Output angle and rate at times ``t_s`` (exact ZOH) for input rates ``omega_x``.

        Returns
        -------
        theta (n,) rad, theta_dot (n,) rad/s
        """
        t = np.asarray(t_s, dtype=float)
        u = np.broadcast_to(np.asarray(omega_x_rad_s, dtype=float), t.shape)
        J, c, k, h = self.J_z_kgm2, self.c_Nms_rad, self.k_Nm_rad, self.h_rotor_Nms
        A = np.array([[0.0, 1.0], [-k / J, -c / J]])
        x = _lti_response(A, np.array([0.0, -h / J]), t, u, [theta0_rad, theta_dot0_rad_s])
        return x[:, 0], x[:, 1]


@dataclass(frozen=True, slots=True)
class RateIntegratingGyro:
    """Rate-integrating gyro (RIG): no spring, viscous damping only::

        J_z theta'' + c theta' = -h omega_x

    Steady output rate ``theta'_ss = -h omega_x / c`` (so the output angle integrates the input
    rate); time constant ``J_z / c``.

    Attributes
    ----------
    h_rotor_Nms, J_z_kgm2, c_Nms_rad : float
        As in :class:`MechanicalRateGyro` (all > 0).
    """

    h_rotor_Nms: float
    J_z_kgm2: float
    c_Nms_rad: float

    def __post_init__(self):
        for name in ("h_rotor_Nms", "J_z_kgm2", "c_Nms_rad"):
            check_positive(getattr(self, name), name)

    @property
    def time_constant_s(self) -> float:
        """``J_z / c`` (s)."""
        return self.J_z_kgm2 / self.c_Nms_rad

    @checked
    def steady_state_rate(self, omega_x_rad_s):
        """Steady output-axis rate ``-h omega_x / c`` (rad/s)."""
        return -self.h_rotor_Nms * np.asarray(omega_x_rad_s, dtype=float) / self.c_Nms_rad

    @checked
    def rate_from_output_rate(self, theta_dot_rad_s):
        """Input-rate estimate ``-c theta' / h`` (rad/s)."""
        return -self.c_Nms_rad * np.asarray(theta_dot_rad_s, dtype=float) / self.h_rotor_Nms

    @checked
    def angle_from_output(self, theta_rad):
        """Input *angle* estimate ``-c theta / h`` (rad): the RIG integrates the rate."""
        return -self.c_Nms_rad * np.asarray(theta_rad, dtype=float) / self.h_rotor_Nms

    @checked
    def simulate(self, t_s, omega_x_rad_s, theta0_rad: float = 0.0, theta_dot0_rad_s: float = 0.0):
        """Output angle (rad) and rate (rad/s) at ``t_s`` (exact ZOH) for input rates."""
        t = np.asarray(t_s, dtype=float)
        u = np.broadcast_to(np.asarray(omega_x_rad_s, dtype=float), t.shape)
        J, c, h = self.J_z_kgm2, self.c_Nms_rad, self.h_rotor_Nms
        A = np.array([[0.0, 1.0], [0.0, -c / J]])
        x = _lti_response(A, np.array([0.0, -h / J]), t, u, [theta0_rad, theta_dot0_rad_s])
        return x[:, 0], x[:, 1]


@checked(positive=('radius_m', 'n_turns'))
def sagnac_time_difference(omega_rad_s, radius_m: float, n_turns: int = 1):
    """Arrival-time difference (s) of counter-propagating beams in a circular optical path of
    radius ``radius_m`` rotating at ``omega`` (rad/s): ``4 pi R^2 omega / (c^2 - omega^2 R^2)``
    per turn (the notes' exact form; ``n_turns`` coils of a fibre-optic gyro multiply it)."""
    w = np.asarray(omega_rad_s, dtype=float)
    check_positive(radius_m, "radius_m")
    return n_turns * 4 * np.pi * radius_m**2 * w / (SPEED_OF_LIGHT**2 - (w * radius_m) ** 2)


@checked(positive=('area_m2', 'n_turns'))
def rate_from_sagnac(dt_s, area_m2: float, n_turns: int = 1):
    """Rate (rad/s) from the Sagnac time difference, first-order ``dt c^2 / (4 A n)``."""
    check_positive(area_m2, "area_m2")
    return np.asarray(dt_s, dtype=float) * SPEED_OF_LIGHT**2 / (4 * area_m2 * n_turns)

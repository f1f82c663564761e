"""Sun angle of a spinning satellite from the pulse timing of two inclined slits (course notes,
"Use of Sun presence sensors on board simple spin satellites").

Geometry (sensor frame ``S``, spin axis ``+z_S``, slits looking out along ``+x_S``): slit 1 is the
meridian plane ``x_S z_S``; slit 2 is the plane through the ``x_S`` axis inclined by ``theta``
(the slit inclination) to slit 1. ``beta`` is the Sun's elevation above the spin plane
(``pi/2 - beta`` is the Sun aspect angle from the spin axis). With spin rate ``omega = 2 pi /
T`` the Sun crosses slit 1 and then slit 2 after::

    tau = asin(tan(beta) tan(theta)) / omega,      cot(beta) = tan(theta) / sin(omega tau)

Mounting errors (the notes' error model, exact for this parametrisation, see
:func:`slit_normals_S`): ``d_theta`` error of the relative slit angle, ``delta`` rotation of
slit 1 about the spin axis, ``eps`` in-plane rotation of slit 1 about its line of sight::

    cot^2(beta) = [(tan(theta + d_theta + eps) - tan(eps) cos(omega tau - delta))
                   / sin(omega tau - delta)]^2 + tan^2(eps)

The simulated sensor (:class:`TwoSlitSpinSunSensor`) finds the pulse instants from the slit
geometry itself (with the true mounting errors), then converts ``tau`` with the simple formula
and the nominal ``theta``, as on board.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section "Use
of Sun presence sensors on board simple spin satellites" (p. 10); see docs/references.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from attopt.dynamics.quaternion import quat_rotate_to_body
from attopt.errors import SpecError
from attopt.validate import checked
from attopt.sensors.base import (Measurement, MeasurementKind, Mounting, check_finite,
                                 check_nonneg, check_positive, prepare_inputs, quantise)

__all__ = ["slit_delay_s", "sun_elevation_from_delay", "sun_elevation_from_delay_with_errors",
           "slit_normals_S", "slit_crossing_azimuths", "TwoSlitSpinSunSensor"]


def _spin_args(theta_rad, omega_rad_s):
    """Validated slit inclination (0, pi/2) and non-zero finite spin rate(s)."""
    th = check_finite(theta_rad, "theta_rad")
    if np.any((th <= 0) | (th >= np.pi / 2)):
        raise SpecError("slit inclination must be in (0, pi/2) rad", field="theta_rad")
    w = check_finite(omega_rad_s, "omega_rad_s")
    if np.any(w == 0):
        raise SpecError("a non-spinning satellite gives no pulse interval", field="omega_rad_s")
    return th, w


@checked
def slit_delay_s(beta_rad, theta_rad, omega_rad_s):
    """Pulse interval ``tau = asin(tan(beta) tan(theta)) / omega`` (s); NaN-free: raises
    :class:`SpecError` when ``|tan(beta) tan(theta)| > 1`` (Sun beyond slit 2's reach)."""
    theta_rad, omega_rad_s = _spin_args(theta_rad, omega_rad_s)
    x = np.tan(check_finite(beta_rad, "beta_rad")) * np.tan(theta_rad)
    if np.any(np.abs(x) > 1):
        raise SpecError("|tan(beta) tan(theta)| > 1: slit 2 never sees the Sun", field="beta_rad")
    return np.arcsin(x) / np.asarray(omega_rad_s, dtype=float)


@checked
def sun_elevation_from_delay(tau_s, theta_rad, omega_rad_s):
    """Sun elevation ``beta`` (rad, signed) from ``tan(beta) = sin(omega tau) / tan(theta)``."""
    theta_rad, omega_rad_s = _spin_args(theta_rad, omega_rad_s)
    return np.arctan(np.sin(np.asarray(omega_rad_s) * np.asarray(tau_s, dtype=float))
                     / np.tan(theta_rad))


@checked(within={'d_theta_rad': (-0.8, 0.8), 'eps_rad': (-0.8, 0.8), 'delta_rad': (-np.pi, np.pi)})
def sun_elevation_from_delay_with_errors(tau_s, theta_rad, omega_rad_s, d_theta_rad=0.0,
                                         delta_rad=0.0, eps_rad=0.0):
    """Sun elevation (rad) from the notes' mounting-error model (sign of ``omega tau - delta``).

    Reduces to :func:`sun_elevation_from_delay` for zero errors.
    """
    theta_rad, omega_rad_s = _spin_args(theta_rad, omega_rad_s)
    _spin_args(np.asarray(theta_rad) + d_theta_rad + eps_rad, omega_rad_s)  # effective theta
    x = np.asarray(omega_rad_s) * np.asarray(tau_s, dtype=float) - delta_rad
    if np.any(np.sin(x) == 0):
        raise SpecError("omega tau - delta is a multiple of pi: no elevation fits this delay",
                        field="tau_s")
    a = (np.tan(theta_rad + d_theta_rad + eps_rad) - np.tan(eps_rad) * np.cos(x)) / np.sin(x)
    cot = np.sqrt(a**2 + np.tan(eps_rad) ** 2)
    return np.sign(x) * np.arctan(1.0 / cot)


def _Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@checked(within={'d_theta_rad': (-0.8, 0.8), 'eps_rad': (-0.8, 0.8), 'delta_rad': (-np.pi, np.pi)})
def slit_normals_S(theta_rad, d_theta_rad=0.0, delta_rad=0.0, eps_rad=0.0):
    """Unit normals (2, 3) in ``S`` of the slit planes: slit 1 = ``Rz(delta) Rx(eps) y``,
    slit 2 = ``Rx(theta + d_theta + eps) y`` (both slits look along ``+x_S``)."""
    _spin_args(theta_rad, 1.0)
    y = np.array([0.0, 1.0, 0.0])
    return np.stack([_Rz(delta_rad) @ _Rx(eps_rad) @ y,
                     _Rx(theta_rad + d_theta_rad + eps_rad) @ y])


@checked(nonzero=('normals_S',), nonfinite_out='inf')  # inf = not seen
def slit_crossing_azimuths(normals_S, beta_rad):
    """Sun azimuths ``psi`` (rad, (..., 2)) in ``S`` at which the Sun, at elevation ``beta``,
    lies in each slit plane on the look side (the root nearest ``+x_S``); NaN-free: a Sun the
    slit cannot see gives ``inf``."""
    n = np.asarray(normals_S, dtype=float)
    b = np.asarray(beta_rad, dtype=float)[..., None]
    # n . [cos b cos psi, cos b sin psi, sin b] = 0  ->  R cos(psi - phi) = -n_z tan b
    R = np.hypot(n[:, 0], n[:, 1])
    phi = np.arctan2(n[:, 1], n[:, 0])
    c = -n[:, 2] * np.tan(b) / R
    ok = np.abs(c) <= 1
    ac = np.arccos(np.clip(c, -1, 1))
    r1 = np.angle(np.exp(1j * (phi + ac)))
    r2 = np.angle(np.exp(1j * (phi - ac)))
    psi = np.where(np.abs(r1) < np.abs(r2), r1, r2)
    return np.where(ok, psi, np.inf)


@dataclass(frozen=True, slots=True, eq=False)
class TwoSlitSpinSunSensor:
    """Two-slit Sun sensor on a spinner: measures ``tau`` and ``T``, reports ``beta``.

    The spin axis is ``+z_S`` (mount ``S`` with ``z_S`` along the spin axis); the spin rate is the
    component of ``omega_B`` along it.

    Attributes
    ----------
    mounting : Mounting
    slit_inclination_rad : float
        Nominal ``theta`` between the slits (rad), in (0, pi/2).
    d_theta_rad, delta_rad, eps_rad : float
        True (unknown) mounting errors of the notes' model (rad).
    timing_sigma_s, timing_lsb_s : float
        Pulse-timing noise and clock quantisation (s).
    min_spin_rad_s : float
        Below this spin rate the sample is invalid (rad/s).
    slit_half_length_rad : float
        Field of view along the slits: the Sun must be within this elevation of the spin
        plane (rad).
    min_illumination : float
    rate_hz : float
        Nominal output rate; physically one output per spin revolution.
    """

    mounting: Mounting = field(default_factory=Mounting)
    slit_inclination_rad: float = np.deg2rad(30.0)
    d_theta_rad: float = 0.0
    delta_rad: float = 0.0
    eps_rad: float = 0.0
    timing_sigma_s: float = 0.0
    timing_lsb_s: float = 0.0
    min_spin_rad_s: float = 0.1
    slit_half_length_rad: float = np.deg2rad(55.0)
    min_illumination: float = 0.9
    rate_hz: float = 1.0

    def __post_init__(self):
        if not isinstance(self.mounting, Mounting):
            raise SpecError("must be a Mounting", field="mounting")
        th = check_positive(self.slit_inclination_rad, "slit_inclination_rad")
        if th >= np.pi / 2:
            raise SpecError("must be below pi/2", field="slit_inclination_rad")
        for name in ("d_theta_rad", "delta_rad", "eps_rad"):
            if abs(check_finite(getattr(self, name), name)) > 0.2:
                raise SpecError("mounting errors are small angles (|x| <= 0.2 rad)", field=name)
        for name in ("timing_sigma_s", "timing_lsb_s"):
            check_nonneg(getattr(self, name), name)
        check_positive(self.min_spin_rad_s, "min_spin_rad_s")
        if not 0 < check_positive(self.slit_half_length_rad, "slit_half_length_rad") < np.pi / 2:
            raise SpecError("must be below pi/2", field="slit_half_length_rad")
        check_positive(self.rate_hz, "rate_hz")
        if not 0 <= check_finite(self.min_illumination, "min_illumination") <= 1:
            raise SpecError("must be in [0, 1]", field="min_illumination")

    @checked(nonzero=('omega_rad_s',))
    def pulse_interval(self, beta_rad, omega_rad_s):
        """True (geometric) pulse interval ``tau`` (s) and visibility flag for elevation(s)
        ``beta`` at spin rate ``omega`` (> 0: the Sun's azimuth in ``S`` decreases)."""
        n = slit_normals_S(self.slit_inclination_rad, self.d_theta_rad, self.delta_rad,
                           self.eps_rad)
        psi = slit_crossing_azimuths(n, beta_rad)
        ok = np.all(np.isfinite(psi), -1)
        dpsi = np.where(ok, psi[..., 0] - psi[..., 1], 0.0)
        return dpsi / np.asarray(omega_rad_s, dtype=float), ok

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Sun elevation above the spin plane (rad), ``kind=SCALAR``; ``aux``: ``tau_s``,
        ``period_s``, ``sun_aspect_rad`` (``pi/2 - beta``, from the spin axis)."""
        t, q, w = prepare_inputs(t_s, q_BN, omega_B, env)
        s = np.einsum("ij,...j->...i", self.mounting.A_SB_true, quat_rotate_to_body(q, env.sun_N))
        w_spin = np.einsum("j,...j->...", self.mounting.A_SB_true[2], w)
        beta = np.arcsin(np.clip(s[..., 2], -1, 1))
        spin_ok = np.abs(w_spin) >= self.min_spin_rad_s
        w_safe = np.where(spin_ok, np.abs(w_spin), 1.0)
        tau, seen = self.pulse_interval(beta, w_safe)
        tau = quantise(tau + self.timing_sigma_s * rng.standard_normal(tau.shape),
                       self.timing_lsb_s)
        T = quantise(2 * np.pi / w_safe, self.timing_lsb_s)
        beta_hat = sun_elevation_from_delay(tau, self.slit_inclination_rad, 2 * np.pi / T)
        valid = (spin_ok & seen & (np.abs(beta) <= self.slit_half_length_rad)
                 & (env.illumination >= self.min_illumination))
        return Measurement(t=t, value=beta_hat, valid=valid, kind=MeasurementKind.SCALAR,
                           ref_N=env.sun_N,
                           aux={"tau_s": np.where(valid, tau, np.nan),
                                "period_s": np.where(valid, T, np.nan),
                                "sun_aspect_rad": np.where(valid, np.pi / 2 - beta_hat, np.nan)})

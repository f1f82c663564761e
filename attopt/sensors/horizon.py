"""Earth horizon sensors: static (four thermopiles, angles ``alpha_y``, ``alpha_z``) and scanning
(conical scan, chord timing with a trigger level).

Static sensor frame ``S``: **boresight +x_S**; the Earth direction is given by the notes'
spherical coordinates::

    h_S = [cos(alpha_y),  sin(alpha_z) sin(alpha_y),  -cos(alpha_z) sin(alpha_y)]

so ``alpha_y`` is the angle of the Earth's centre from the boresight and ``alpha_z`` its azimuth
about the boresight (undefined when ``alpha_y = 0``; it is then reported as 0). A single Earth
vector leaves the rotation about it unobservable (notes), so the sensor is used with another.

Scanning sensor frame ``S``: **scan axis +z_S**; the line of sight sweeps the cone of
half-angle ``gamma`` at phase ``phi``: ``l(phi) = [sin(gamma) cos(phi), sin(gamma) sin(phi),
cos(gamma)]``. The detector signal (1 on the Earth's disc, 0 on deep space, a linear ramp of
width ``ifov_rad`` across the limb) is sampled; the chord is where it crosses ``trigger_level``
times the scan's peak (an adaptive trigger). From the chord's phase width ``Omega`` and the
Earth's apparent radius ``rho`` (known from the altitude) the nadir angle ``eta`` from the scan
axis follows from the spherical triangle of the notes::

    cos(rho) = cos(gamma) cos(eta) + sin(gamma) sin(eta) cos(Omega / 2)

and the nadir azimuth is the chord's mid-phase.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section
"Horizon sensors (Earth sensors)" (p. 13); see docs/references.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from attopt.dynamics.quaternion import quat_rotate_to_body
from attopt.environment.earth import angle_between
from attopt.errors import SpecError
from attopt.validate import checked
from attopt.sensors.base import (Measurement, MeasurementKind, Mounting, check_finite,
                                 check_nonneg, check_positive, perturb_direction, prepare_inputs,
                                 quantise)

__all__ = ["horizon_vector", "horizon_angles", "StaticHorizonSensor", "nadir_angle_from_chord",
           "ScanningHorizonSensor"]


@checked
def horizon_vector(alpha_y_rad, alpha_z_rad) -> np.ndarray:
    """Earth unit vector in ``S`` (..., 3) from the static sensor's angles (notes' formula)."""
    ay = np.asarray(alpha_y_rad, dtype=float)
    az = np.asarray(alpha_z_rad, dtype=float)
    return np.stack(np.broadcast_arrays(np.cos(ay), np.sin(az) * np.sin(ay),
                                        -np.cos(az) * np.sin(ay)), -1)


@checked(nonzero=('h_S',))
def horizon_angles(h_S):
    """Inverse of :func:`horizon_vector`: ``alpha_y`` in [0, pi], ``alpha_z`` in (-pi, pi] (rad)."""
    h = np.asarray(h_S, dtype=float)
    h = h / np.linalg.norm(h, axis=-1, keepdims=True)
    ay = np.arctan2(np.hypot(h[..., 1], h[..., 2]), h[..., 0])
    az = np.arctan2(h[..., 1], -h[..., 2])
    return ay, az


def _mounting_ok(obj):
    if not isinstance(obj.mounting, Mounting):
        raise SpecError("must be a Mounting", field="mounting")


@dataclass(frozen=True, slots=True, eq=False)
class StaticHorizonSensor:
    """Static IR Earth sensor measuring ``(alpha_y, alpha_z)``.

    Attributes
    ----------
    mounting : Mounting
        Boresight ``+x_S`` (nominally towards nadir).
    sigma_rad : float
        1-sigma error of the Earth direction per axis across it (rad), e.g. 0.1 deg in LEO.
    lsb_rad : float
        Quantisation of the output angles (rad), 0 for none.
    fov_half_angle_rad : float
        Half-angle of the optics; valid only while the whole Earth disc is inside
        (``alpha_y + rho <= fov_half_angle_rad``).
    sun_exclusion_rad : float
        The Sun within this angle of the boresight blinds the thermopiles (invalid).
    rate_hz : float
    """

    mounting: Mounting = field(default_factory=Mounting)
    sigma_rad: float = np.deg2rad(0.1)
    lsb_rad: float = 0.0
    fov_half_angle_rad: float = np.deg2rad(80.0)
    sun_exclusion_rad: float = np.deg2rad(10.0)
    rate_hz: float = 10.0

    def __post_init__(self):
        _mounting_ok(self)
        check_nonneg(self.sigma_rad, "sigma_rad")
        check_nonneg(self.lsb_rad, "lsb_rad")
        fov = check_positive(self.fov_half_angle_rad, "fov_half_angle_rad")
        if fov > np.pi / 2:
            raise SpecError("must be at most pi/2 rad", field="fov_half_angle_rad")
        check_nonneg(self.sun_exclusion_rad, "sun_exclusion_rad")
        check_positive(self.rate_hz, "rate_hz")

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Earth angles ``[alpha_y, alpha_z]`` (rad), ``kind=ANGLES``; ``u_B``: Earth direction
        in ``B`` rebuilt from the angles; ``ref_N``: nadir in ``N``; ``sigma_rad``."""
        t, q, _ = prepare_inputs(t_s, q_BN, omega_B, env)
        A = self.mounting.A_SB_true
        n_S = np.einsum("ij,...j->...i", A, quat_rotate_to_body(q, env.nadir_N))
        sun_S = np.einsum("ij,...j->...i", A, quat_rotate_to_body(q, env.sun_N))
        h = perturb_direction(n_S, self.sigma_rad, rng)
        ay, az = horizon_angles(h)
        ay = quantise(ay, self.lsb_rad)
        az = np.where(ay > 0, quantise(az, self.lsb_rad), 0.0)
        x = np.array([1.0, 0, 0])
        valid = ((angle_between(n_S, x) + env.earth_radius_rad <= self.fov_half_angle_rad)
                 & (angle_between(sun_S, x) > self.sun_exclusion_rad))
        u_B = self.mounting.to_body(horizon_vector(ay, az))
        return Measurement(t=t, value=np.stack([ay, az], -1), valid=valid,
                           kind=MeasurementKind.ANGLES, u_B=u_B, ref_N=env.nadir_N,
                           sigma_rad=np.full(t.shape, self.sigma_rad))


@checked(nonfinite_out=True)  # NaN = no nadir angle fits (documented)
def nadir_angle_from_chord(Omega_rad, gamma_rad, rho_rad):
    """Both solutions ``eta`` (rad, (..., 2), ascending) of
    ``cos(rho) = cos(gamma) cos(eta) + sin(gamma) sin(eta) cos(Omega/2)``.

    ``Omega`` is the scan-phase width of the chord, ``gamma`` the scan-cone half-angle and
    ``rho`` the Earth's apparent radius. Only roots in ``[0, pi]`` are physical for a chord
    centred on the nadir's azimuth (a negative root describes the complementary arc); when both
    are physical the nadir is either nearer to the scan axis or farther from it, and the caller
    must choose (see ``ScanningHorizonSensor.nadir_inside_cone``). Where no ``eta`` satisfies
    the relation (a chord inconsistent with ``gamma`` and ``rho``) both roots are NaN, never a
    clipped, plausible-looking angle.
    """
    a = np.cos(gamma_rad)
    b = np.sin(gamma_rad) * np.cos(np.asarray(Omega_rad, dtype=float) / 2)
    R = np.hypot(a, b)
    psi = np.arctan2(b, a)
    c = np.cos(rho_rad) / R
    ok = np.abs(c) <= 1 + 1e-12
    d = np.where(ok, np.arccos(np.clip(c, -1, 1)), np.nan)
    return np.stack([psi - d, psi + d], -1)


@dataclass(frozen=True, slots=True, eq=False)
class ScanningHorizonSensor:
    """Conical-scan horizon sensor (chord geometry with an adaptive trigger level).

    Attributes
    ----------
    mounting : Mounting
        Scan axis ``+z_S``.
    cone_half_angle_rad : float
        Scan cone half-angle ``gamma`` (rad), in (0, pi/2].
    scan_rate_rad_s : float
        Scan speed (rad/s); ``Omega = scan_rate * dt`` for the chord duration ``dt``.
    ifov_rad : float
        Width of the detector's limb ramp (instantaneous FOV, rad), e.g. 2 deg.
    trigger_level : float
        Detection threshold as a fraction of the scan's peak signal (0, 1); 0.5 locates the
        true limb of a symmetric ramp.
    n_samples : int
        Detector samples per scan revolution.
    timing_sigma_s : float
        Noise on each horizon-crossing time (s).
    nadir_inside_cone : bool
        Which root of the chord equation is taken (nadir inside or outside the scan cone).
    rate_hz : float
        Output rate (one chord per scan).
    """

    mounting: Mounting = field(default_factory=Mounting)
    cone_half_angle_rad: float = np.deg2rad(45.0)
    scan_rate_rad_s: float = 2 * np.pi * 4.0
    ifov_rad: float = np.deg2rad(2.0)
    trigger_level: float = 0.5
    n_samples: int = 7200
    timing_sigma_s: float = 0.0
    nadir_inside_cone: bool = True
    rate_hz: float = 4.0

    def __post_init__(self):
        _mounting_ok(self)
        g = check_positive(self.cone_half_angle_rad, "cone_half_angle_rad")
        if g > np.pi / 2:
            raise SpecError("must be at most pi/2", field="cone_half_angle_rad")
        check_positive(self.scan_rate_rad_s, "scan_rate_rad_s")
        check_positive(self.ifov_rad, "ifov_rad")
        if not 0 < check_finite(self.trigger_level, "trigger_level") < 1:
            raise SpecError("must be in (0, 1)", field="trigger_level")
        if not isinstance(self.nadir_inside_cone, (bool, np.bool_)):
            raise SpecError("must be true or false", field="nadir_inside_cone")
        if not (isinstance(self.n_samples, (int, np.integer)) and self.n_samples >= 360):
            raise SpecError("must be an integer >= 360", field="n_samples")
        check_nonneg(self.timing_sigma_s, "timing_sigma_s")
        check_positive(self.rate_hz, "rate_hz")

    @checked(nonzero=('nadir_S',))
    def signal(self, phi_rad, nadir_S, rho_rad):
        """Detector signal (0..1) at scan phase(s) ``phi`` for the nadir ``nadir_S`` (..., 3)."""
        g = self.cone_half_angle_rad
        phi = np.asarray(phi_rad, dtype=float)
        los = np.stack([np.sin(g) * np.cos(phi), np.sin(g) * np.sin(phi),
                        np.cos(g) * np.ones_like(phi)], -1)
        ang = np.arccos(np.clip(np.einsum("...k,...k->...", los, nadir_S[..., None, :]), -1, 1))
        return np.clip((np.asarray(rho_rad)[..., None] - ang) / self.ifov_rad + 0.5, 0, 1)

    @checked(nonzero=('nadir_S',))
    def chord(self, nadir_S, rho_rad, rng=None):
        """Chord phase width ``Omega``, mid-phase and a found flag from the sampled signal.

        ``Omega`` is the phase interval over which the signal is above the trigger (the chord),
        ``found`` is False unless there is exactly one such interval (no Earth, or the whole scan
        on the Earth, give no chord). Crossings are located by linear interpolation between
        detector samples at ``trigger_level * peak``; with ``rng``, ``timing_sigma_s`` noise is
        added to each.
        """
        nadir_S = np.asarray(nadir_S, dtype=float)
        phi = np.arange(self.n_samples) * (2 * np.pi / self.n_samples)
        sig = self.signal(phi, nadir_S, rho_rad)                      # (..., n)
        peak = sig.max(-1, keepdims=True)
        above = sig > self.trigger_level * np.where(peak > 0, peak, 1.0)
        n_up = np.sum(above & ~np.roll(above, 1, -1), -1)
        found = (n_up == 1) & (peak[..., 0] > 0)
        lvl = self.trigger_level * peak
        # rising edge: sample k-1 below, k above; falling: k above, k+1 below
        k_up = np.argmax(above & ~np.roll(above, 1, -1), -1)
        k_dn = np.argmax(above & ~np.roll(above, -1, -1), -1)
        h = 2 * np.pi / self.n_samples

        def cross(k0, k1):
            s0 = np.take_along_axis(sig, (k0 % self.n_samples)[..., None], -1)[..., 0]
            s1 = np.take_along_axis(sig, (k1 % self.n_samples)[..., None], -1)[..., 0]
            f = (lvl[..., 0] - s0) / np.where(s1 != s0, s1 - s0, 1.0)
            return (k0 + f) * h

        phi_up = cross(k_up - 1, k_up)
        phi_dn = cross(k_dn, k_dn + 1)
        if rng is not None and self.timing_sigma_s > 0:
            ds = self.timing_sigma_s * self.scan_rate_rad_s
            phi_up = phi_up + ds * rng.standard_normal(phi_up.shape)
            phi_dn = phi_dn + ds * rng.standard_normal(phi_dn.shape)
        Omega = np.mod(phi_dn - phi_up, 2 * np.pi)
        return Omega, phi_up + Omega / 2, found

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Nadir angle from the scan axis and nadir azimuth ``[eta, phi]`` (rad),
        ``kind=ANGLES``; ``u_B``: nadir direction in ``B``; ``ref_N``: nadir in ``N``;
        ``aux["chord_rad"]``: ``Omega``."""
        t, q, _ = prepare_inputs(t_s, q_BN, omega_B, env)
        n_S = np.einsum("ij,...j->...i", self.mounting.A_SB_true,
                        quat_rotate_to_body(q, env.nadir_N))
        rho = env.earth_radius_rad
        Omega, phi_mid, found = self.chord(n_S, rho, rng)
        roots = nadir_angle_from_chord(Omega, self.cone_half_angle_rad, rho)
        phys = (roots >= 0) & (roots <= np.pi)
        both = np.all(phys, -1)
        pick = np.where(both, 0 if self.nadir_inside_cone else 1, np.argmax(phys, -1))
        eta = np.take_along_axis(roots, pick[..., None], -1)[..., 0]
        found = found & np.any(phys, -1)
        u_S = np.stack([np.sin(eta) * np.cos(phi_mid), np.sin(eta) * np.sin(phi_mid),
                        np.cos(eta)], -1)
        return Measurement(t=t, value=np.stack([eta, np.mod(phi_mid, 2 * np.pi)], -1),
                           valid=found, kind=MeasurementKind.ANGLES,
                           u_B=self.mounting.to_body(u_S), ref_N=env.nadir_N,
                           aux={"chord_rad": np.where(found, Omega, np.nan)})

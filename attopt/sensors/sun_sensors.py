"""Sun sensors of the course notes: cosine (analog), two- and four-cell analog, the refracting
slit fine Sun sensor, Sun presence (binary) and digital Gray-coded sensors with automatic
threshold adjust (ATA).

Sensor frame ``S`` for every Sun sensor here: **boresight +z_S**. The Sun direction seen by the
sensor is ``s_S = A_SB_true A_BN sun_N``; the *in-plane angles* are
``theta_x = atan2(s_x, s_z)`` (measured by a one-axis sensor whose cells are tilted about
``y_S``) and ``theta_y = atan2(s_y, s_z)``.

All outputs are scaled by the environment's illumination fraction (penumbra dims the Sun), and
every measurement is invalid (value NaN, ``valid`` False) when the Sun is outside the sensor's
field of view, when a required cell is not lit, or when the illumination is below
``min_illumination``.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), sections "Sun
sensors", "Sun presence sensors" and "Analog and digital Sun sensors" (pp. 1-9); see
docs/references.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from attopt.dynamics.quaternion import quat_rotate_to_body
from attopt.errors import DimensionError, SpecError
from attopt.validate import checked
from attopt.sensors.base import (Measurement, MeasurementKind, Mounting, check_finite,
                                 check_nonneg, check_positive, prepare_inputs, quantise)

__all__ = ["CosineSunSensor", "TwoCellSunSensor", "FourCellSunSensor", "SunPresenceSensor",
           "DigitalSunSensor", "RefractiveSlitSunSensor", "refraction_sun_angle", "SunCode",
           "gray_encode", "gray_decode", "digital_fov_rad", "sun_vector_from_cosines",
           "albedo_fraction", "SUN_APPARENT_DIAMETER_RAD"]

SUN_APPARENT_DIAMETER_RAD = np.deg2rad(0.533)  # at 1 AU


def _sun_S(mounting, q, env):
    return np.einsum("ij,...j->...i", mounting.A_SB_true, quat_rotate_to_body(q, env.sun_N))


def _check_common(obj):
    if not isinstance(obj.mounting, Mounting):
        raise SpecError("must be a Mounting", field="mounting")
    check_positive(obj.rate_hz, "rate_hz")
    m = check_nonneg(obj.min_illumination, "min_illumination")
    if m > 1:
        raise SpecError("must be in [0, 1]", field="min_illumination")


def _check_albedo(obj):
    a = check_nonneg(obj.albedo, "albedo")
    if a > 1:
        raise SpecError("must be in [0, 1]", field="albedo")


def _check_angle(value, name, upper=np.pi / 2):
    a = check_positive(value, name)
    if a > upper:
        raise SpecError(f"must be in (0, {upper:.6g}] rad, got {value}", field=name)


@checked
def sun_vector_from_cosines(normals_B, cosines) -> np.ndarray:
    """Sun unit vector in ``B`` from cosine-sensor readings (notes: ``[cos th_i] = N s``).

    Parameters
    ----------
    normals_B : array (m, 3)
        Unit normals of ``m >= 3`` non-coplanar cosine sensors in ``B``.
    cosines : array (..., m)
        Measured ``cos(theta_i)`` (``I_i / I_0``).

    Returns
    -------
    array (..., 3)
        Least-squares ``s``, normalised.
    """
    N = check_finite(normals_B, "normals_B")
    if N.ndim != 2 or N.shape[1] != 3 or N.shape[0] < 3:
        raise DimensionError(f"normals_B must have shape (m>=3, 3), got {N.shape}")
    if np.linalg.matrix_rank(N) < 3:
        raise SpecError("sensor normals are coplanar; the Sun vector is not observable",
                        field="normals_B")
    c = check_finite(cosines, "cosines")
    if c.ndim < 1 or c.shape[-1] != N.shape[0]:
        raise DimensionError(f"cosines must have last dimension {N.shape[0]} (one per normal), "
                             f"got shape {c.shape}", field="cosines")
    s = np.linalg.lstsq(N, c.reshape(-1, N.shape[0]).T, rcond=None)[0].T.reshape(
        c.shape[:-1] + (3,))
    n = np.linalg.norm(s, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise SpecError("all cosines are zero: no Sun direction (Sun not seen)", field="cosines")
    return s / n



def _check_cells(spec) -> None:
    """Validation shared by the multi-cell analog Sun sensors (two- and four-cell)."""
    _check_common(spec)
    _check_albedo(spec)
    _check_angle(spec.cell_tilt_rad, "cell_tilt_rad")
    if spec.cell_tilt_rad >= np.pi / 2:
        raise SpecError("cell tilt must be below pi/2", field="cell_tilt_rad")
    check_positive(spec.current_max_A, "current_max_A")
    check_nonneg(spec.sigma_A, "sigma_A")
    check_nonneg(spec.lsb_A, "lsb_A")
    _check_angle(spec.fov_half_angle_rad, "fov_half_angle_rad")

@dataclass(frozen=True, slots=True, eq=False)
class CosineSunSensor:
    """Single photocell: ``I = I_0 * illumination * cos(theta) + noise`` (notes Eq. 1).

    Attributes
    ----------
    mounting : Mounting
        Cell normal is ``+z_S``.
    current_max_A : float
        ``I_0 = alpha S W``: output for the Sun along the normal (A).
    sigma_A : float
        White current noise (A).
    lsb_A : float
        ADC quantisation (A), 0 for none.
    fov_half_angle_rad : float
        Half-angle of the field of view (rad), <= pi/2.
    min_illumination : float
        Minimum illuminated fraction for a valid sample.
    albedo : float
        Earth reflectance for the albedo error (0 = off, ~0.3 mean Earth); see
        :func:`albedo_fraction`. Albedo biases the output; it does not change validity.
    rate_hz : float
        Sample rate (Hz).
    """

    mounting: Mounting = field(default_factory=Mounting)
    current_max_A: float = 1e-3
    sigma_A: float = 1e-6
    lsb_A: float = 0.0
    fov_half_angle_rad: float = np.deg2rad(60.0)
    min_illumination: float = 0.9
    albedo: float = 0.0
    rate_hz: float = 10.0

    def __post_init__(self):
        _check_common(self)
        check_positive(self.current_max_A, "current_max_A")
        check_nonneg(self.sigma_A, "sigma_A")
        check_nonneg(self.lsb_A, "lsb_A")
        _check_angle(self.fov_half_angle_rad, "fov_half_angle_rad")
        _check_albedo(self)

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Cell current (A). ``kind=SCALAR``; ``aux["angle_rad"]``: ``acos(I / I_0)``, the
        incidence angle that a full-Sun calibration infers (sign not observable)."""
        t, q, _ = prepare_inputs(t_s, q_BN, omega_B, env)
        s = _sun_S(self.mounting, q, env)
        c = s[..., 2]
        n = np.array([[0.0, 0.0, 1.0]])
        I, _ = _cell_currents(s, n, self.current_max_A, env.illumination, self.sigma_A,
                              self.lsb_A, rng, _albedo(self, n, q, env))
        I = I[..., 0]
        valid = (c >= np.cos(self.fov_half_angle_rad)) & (env.illumination >= self.min_illumination)
        ang = np.arccos(np.clip(I / self.current_max_A, -1, 1))
        return Measurement(t=t, value=I, valid=valid, kind=MeasurementKind.SCALAR,
                           ref_N=env.sun_N, aux={"angle_rad": np.where(valid, ang, np.nan)})


@checked(nonzero=('nadir_S', 'nadir_N', 'sun_N'), within={'earth_radius_rad': (0.0, np.pi / 2), 'albedo': (0.0, 1.0)})
def albedo_fraction(normals_S, nadir_S, nadir_N, sun_N, earth_radius_rad, albedo):
    """Earth-albedo irradiance on cells, as a fraction of the direct solar irradiance.

    First-order model: a Lambertian Earth of uniform reflectance ``albedo`` seen under the
    apparent radius ``rho`` gives a plate facing its centre the view factor ``sin^2(rho)``;
    it is scaled by ``max(0, n . nadir)`` for a tilted cell and by the sunlit part of the
    visible disc, ``(1 - nadir . sun) / 2`` (1 over the sub-solar point, 0 over the night side).

    Returns
    -------
    array (..., m)
    """
    normals_S, nadir_S = np.asarray(normals_S, float), np.asarray(nadir_S, float)
    nadir_N, sun_N = np.asarray(nadir_N, float), np.asarray(sun_N, float)
    view = np.sin(earth_radius_rad) ** 2
    lit = np.clip((1 - np.sum(nadir_N * sun_N, -1)) / 2, 0, 1)
    return albedo * (view * lit)[..., None] * np.clip(nadir_S @ normals_S.T, 0, None)


def _cell_currents(s, normals_S, I0, illum, sigma, lsb, rng, alb=None):
    """Currents (..., m) of cells with normals (m, 3) (plus an albedo fraction (..., m));
    returns (currents, lit (..., m))."""
    c = s @ normals_S.T
    I = I0 * illum[..., None] * np.clip(c, 0, None)
    if alb is not None:
        I = I + I0 * alb
    I = quantise(I + sigma * rng.standard_normal(I.shape), lsb)
    return I, c > 0


def _albedo(obj, normals_S, q, env):
    """Albedo fractions (..., m) for a sensor with an ``albedo`` field, or None if it is 0."""
    if obj.albedo == 0:
        return None
    nadir_S = np.einsum("ij,...j->...i", obj.mounting.A_SB_true,
                        quat_rotate_to_body(q, env.nadir_N))
    return albedo_fraction(normals_S, nadir_S, env.nadir_N, env.sun_N, env.earth_radius_rad,
                           obj.albedo)


@dataclass(frozen=True, slots=True, eq=False)
class TwoCellSunSensor:
    """Two photocells tilted by +-alpha about ``y_S``: a one-axis analog Sun sensor.

    Cell normals ``n_+- = [+-sin(alpha), 0, cos(alpha)]``. For the Sun in the ``x_S z_S`` plane
    at angle ``theta`` the difference is ``I_+ - I_- = I_0 [cos(theta - alpha) - cos(theta +
    alpha)] = 2 I_0 sin(alpha) sin(theta)`` (the notes' formula). The reported angle uses the
    intensity-free ratio ``(I_+ - I_-)/(I_+ + I_-) = tan(alpha) tan(theta_x)``, exact for any
    out-of-plane Sun elevation and insensitive to the Sun's brightness.

    Attributes
    ----------
    mounting : Mounting
    cell_tilt_rad : float
        ``alpha`` (rad), in (0, pi/2).
    current_max_A, sigma_A, lsb_A : float
        Per-cell ``I_0``, noise and quantisation (A).
    fov_half_angle_rad : float
        Shield limit on ``|theta_x|`` (rad); both cells must also be lit
        (``|theta_x| < pi/2 - alpha``).
    cross_half_angle_rad : float
        Limit on the out-of-plane angle ``|theta_y|`` (rad).
    min_illumination, albedo, rate_hz : float
        As in :class:`CosineSunSensor`.
    """

    mounting: Mounting = field(default_factory=Mounting)
    cell_tilt_rad: float = np.deg2rad(30.0)
    current_max_A: float = 1e-3
    sigma_A: float = 1e-6
    lsb_A: float = 0.0
    fov_half_angle_rad: float = np.deg2rad(50.0)
    cross_half_angle_rad: float = np.deg2rad(60.0)
    min_illumination: float = 0.9
    albedo: float = 0.0
    rate_hz: float = 10.0

    def __post_init__(self):
        _check_cells(self)
        _check_angle(self.cross_half_angle_rad, "cross_half_angle_rad")

    @property
    def normals_S(self) -> np.ndarray:
        """Cell normals (2, 3) in ``S``: ``n_+``, ``n_-``."""
        a = self.cell_tilt_rad
        return np.array([[np.sin(a), 0, np.cos(a)], [-np.sin(a), 0, np.cos(a)]])

    @property
    def sigma_angle_rad(self) -> float:
        """1-sigma angle error near the boresight, ``sigma_A / (sqrt(2) I_0 sin(alpha))``."""
        return self.sigma_A / (np.sqrt(2) * self.current_max_A * np.sin(self.cell_tilt_rad))

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """In-plane Sun angle ``theta_x`` (rad). ``kind=SCALAR``; ``aux``: ``currents_A``
        (..., 2) and ``difference_A`` (``I_+ - I_-``)."""
        t, q, _ = prepare_inputs(t_s, q_BN, omega_B, env)
        s = _sun_S(self.mounting, q, env)
        I, lit = _cell_currents(s, self.normals_S, self.current_max_A, env.illumination,
                                self.sigma_A, self.lsb_A, rng,
                                _albedo(self, self.normals_S, q, env))
        th_x = np.arctan2(s[..., 0], s[..., 2])
        th_y = np.arctan2(s[..., 1], s[..., 2])
        valid = (np.all(lit, -1) & (s[..., 2] > 0) & (np.abs(th_x) <= self.fov_half_angle_rad)
                 & (np.abs(th_y) <= self.cross_half_angle_rad)
                 & (env.illumination >= self.min_illumination))
        tot = I[..., 0] + I[..., 1]
        ratio = (I[..., 0] - I[..., 1]) / np.where(tot > 0, tot, 1.0)
        theta = np.arctan(ratio / np.tan(self.cell_tilt_rad))
        valid = valid & (tot > 0)
        return Measurement(t=t, value=theta, valid=valid, kind=MeasurementKind.SCALAR,
                           ref_N=env.sun_N, sigma_rad=np.full(t.shape, self.sigma_angle_rad),
                           aux={"currents_A": I, "difference_A": I[..., 0] - I[..., 1]})


@checked
def refraction_sun_angle(x_m, thickness_m: float, refractive_index: float):
    """Sun angle ``theta`` (rad) from the spot offset ``x`` (m) behind a slit on a refracting
    block of thickness ``h`` and index ``n`` -- the notes' ``sin(theta) = n x / sqrt(x^2 + h^2)``
    (Snell ``n sin(beta) = sin(theta)`` with ``tan(beta) = x / h``). ``x`` beyond the critical
    offset (``n x / sqrt(x^2 + h^2) > 1``) is no Sun at all and raises :class:`SpecError`."""
    x = check_finite(x_m, "x_m")
    h = float(check_positive(thickness_m, "thickness_m"))
    n = float(check_positive(refractive_index, "refractive_index"))
    if n < 1:
        raise SpecError("a refracting block has index >= 1", field="refractive_index")
    sin_t = n * x / np.sqrt(x**2 + h**2)
    if np.any(np.abs(sin_t) > 1 + 1e-12):
        raise SpecError("offset beyond the critical angle: no ray reaches it", field="x_m")
    return np.arcsin(np.clip(sin_t, -1, 1))


@dataclass(frozen=True, slots=True, eq=False)
class RefractiveSlitSunSensor:
    """Fine one-axis Sun sensor of the notes: a slit on top of a transparent block (thickness
    ``h``, refractive index ``n``) over a linear detector (reticle or CCD line) along ``x_S``.

    The ray through the slit refracts at the block surface (boresight ``+z_S``); in 3D Snell's
    law keeps the tangential direction and divides its size by ``n``, so the spot lands at
    ``x = h (s_x / n) / sqrt(1 - (s_x^2 + s_y^2) / n^2)`` from the point under the slit (on the
    Sun's side of it). The output is the notes' in-plane inversion
    ``sin(theta) = n x / sqrt(x^2 + h^2)`` (:func:`refraction_sun_angle`), exact for the Sun in
    the ``x_S z_S`` plane; a Sun out of that plane by ``theta_y`` gives
    ``sin(theta) = n s_x / sqrt(n^2 - s_y^2)`` instead (a cross-axis error the slit length,
    ``cross_half_angle_rad``, keeps small). Noise ``sigma_x_m`` and pixel pitch ``lsb_m`` act on
    ``x``; near the boresight ``d theta / d x = n / h``.

    Attributes
    ----------
    mounting : Mounting
    thickness_m : float
        Block thickness ``h`` (m).
    refractive_index : float
        ``n >= 1`` (fused silica ~1.46).
    detector_half_length_m : float
        Half-length ``L`` of the detector line (m); the field of view is
        ``|theta| <= asin(min(1, n L / sqrt(L^2 + h^2)))``.
    sigma_x_m, lsb_m : float
        Spot-centroid noise (1-sigma, m) and pixel pitch (m, 0 for none).
    cross_half_angle_rad : float
        Limit on the out-of-plane angle ``|theta_y|`` (rad) set by the slit length.
    min_illumination, rate_hz : float
        As in :class:`CosineSunSensor`.
    """

    mounting: Mounting = field(default_factory=Mounting)
    thickness_m: float = 2.0e-3
    refractive_index: float = 1.46
    detector_half_length_m: float = 2.0e-3
    sigma_x_m: float = 0.5e-6
    lsb_m: float = 0.0
    cross_half_angle_rad: float = np.deg2rad(30.0)
    min_illumination: float = 0.9
    rate_hz: float = 10.0

    def __post_init__(self):
        _check_common(self)
        check_positive(self.thickness_m, "thickness_m")
        if check_finite(self.refractive_index, "refractive_index") < 1:
            raise SpecError("a refracting block has index >= 1", field="refractive_index")
        check_positive(self.detector_half_length_m, "detector_half_length_m")
        check_nonneg(self.sigma_x_m, "sigma_x_m")
        check_nonneg(self.lsb_m, "lsb_m")
        _check_angle(self.cross_half_angle_rad, "cross_half_angle_rad")

    @property
    def fov_half_angle_rad(self) -> float:
        """In-plane field of view half-angle (rad) set by the detector length."""
        L, h, n = self.detector_half_length_m, self.thickness_m, self.refractive_index
        return float(np.arcsin(min(1.0, n * L / np.hypot(L, h))))

    @property
    def sigma_angle_rad(self) -> float:
        """1-sigma angle error at the boresight, ``n sigma_x / h`` (rad)."""
        return self.refractive_index * self.sigma_x_m / self.thickness_m

    @checked(nonzero=('s_S',))
    def spot_offset_m(self, s_S) -> np.ndarray:
        """Noise-free spot offset ``x`` (m) for Sun unit vector(s) ``s_S`` (..., 3) in front."""
        s = np.asarray(s_S, dtype=float)
        n = self.refractive_index
        cos_in = np.sqrt(np.clip(1 - (s[..., 0] ** 2 + s[..., 1] ** 2) / n**2, 1e-300, None))
        return self.thickness_m * s[..., 0] / n / cos_in

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """In-plane Sun angle ``theta`` (rad). ``kind=SCALAR``; ``ref_N`` the Sun direction;
        ``sigma_rad`` the boresight value; ``aux``: ``x_m`` (measured spot offset)."""
        t, q, _ = prepare_inputs(t_s, q_BN, omega_B, env)
        s = _sun_S(self.mounting, q, env)
        x_true = self.spot_offset_m(s)
        x = x_true + (self.sigma_x_m * rng.standard_normal(x_true.shape)
                      if self.sigma_x_m > 0 else 0.0)
        x = quantise(x, self.lsb_m)
        L, h, n = self.detector_half_length_m, self.thickness_m, self.refractive_index
        sin_t = n * x / np.sqrt(x**2 + h**2)
        th_y = np.arctan2(s[..., 1], s[..., 2])
        valid = ((s[..., 2] > 0) & (np.abs(x_true) <= L) & (np.abs(x) <= L)
                 & (np.abs(th_y) <= self.cross_half_angle_rad) & (np.abs(sin_t) <= 1)
                 & (env.illumination >= self.min_illumination))
        theta = np.arcsin(np.clip(sin_t, -1, 1))
        return Measurement(t=t, value=theta, valid=valid, kind=MeasurementKind.SCALAR,
                           ref_N=env.sun_N, sigma_rad=np.full(t.shape, self.sigma_angle_rad),
                           aux={"x_m": np.where(valid, x, np.nan)})


@dataclass(frozen=True, slots=True, eq=False)
class FourCellSunSensor:
    """Four photocells (two orthogonal tilted pairs): a two-axis analog Sun sensor.

    Cells ``[+x, -x, +y, -y]`` with normals tilted by ``alpha`` from ``z_S`` towards ``+-x_S``
    and ``+-y_S``. ``tan(theta_x) = (I_1 - I_2)/((I_1 + I_2) tan(alpha)) = s_x/s_z`` and likewise
    for ``y``, so ``s_S = normalise([tan(theta_x), tan(theta_y), 1])``. Valid only when all four
    cells are lit (the notes' requirement) and the Sun is within the shield FOV.

    Attributes
    ----------
    mounting : Mounting
    cell_tilt_rad, current_max_A, sigma_A, lsb_A : float
        As in :class:`TwoCellSunSensor`.
    fov_half_angle_rad : float
        Half-angle of the (circular) field of view about ``z_S`` (rad).
    min_illumination, albedo, rate_hz : float
        As in :class:`CosineSunSensor`.
    """

    mounting: Mounting = field(default_factory=Mounting)
    cell_tilt_rad: float = np.deg2rad(30.0)
    current_max_A: float = 1e-3
    sigma_A: float = 1e-6
    lsb_A: float = 0.0
    fov_half_angle_rad: float = np.deg2rad(50.0)
    min_illumination: float = 0.9
    albedo: float = 0.0
    rate_hz: float = 10.0

    def __post_init__(self):
        _check_cells(self)

    @property
    def normals_S(self) -> np.ndarray:
        """Cell normals (4, 3) in ``S``, order ``+x, -x, +y, -y``."""
        sa, ca = np.sin(self.cell_tilt_rad), np.cos(self.cell_tilt_rad)
        return np.array([[sa, 0, ca], [-sa, 0, ca], [0, sa, ca], [0, -sa, ca]])

    @property
    def sigma_angle_rad(self) -> float:
        """Per-axis 1-sigma angle error near the boresight (rad)."""
        return self.sigma_A / (np.sqrt(2) * self.current_max_A * np.sin(self.cell_tilt_rad))

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Sun direction. ``kind=UNIT_VECTOR``; ``value`` = ``u_B`` (..., 3); ``ref_N`` the Sun
        direction; ``sigma_rad`` per axis; ``aux``: ``angles_rad`` (..., 2) = ``theta_x,
        theta_y`` and ``currents_A`` (..., 4)."""
        t, q, _ = prepare_inputs(t_s, q_BN, omega_B, env)
        s = _sun_S(self.mounting, q, env)
        I, lit = _cell_currents(s, self.normals_S, self.current_max_A, env.illumination,
                                self.sigma_A, self.lsb_A, rng,
                                _albedo(self, self.normals_S, q, env))
        tx_tot = I[..., 0] + I[..., 1]
        ty_tot = I[..., 2] + I[..., 3]
        ok = (tx_tot > 0) & (ty_tot > 0)
        ta = np.tan(self.cell_tilt_rad)
        tx = (I[..., 0] - I[..., 1]) / np.where(ok, tx_tot, 1.0) / ta
        ty = (I[..., 2] - I[..., 3]) / np.where(ok, ty_tot, 1.0) / ta
        u_S = np.stack([tx, ty, np.ones_like(tx)], -1)
        u_S /= np.linalg.norm(u_S, axis=-1, keepdims=True)
        valid = (ok & np.all(lit, -1) & (s[..., 2] >= np.cos(self.fov_half_angle_rad))
                 & (env.illumination >= self.min_illumination))
        u_B = self.mounting.to_body(u_S)
        return Measurement(t=t, value=u_B, valid=valid, kind=MeasurementKind.UNIT_VECTOR,
                           u_B=u_B, ref_N=env.sun_N,
                           sigma_rad=np.full(t.shape, self.sigma_angle_rad),
                           aux={"angles_rad": np.stack([np.arctan(tx), np.arctan(ty)], -1),
                                "currents_A": I})


@dataclass(frozen=True, slots=True, eq=False)
class SunPresenceSensor:
    """Binary Sun presence sensor (two slits / shielded cell): 1 when the Sun is inside a
    rectangular field of view about ``z_S``, else 0.

    Attributes
    ----------
    mounting : Mounting
    half_width_rad : float
        Half-width across the slit, limit on ``|theta_x|`` (rad) (narrow).
    half_length_rad : float
        Half-length along the slit, limit on ``|theta_y|`` (rad).
    min_illumination, rate_hz : float
        The Sun counts as present only if the illumination is at least ``min_illumination``.
    """

    mounting: Mounting = field(default_factory=Mounting)
    half_width_rad: float = np.deg2rad(1.0)
    half_length_rad: float = np.deg2rad(60.0)
    min_illumination: float = 0.5
    rate_hz: float = 100.0

    def __post_init__(self):
        _check_common(self)
        _check_angle(self.half_width_rad, "half_width_rad")
        _check_angle(self.half_length_rad, "half_length_rad")

    @checked(nonzero=('s_S',))
    def present(self, s_S, illumination) -> np.ndarray:
        """Boolean presence for Sun directions ``s_S`` (..., 3) in ``S``."""
        s_S = np.asarray(s_S, dtype=float)
        return ((s_S[..., 2] > 0)
                & (np.abs(np.arctan2(s_S[..., 0], s_S[..., 2])) <= self.half_width_rad)
                & (np.abs(np.arctan2(s_S[..., 1], s_S[..., 2])) <= self.half_length_rad)
                & (np.asarray(illumination) >= self.min_illumination))

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Presence flag as ``value`` 1.0 / 0.0 (``kind=BINARY``); always valid."""
        t, q, _ = prepare_inputs(t_s, q_BN, omega_B, env)
        p = self.present(_sun_S(self.mounting, q, env), env.illumination)
        return Measurement(t=t, value=p.astype(float), valid=np.ones(t.shape, bool),
                           kind=MeasurementKind.BINARY, ref_N=env.sun_N)


# ----------------------------------------------------------------------------- digital sensor

@checked
def gray_encode(k):
    """Gray code of non-negative integer(s) ``k``: ``k XOR (k >> 1)``."""
    k = np.asarray(k)
    if not np.issubdtype(k.dtype, np.integer) or np.any(k < 0):
        raise SpecError("Gray code needs non-negative integers", field="k")
    return k ^ (k >> 1)


@checked(positive=('n_bits',))
def gray_decode(g, n_bits: int = 32):
    """Integer(s) of Gray code word(s) ``g`` (inverse of :func:`gray_encode`)."""
    g = np.asarray(g)
    if not np.issubdtype(g.dtype, np.integer) or np.any(g < 0):
        raise SpecError("Gray code words are non-negative integers", field="g")
    k = g.copy()
    shift = 1
    while shift < n_bits:
        k = k ^ (k >> shift)
        shift *= 2
    return k


@checked(positive=('n_bits', 'lsb_rad'))
def digital_fov_rad(n_bits: int, lsb_rad: float = np.deg2rad(0.5)) -> float:
    """Field of view (rad) of an ``n_bits`` digital Sun sensor: ``2**n_bits * lsb``
    (each bit doubles it; notes: 7 bits -> 64 deg, 8 bits -> 128 deg at 0.5 deg LSB)."""
    if n_bits != int(n_bits) or n_bits > 64:
        raise SpecError(f"must be an integer number of bits in [1, 64], got {n_bits}",
                        field="n_bits")
    return float(2 ** int(n_bits) * lsb_rad)


class SunCode(str, Enum):
    """Reticle code of a digital Sun sensor."""

    GRAY = "gray"
    BINARY = "binary"


def _mask_integral(p, bit, code):
    """Integral from 0 to ``p`` (in LSB units) of the mask of strip ``bit`` (1 = transparent)."""
    w = 2.0**bit
    if code is SunCode.GRAY:      # ones where k mod 4w in [w, 3w)
        P, lo, width = 4 * w, w, 2 * w
    else:                         # plain binary: ones where k mod 2w in [w, 2w)
        P, lo, width = 2 * w, w, w
    return np.floor(p / P) * width + np.clip(np.mod(p, P) - lo, 0, width)


@dataclass(frozen=True, slots=True, eq=False)
class DigitalSunSensor:
    """Digital (coded-reticle) Sun sensor with an ATA strip and a cross Sun-presence slit.

    The Sun's image through the entrance slit is a line of width ``sun_diameter_rad`` across
    ``n_bits`` strips with Gray (or plain binary) masks; strip ``i`` is read as 1 when its lit
    fraction exceeds the ATA strip's, which is always half a fully lit strip (independent of the
    cosine law and of the Sun's intensity). Comparator noise ``threshold_sigma`` (in units of a
    fully lit strip) makes strips near half illumination flip at random; with the Gray code this
    moves the decoded angle by at most one LSB, with plain binary by up to the whole FOV.

    The measured angle is ``theta_x`` (rad) in ``[-FOV/2, FOV/2)``, ``FOV = 2**n_bits * lsb_rad``;
    the decoded value is the centre of the cell. Decoding is enabled only when the orthogonal
    Sun-presence slit sees the Sun (``|theta_y| <= cross_half_angle_rad``).

    Attributes
    ----------
    mounting : Mounting
    n_bits : int
        Number of coded strips (1..12).
    lsb_rad : float
        Angular width of the finest cell (rad), 0.5 deg by default.
    sun_diameter_rad : float
        Width of the Sun's image line (rad).
    threshold_sigma : float
        Comparator noise relative to a fully lit strip (dimensionless).
    code : SunCode
    cross_half_angle_rad : float
        Half-width of the presence slit across the measuring plane (rad).
    min_illumination, rate_hz : float
    """

    mounting: Mounting = field(default_factory=Mounting)
    n_bits: int = 8
    lsb_rad: float = np.deg2rad(0.5)
    sun_diameter_rad: float = SUN_APPARENT_DIAMETER_RAD
    threshold_sigma: float = 0.02
    code: SunCode = SunCode.GRAY
    cross_half_angle_rad: float = np.deg2rad(60.0)
    min_illumination: float = 0.9
    rate_hz: float = 10.0

    def __post_init__(self):
        _check_common(self)
        if not (isinstance(self.n_bits, (int, np.integer)) and 1 <= self.n_bits <= 12):
            raise SpecError(f"must be an integer in 1..12, got {self.n_bits!r}", field="n_bits")
        check_positive(self.lsb_rad, "lsb_rad")
        if self.fov_rad > np.pi:
            raise SpecError(f"FOV 2**n_bits * lsb = {np.rad2deg(self.fov_rad):.1f} deg exceeds "
                            "180 deg", field="lsb_rad")
        check_positive(self.sun_diameter_rad, "sun_diameter_rad")
        check_nonneg(self.threshold_sigma, "threshold_sigma")
        _check_angle(self.cross_half_angle_rad, "cross_half_angle_rad")
        try:
            object.__setattr__(self, "code", SunCode(self.code))
        except ValueError:
            raise SpecError(f"must be one of {[c.value for c in SunCode]}, got {self.code!r}",
                            field="code") from None

    @property
    def fov_rad(self) -> float:
        """Full field of view ``2**n_bits * lsb_rad`` (rad)."""
        return digital_fov_rad(self.n_bits, self.lsb_rad)

    @checked
    def strip_fractions(self, theta_x_rad) -> np.ndarray:
        """Lit fraction (..., n_bits) of each strip's transparent area, LSB first."""
        p = (np.asarray(theta_x_rad, dtype=float) + self.fov_rad / 2) / self.lsb_rad
        w = self.sun_diameter_rad / self.lsb_rad
        return np.stack([(_mask_integral(p + w / 2, i, self.code)
                          - _mask_integral(p - w / 2, i, self.code)) / w
                         for i in range(self.n_bits)], -1)

    @checked
    def decode(self, bits) -> np.ndarray:
        """Angle (rad, cell centre) of bit arrays (..., n_bits), LSB first."""
        bits = np.asarray(bits).astype(np.int64)
        word = np.sum(bits << np.arange(self.n_bits), axis=-1)
        k = gray_decode(word, self.n_bits) if self.code is SunCode.GRAY else word
        return (k + 0.5) * self.lsb_rad - self.fov_rad / 2

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Decoded Sun angle ``theta_x`` (rad). ``kind=CODE``; ``aux``: ``bits`` (..., n_bits)
        LSB first and ``code_word`` (the integer read from the strips)."""
        t, q, _ = prepare_inputs(t_s, q_BN, omega_B, env)
        s = _sun_S(self.mounting, q, env)
        th_x = np.arctan2(s[..., 0], s[..., 2])
        th_y = np.arctan2(s[..., 1], s[..., 2])
        frac = self.strip_fractions(th_x)
        # strip signal vs ATA: both scale with I0 cos(theta) illumination, so compare fractions
        noise = self.threshold_sigma * rng.standard_normal(frac.shape)
        bits = (frac + noise > 0.5).astype(np.int64)
        word = np.sum(bits << np.arange(self.n_bits), axis=-1)
        valid = ((s[..., 2] > 0) & (np.abs(th_x) < self.fov_rad / 2)
                 & (np.abs(th_y) <= self.cross_half_angle_rad)
                 & (env.illumination >= self.min_illumination))
        return Measurement(t=t, value=self.decode(bits), valid=valid, kind=MeasurementKind.CODE,
                           ref_N=env.sun_N,
                           sigma_rad=np.full(t.shape, self.lsb_rad / np.sqrt(12)),
                           aux={"bits": bits, "code_word": word})

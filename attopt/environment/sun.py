"""Sun position (low-precision almanac) and Earth shadow (cylindrical and conical).

Frames and units: positions in ``N`` (ECI, mean equator and equinox of date, treated as J2000
at the accuracy of this model), metres; time as a Julian date (days) or as seconds ``t`` from an
epoch Julian date. Angles in radians.

The Sun position is the Astronomical Almanac low-precision formula (Vallado, *Fundamentals of
Astrodynamics and Applications*, 4th ed., Algorithm 29): about 0.01 deg in direction between 1950
and 2050, ample for Sun sensors, eclipse flags and star-tracker exclusion.

The shadow function of the conical model is the one of Montenbruck & Gill, *Satellite Orbits*
(2000), Sec. 3.4.2: the fraction of the solar disc visible from the spacecraft, 1 in full Sun,
0 in umbra, in between in penumbra (and in an annular eclipse).
"""
from __future__ import annotations

import calendar
from dataclasses import dataclass
from enum import Enum

import numpy as np

from attopt.environment.orbit import R_EARTH
from attopt.errors import DimensionError, SpecError
from attopt.validate import checked

AU_M = 149_597_870_700.0      # m, astronomical unit (IAU 2012)
R_SUN = 6.957e8               # m, nominal solar radius (IAU 2015)
JD_J2000 = 2451545.0          # Julian date of J2000.0 (2000-01-01 12:00 TT)
SECONDS_PER_DAY = 86400.0

__all__ = ["AU_M", "R_SUN", "JD_J2000", "julian_date", "sun_position_N", "sun_direction_N",
           "EclipseModel", "shadow_fraction", "SunModel"]


@checked(within={'hour': (0, 24), 'minute': (0, 60), 'second': (0, 61)})
def julian_date(year: int, month: int, day: int, hour: int = 0, minute: int = 0,
                second: float = 0.0) -> float:
    """Julian date (days) of a Gregorian calendar date and time of day (UTC, valid 1900-2100).

    Vallado Algorithm 14. ``julian_date(2000, 1, 1, 12) == 2451545.0``.
    """
    if not 1900 <= year <= 2100:
        raise SpecError(f"year {year} outside 1900-2100", field="year")
    if any(v != int(v) for v in (year, month, day)) or not (
            1 <= month <= 12 and 1 <= day <= calendar.monthrange(int(year), int(month))[1]):
        raise SpecError(f"invalid calendar date {year}-{month}-{day}", field="date")
    jd = (367 * year - int(7 * (year + int((month + 9) / 12)) / 4) + int(275 * month / 9)
          + day + 1721013.5)
    return float(jd + (hour + minute / 60.0 + second / 3600.0) / 24.0)


@checked
def sun_position_N(jd) -> np.ndarray:
    """Geocentric position of the Sun in ``N`` (m) at Julian date(s) ``jd``; shape (..., 3).

    Astronomical Almanac low-precision model (Vallado Algorithm 29): mean longitude, mean anomaly,
    ecliptic longitude with the equation of centre, distance in AU, obliquity of the ecliptic.
    """
    jd = np.asarray(jd, dtype=float)
    T = (jd - JD_J2000) / 36525.0
    lam_M = np.deg2rad(280.460 + 36000.771 * T)
    M = np.deg2rad(357.5291092 + 35999.05034 * T)
    lam = lam_M + np.deg2rad(1.914666471 * np.sin(M) + 0.019994643 * np.sin(2 * M))
    r_au = 1.000140612 - 0.016708617 * np.cos(M) - 0.000139589 * np.cos(2 * M)
    eps = np.deg2rad(23.439291 - 0.0130042 * T)
    return (r_au * AU_M)[..., None] * np.stack(
        [np.cos(lam), np.cos(eps) * np.sin(lam), np.sin(eps) * np.sin(lam)], -1)


@checked
def sun_direction_N(jd, r_N=None) -> np.ndarray:
    """Unit vector towards the Sun in ``N`` at Julian date(s) ``jd``.

    Geocentric if ``r_N`` is None, else seen from the spacecraft at ``r_N`` (m, (..., 3))
    (the parallax is at most ~3e-4 rad at GEO, 5e-5 rad in LEO).
    """
    s = sun_position_N(jd)
    if r_N is not None:
        s = s - np.asarray(r_N, dtype=float)
    return s / np.linalg.norm(s, axis=-1, keepdims=True)


class EclipseModel(str, Enum):
    """Earth-shadow model: ``CYLINDRICAL`` (0/1, shadow cylinder of radius R_EARTH) or
    ``CONICAL`` (umbra and penumbra cones, fractional illumination)."""

    CYLINDRICAL = "cylindrical"
    CONICAL = "conical"


@checked(positive=('r_body_m',))
def shadow_fraction(r_N, r_sun_N, model: EclipseModel | str = EclipseModel.CONICAL,
                    r_body_m: float = R_EARTH) -> np.ndarray:
    """Fraction of the solar disc visible from ``r_N`` (1 = full Sun, 0 = umbra).

    Parameters
    ----------
    r_N : array (..., 3)
        Spacecraft position in ``N`` (m).
    r_sun_N : array (..., 3)
        Geocentric Sun position in ``N`` (m), e.g. :func:`sun_position_N`.
    model : EclipseModel or str
        ``"cylindrical"`` returns 0 or 1; ``"conical"`` the Montenbruck & Gill shadow function.
    r_body_m : float
        Radius of the occulting sphere (m), the Earth's equatorial radius by default.

    Returns
    -------
    array (...)
        Illumination fraction in [0, 1].
    """
    model = EclipseModel(model)
    r = np.asarray(r_N, dtype=float)
    rs = np.asarray(r_sun_N, dtype=float)
    if r.shape[-1:] != (3,) or rs.shape[-1:] != (3,):
        raise DimensionError(f"positions must have last dimension 3, got {r.shape}, {rs.shape}")
    if model is EclipseModel.CYLINDRICAL:
        s = rs / np.linalg.norm(rs, axis=-1, keepdims=True)
        along = np.sum(r * s, -1)
        perp = np.linalg.norm(r - along[..., None] * s, axis=-1)
        return np.where((along < 0) & (perp < r_body_m), 0.0, 1.0)
    d = rs - r                                  # spacecraft -> Sun
    dn = np.linalg.norm(d, axis=-1)
    rn = np.linalg.norm(r, axis=-1)
    a = np.arcsin(np.clip(R_SUN / dn, -1, 1))   # apparent solar radius
    b = np.arcsin(np.clip(r_body_m / rn, -1, 1))  # apparent Earth radius
    c = np.arccos(np.clip(np.sum(-r * d, -1) / (rn * dn), -1, 1))  # Earth centre to Sun
    out = np.ones(np.broadcast_shapes(a.shape, c.shape))
    umbra = c <= b - a
    annular = c <= a - b
    partial = (np.abs(a - b) < c) & (c < a + b)
    cs = np.where(partial, c, 1.0)
    x = (cs**2 + a**2 - b**2) / (2 * cs)
    y = np.sqrt(np.clip(a**2 - x**2, 0, None))
    area = (a**2 * np.arccos(np.clip(x / a, -1, 1))
            + b**2 * np.arccos(np.clip((cs - x) / b, -1, 1)) - cs * y)
    out = np.where(partial, 1 - area / (np.pi * a**2), out)
    out = np.where(annular, 1 - (b / a) ** 2, out)
    out = np.where(umbra, 0.0, out)
    return np.clip(out, 0.0, 1.0)


@dataclass(frozen=True, slots=True)
class SunModel:
    """Sun ephemeris against mission time.

    Attributes
    ----------
    epoch_jd : float
        Julian date of mission time ``t = 0`` (days); J2000.0 by default.
    eclipse : EclipseModel
        Shadow model used by :meth:`illumination`.
    """

    epoch_jd: float = JD_J2000
    eclipse: EclipseModel = EclipseModel.CONICAL

    def __post_init__(self):
        try:
            jd = float(self.epoch_jd) if np.ndim(self.epoch_jd) == 0 else np.nan
        except (TypeError, ValueError):
            jd = np.nan
        if not np.isfinite(jd) or not 2415020.0 <= jd <= 2488070.0:
            raise SpecError(f"epoch Julian date {self.epoch_jd!r} is not a date in 1900-2100",
                            field="epoch_jd")
        try:
            object.__setattr__(self, "eclipse", EclipseModel(self.eclipse))
        except ValueError:
            raise SpecError(f"must be one of {[m.value for m in EclipseModel]}, got "
                            f"{self.eclipse!r}", field="eclipse") from None

    @checked
    def jd(self, t):
        """Julian date (days) at mission time ``t`` (s)."""
        return self.epoch_jd + np.asarray(t, dtype=float) / SECONDS_PER_DAY

    @checked
    def position_N(self, t):
        """Geocentric Sun position in ``N`` (m) at mission time ``t`` (s)."""
        return sun_position_N(self.jd(t))

    @checked
    def direction_N(self, t, r_N=None):
        """Unit vector to the Sun in ``N`` at ``t`` (s), from the spacecraft at ``r_N`` if given."""
        return sun_direction_N(self.jd(t), r_N)

    @checked
    def illumination(self, t, r_N):
        """Illuminated fraction of the solar disc seen from ``r_N`` (m, ``N``) at ``t`` (s)."""
        return shadow_fraction(r_N, self.position_N(t), self.eclipse)

"""Earth as seen from the spacecraft: nadir direction, apparent radius, sidereal angle.

Frames and units: ``N`` (ECI) components, metres, radians; Julian dates in days.
The Earth is a sphere of radius ``R_EARTH`` (equatorial) for the horizon geometry.
"""
from __future__ import annotations

import numpy as np

from attopt.environment.orbit import R_EARTH
from attopt.errors import DimensionError, SpecError
from attopt.validate import checked

__all__ = ["nadir_N", "earth_angular_radius", "gmst_rad", "angle_between"]


def _vec(r, name="r_N"):
    r = np.asarray(r, dtype=float)
    if r.shape[-1:] != (3,):
        raise DimensionError(f"{name} must have last dimension 3, got shape {r.shape}")
    return r


@checked(nonzero=('r_N',))
def nadir_N(r_N) -> np.ndarray:
    """Unit vector from the spacecraft at ``r_N`` (m, ``N``) to the Earth's centre (``N``)."""
    r = _vec(r_N)
    n = np.linalg.norm(r, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise SpecError("position at the Earth's centre has no nadir", field="r_N")
    return -r / n


@checked(positive=('radius_m',))
def earth_angular_radius(r_N, radius_m: float = R_EARTH) -> np.ndarray:
    """Apparent angular radius ``rho = asin(R/|r|)`` (rad) of the Earth seen from ``r_N`` (m).

    Raises :class:`SpecError` for a position inside the sphere.
    """
    r = np.linalg.norm(_vec(r_N), axis=-1)
    if np.any(r <= radius_m):
        raise SpecError("position is inside the Earth; no horizon", field="r_N")
    return np.arcsin(radius_m / r)


@checked
def gmst_rad(jd_ut1) -> np.ndarray:
    """Greenwich mean sidereal angle (rad, in [0, 2 pi)) at Julian date(s) UT1 (IAU-82, Vallado
    Eq. 3-47); usable as ``TiltedDipole(gmst0_rad=gmst_rad(epoch_jd))``."""
    T = (np.asarray(jd_ut1, dtype=float) - 2451545.0) / 36525.0
    sec = (67310.54841 + (876600.0 * 3600.0 + 8640184.812866) * T + 0.093104 * T**2
           - 6.2e-6 * T**3)
    return np.mod(np.deg2rad(sec / 240.0), 2 * np.pi)


@checked(nonzero=('a', 'b'))
def angle_between(a, b) -> np.ndarray:
    """Angle (rad, in [0, pi]) between vectors ``a`` and ``b`` (..., 3), robust near 0 and pi."""
    a = _vec(a, "a")
    b = _vec(b, "b")
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1))

"""Star catalogue: unit vectors in ``N`` and visual magnitudes.

The shipped catalogue ``attopt/data/synthetic_stars.csv`` is **synthetic**: 5000 stars placed
uniformly on the celestial sphere with magnitudes drawn from the law
``log10 N(<m) = 0.51 m + const`` (the slope of the real bright-star counts; about 5000 stars are
brighter than V = 6 on the real sky), made by :func:`synthetic_catalogue` with
``seed=SYNTHETIC_SEED``. It has the density and magnitude statistics of a real bright-star
catalogue but not its positions; it is meant for star-tracker simulation and star-identification
statistics, not for comparing with real images. Any real catalogue can be used instead through
:meth:`StarCatalogue.from_radec`.

Columns of the CSV: ``id, ra_deg, dec_deg, vmag`` (right ascension and declination in degrees,
equator and equinox J2000).
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

import numpy as np

from attopt.errors import DimensionError, SpecError
from attopt.validate import checked

SYNTHETIC_SEED = 20261213
SYNTHETIC_FILE = "synthetic_stars.csv"

__all__ = ["StarCatalogue", "synthetic_catalogue", "radec_to_unit", "unit_to_radec",
           "SYNTHETIC_SEED", "load_default_catalogue"]


@checked
def radec_to_unit(ra_rad, dec_rad) -> np.ndarray:
    """Unit vectors in ``N`` (..., 3) of right ascension / declination (rad)."""
    ra = np.asarray(ra_rad, dtype=float)
    dec = np.asarray(dec_rad, dtype=float)
    return np.stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)], -1)


@checked(nonzero=('u_N',))
def unit_to_radec(u_N):
    """Right ascension in [0, 2 pi) and declination in [-pi/2, pi/2] (rad) of vectors in ``N``."""
    u = np.asarray(u_N, dtype=float)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    return np.mod(np.arctan2(u[..., 1], u[..., 0]), 2 * np.pi), np.arcsin(np.clip(u[..., 2], -1, 1))


@dataclass(frozen=True, slots=True, eq=False)
class StarCatalogue:
    """A star catalogue.

    Attributes
    ----------
    ids : int array (n,)
        Catalogue numbers (unique).
    unit_N : array (n, 3)
        Unit vectors to the stars in ``N`` (ECI, J2000).
    vmag : array (n,)
        Visual magnitudes (smaller is brighter).
    """

    ids: np.ndarray
    unit_N: np.ndarray
    vmag: np.ndarray

    def __post_init__(self):
        ids = np.array(self.ids, dtype=np.int64)
        u = np.array(self.unit_N, dtype=float)
        m = np.array(self.vmag, dtype=float)
        if u.ndim != 2 or u.shape[1] != 3:
            raise DimensionError(f"unit_N must have shape (n, 3), got {u.shape}")
        if ids.shape != (u.shape[0],) or m.shape != (u.shape[0],):
            raise DimensionError("ids, unit_N and vmag must have the same length")
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(m))):
            raise SpecError("catalogue entries must be finite", field="unit_N")
        if np.any(np.abs(np.linalg.norm(u, axis=1) - 1) > 1e-9):
            raise SpecError("catalogue vectors must be unit vectors", field="unit_N")
        if np.unique(ids).size != ids.size:
            raise SpecError("catalogue ids must be unique", field="ids")
        for name, a in (("ids", ids), ("unit_N", u), ("vmag", m)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return int(self.ids.size)

    @classmethod
    @checked
    def from_radec(cls, ids, ra_rad, dec_rad, vmag) -> "StarCatalogue":
        """Catalogue from right ascension and declination (rad) and magnitudes."""
        if np.shape(ra_rad) != np.shape(dec_rad):
            raise DimensionError(f"ra_rad {np.shape(ra_rad)} and dec_rad {np.shape(dec_rad)} "
                                 "must have the same shape")
        return cls(ids=ids, unit_N=radec_to_unit(ra_rad, dec_rad), vmag=vmag)

    @classmethod
    def from_csv(cls, path) -> "StarCatalogue":
        """Read a CSV with header ``id,ra_deg,dec_deg,vmag``."""
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        return cls.from_radec(data[:, 0].astype(np.int64), np.deg2rad(data[:, 1]),
                              np.deg2rad(data[:, 2]), data[:, 3])

    def to_csv(self, path) -> None:
        """Write the catalogue as CSV (``id,ra_deg,dec_deg,vmag``, degrees to 1e-7)."""
        ra, dec = unit_to_radec(self.unit_N)
        with open(path, "w", encoding="utf-8") as fh:
            fh.write("id,ra_deg,dec_deg,vmag\n")
            for i, a, d, m in zip(self.ids, np.rad2deg(ra), np.rad2deg(dec), self.vmag):
                fh.write(f"{i},{a:.7f},{d:.7f},{m:.3f}\n")

    @checked(allow_inf=('mag_limit',))
    def brighter_than(self, mag_limit: float) -> "StarCatalogue":
        """Sub-catalogue of stars with ``vmag <= mag_limit``."""
        k = self.vmag <= mag_limit
        return StarCatalogue(ids=self.ids[k], unit_N=self.unit_N[k], vmag=self.vmag[k])

    @checked(nonzero=('axis_N',), allow_inf=('mag_limit',), within={'half_angle_rad': (0.0, np.pi)})
    def in_cone(self, axis_N, half_angle_rad: float, mag_limit: float = np.inf) -> np.ndarray:
        """Indices of stars within ``half_angle_rad`` of unit ``axis_N`` and ``vmag <= mag_limit``,
        brightest first."""
        a = np.asarray(axis_N, dtype=float)
        if a.shape != (3,):
            raise DimensionError(f"axis_N must have shape (3,), got {a.shape}")
        a = a / np.linalg.norm(a)
        k = np.flatnonzero((self.unit_N @ a >= np.cos(half_angle_rad)) & (self.vmag <= mag_limit))
        return k[np.argsort(self.vmag[k], kind="stable")]


@checked(positive=('n', 'slope'))
def synthetic_catalogue(n: int = 5000, seed: int = SYNTHETIC_SEED, mag_min: float = -1.5,
                        mag_max: float = 6.0, slope: float = 0.51) -> StarCatalogue:
    """Synthetic catalogue: ``n`` stars uniform on the sphere, magnitudes in [mag_min, mag_max]
    with cumulative counts ``N(<m) ~ 10**(slope m)``; deterministic in ``seed``."""
    if n != int(n) or not 1 <= n <= 10**7:
        raise SpecError("need an integer number of stars in [1, 1e7]", field="n")
    if not mag_min <= mag_max:
        raise SpecError(f"mag_min ({mag_min}) must not exceed mag_max ({mag_max})",
                        field="mag_min")
    n = int(n)
    rng = np.random.default_rng(seed)
    z = rng.uniform(-1, 1, n)
    ra = rng.uniform(0, 2 * np.pi, n)
    dec = np.arcsin(z)
    lo, hi = 10 ** (slope * mag_min), 10 ** (slope * mag_max)
    m = np.log10(lo + rng.uniform(0, 1, n) * (hi - lo)) / slope
    m = np.round(m, 3)
    ra_deg = np.round(np.rad2deg(ra), 7)
    dec_deg = np.round(np.rad2deg(dec), 7)
    return StarCatalogue.from_radec(np.arange(1, n + 1), np.deg2rad(ra_deg), np.deg2rad(dec_deg),
                                    m)


def load_default_catalogue() -> StarCatalogue:
    """The shipped synthetic catalogue (see the module docstring)."""
    with resources.as_file(resources.files("attopt") / "data" / SYNTHETIC_FILE) as p:
        return StarCatalogue.from_csv(p)

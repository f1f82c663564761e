"""Earth magnetic field models (the one copy shared by magnetometers and magnetorquers).

The tilted dipole uses the first-degree IGRF-13 coefficients at epoch 2020.0. The field is
returned in ``N`` (ECI) components, tesla, for positions in ``N`` (m) at time ``t`` (s), with the
Earth rotating at ``OMEGA_EARTH`` from a Greenwich sidereal angle ``gmst0_rad`` at ``t = 0``.

With the dipole Gauss vector ``g = [g11, h11, g10]`` (ECEF), the field is
``B = (R/r)^3 [3 (g . r_hat) r_hat - g]``.
"""
from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt.environment.orbit import OMEGA_EARTH
from attopt.errors import DimensionError, SpecError
from attopt.validate import checked

R_REF_IGRF = 6371200.0  # m, IGRF reference radius

__all__ = ["TiltedDipole", "IGRFField", "R_REF_IGRF"]


def _position(r_N) -> np.ndarray:
    """Positions (m, (..., 3)) at least 1 km from the Earth's centre, where the models hold."""
    r_N = np.asarray(r_N, dtype=float)
    if r_N.shape[-1:] != (3,):
        raise DimensionError(f"r_N must have last dimension 3, got shape {r_N.shape}",
                             field="r_N")
    if np.any(np.linalg.norm(r_N, axis=-1) < 1e3):
        raise SpecError("position (near) the Earth's centre: the field is undefined",
                        field="r_N")
    return r_N


@dataclass(frozen=True, slots=True)
class TiltedDipole:
    """Tilted-dipole geomagnetic field.

    Attributes
    ----------
    g10_nT, g11_nT, h11_nT : degree-1 Gauss coefficients (nT), IGRF-13 2020.0 by default
    gmst0_rad : Greenwich sidereal angle at t = 0 (rad)
    """

    g10_nT: float = -29404.8
    g11_nT: float = -1450.9
    h11_nT: float = 4652.5
    gmst0_rad: float = 0.0

    def _g_ecef_T(self):
        return 1e-9 * np.array([self.g11_nT, self.h11_nT, self.g10_nT])

    @checked
    def field_N(self, r_N, t):
        """Field (T) in ``N`` at positions ``r_N`` (m, shape (..., 3)) and times ``t`` (s).

        The dipole is singular at the Earth's centre: a position within 1 km of it is a
        :class:`SpecError`."""
        r_N = _position(r_N)
        th = self.gmst0_rad + OMEGA_EARTH * np.asarray(t, dtype=float)
        g = self._g_ecef_T()
        c, s = np.cos(th), np.sin(th)
        gN = np.stack(np.broadcast_arrays(c * g[0] - s * g[1], s * g[0] + c * g[1],
                                          g[2] + 0 * th), -1)
        r = np.linalg.norm(r_N, axis=-1, keepdims=True)
        rh = r_N / r
        return (R_REF_IGRF / r) ** 3 * (3 * np.sum(gN * rh, -1, keepdims=True) * rh - gN)

    def field_function(self) -> ca.Function:
        """``casadi.Function('B_dipole', [r_N, t], [B_N])``: symbolic twin of :meth:`field_N`."""
        r_N = ca.SX.sym("r_N", 3)
        t = ca.SX.sym("t")
        th = self.gmst0_rad + OMEGA_EARTH * t
        g = self._g_ecef_T()
        gN = ca.vertcat(ca.cos(th) * g[0] - ca.sin(th) * g[1],
                        ca.sin(th) * g[0] + ca.cos(th) * g[1], g[2])
        r = ca.norm_2(r_N)
        rh = r_N / r
        B = (R_REF_IGRF / r) ** 3 * (3 * ca.dot(gN, rh) * rh - gN)
        return ca.Function("B_dipole", [r_N, t], [B], ["r_N", "t"], ["B_N"])


@dataclass(frozen=True, slots=True)
class IGRFField:
    """Full IGRF spherical-harmonic field (optional; needs the PyPI package ``ppigrf``).

    Same interface as :class:`TiltedDipole` (``field_N(r_N, t)``, tesla, ``N`` components),
    so it can replace the default dipole in :class:`attopt.environment.snapshot.Environment`.
    The Gauss coefficients are those of the IGRF generation shipped with ``ppigrf``, evaluated at
    ``epoch`` (secular variation over a mission of days is neglected). Positions are converted to
    geocentric spherical coordinates in the Earth-fixed frame with the sidereal angle
    ``gmst0_rad + OMEGA_EARTH t``.

    Attributes
    ----------
    epoch : datetime.datetime
        Date of the coefficients.
    gmst0_rad : float
        Greenwich sidereal angle at ``t = 0`` (rad).
    max_degree : int
        Truncation degree, 1..13 (1 gives the tilted dipole of that epoch).
    """

    epoch: _dt.datetime = _dt.datetime(2025, 1, 1)
    gmst0_rad: float = 0.0
    max_degree: int = 13

    def __post_init__(self):
        from attopt.errors import SpecError
        if not isinstance(self.epoch, _dt.datetime):
            raise SpecError("must be a datetime.datetime", field="epoch")
        if not (isinstance(self.max_degree, int) and 1 <= self.max_degree <= 13):
            raise SpecError(f"must be an integer in 1..13, got {self.max_degree!r}",
                            field="max_degree")
        try:
            ok = np.ndim(self.gmst0_rad) == 0 and np.isfinite(float(self.gmst0_rad))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise SpecError(f"must be a finite angle (rad), got {self.gmst0_rad!r}",
                            field="gmst0_rad")

    @checked
    def field_N(self, r_N, t):
        """Field (T) in ``N`` at positions ``r_N`` (m, (..., 3)) and times ``t`` (s).

        Raises :class:`ImportError` with an explanation if ``ppigrf`` is not installed.
        """
        try:
            import ppigrf
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("IGRFField needs the optional package 'ppigrf' "
                              "(pip install ppigrf); TiltedDipole needs nothing") from exc
        r_N = _position(r_N)
        t = np.asarray(t, dtype=float)
        if not (np.all(np.isfinite(r_N)) and np.all(np.isfinite(t))):
            raise SpecError("positions and times must be finite", field="r_N")
        th = self.gmst0_rad + OMEGA_EARTH * t
        c, s = np.cos(th), np.sin(th)
        x = c * r_N[..., 0] + s * r_N[..., 1]          # ECEF = Rz(-theta) r_N
        y = -s * r_N[..., 0] + c * r_N[..., 1]
        z = r_N[..., 2] + 0 * th
        r = np.sqrt(x**2 + y**2 + z**2)
        # ppigrf's Legendre terms are singular exactly at the poles: step 1e-9 rad (mm) away
        colat = np.clip(np.arccos(np.clip(z / r, -1, 1)), 1e-9, np.pi - 1e-9)
        lon = np.arctan2(y, x)
        shape = r.shape
        Br, Bt, Bp = ppigrf.igrf_gc(r.ravel() / 1e3, np.rad2deg(colat.ravel()),
                                    np.rad2deg(lon.ravel()), self.epoch,
                                    max_degree=self.max_degree)
        Br, Bt, Bp = (np.asarray(b, dtype=float).reshape(shape) * 1e-9 for b in (Br, Bt, Bp))
        st, ct, sp, cp = np.sin(colat), np.cos(colat), np.sin(lon), np.cos(lon)
        bx = Br * st * cp + Bt * ct * cp - Bp * sp     # r, theta (south), phi (east) -> ECEF
        by = Br * st * sp + Bt * ct * sp + Bp * cp
        bz = Br * ct - Bt * st
        out = np.stack([c * bx - s * by, s * bx + c * by, bz], -1)
        if not np.all(np.isfinite(out)):
            from attopt.errors import NonFiniteError
            raise NonFiniteError("IGRF field is not finite (position at the Earth's centre?)")
        return out

"""Keplerian and circular orbits (two-body), numeric and symbolic.

Frames: positions and velocities are in ``N`` (ECI), metres and m/s; time ``t`` in seconds from
the orbit's epoch. Angles in radians.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt.errors import SpecError
from attopt.validate import checked

MU_EARTH = 3.986004418e14   # m^3/s^2
R_EARTH = 6378137.0         # m, equatorial radius
OMEGA_EARTH = 7.2921150e-5  # rad/s, sidereal rotation rate

__all__ = ["KeplerOrbit", "MU_EARTH", "R_EARTH", "OMEGA_EARTH"]


@dataclass(frozen=True, slots=True)
class KeplerOrbit:
    """Two-body orbit given by classical elements at epoch ``t = 0``.

    Attributes
    ----------
    a_m : semi-major axis (m), > 0
    e : eccentricity, 0 <= e < 1
    i_rad, raan_rad, argp_rad : inclination, right ascension of the ascending node and argument
        of perigee (rad)
    M0_rad : mean anomaly at epoch (rad)
    mu_m3_s2 : gravitational parameter (m^3/s^2)
    """

    a_m: float
    e: float = 0.0
    i_rad: float = 0.0
    raan_rad: float = 0.0
    argp_rad: float = 0.0
    M0_rad: float = 0.0
    mu_m3_s2: float = MU_EARTH

    def __post_init__(self):
        for name in ("a_m", "e", "i_rad", "raan_rad", "argp_rad", "M0_rad", "mu_m3_s2"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise SpecError(f"must be finite, got {v}", field=name)
        if self.a_m <= 0:
            raise SpecError(f"semi-major axis must be positive (m), got {self.a_m}", field="a_m")
        if not 0 <= self.e < 1:
            raise SpecError(f"eccentricity must be in [0, 1), got {self.e}", field="e")
        if self.mu_m3_s2 <= 0:
            raise SpecError("gravitational parameter must be positive", field="mu_m3_s2")
        if self.a_m * (1 - self.e) <= R_EARTH and self.mu_m3_s2 == MU_EARTH:
            raise SpecError(f"perigee radius {self.a_m * (1 - self.e):.0f} m is inside the Earth "
                            f"(equatorial radius {R_EARTH:.0f} m)", field="a_m")

    @classmethod
    @checked
    def circular(cls, altitude_m: float, i_rad: float = 0.0, raan_rad: float = 0.0,
                 u0_rad: float = 0.0) -> "KeplerOrbit":
        """Circular Earth orbit at ``altitude_m`` above the equatorial radius."""
        return cls(a_m=R_EARTH + altitude_m, e=0.0, i_rad=i_rad, raan_rad=raan_rad,
                   argp_rad=0.0, M0_rad=u0_rad)

    @property
    def mean_motion_rad_s(self) -> float:
        """Mean motion n = sqrt(mu/a^3) (rad/s)."""
        return float(np.sqrt(self.mu_m3_s2 / self.a_m**3))

    @property
    def period_s(self) -> float:
        """Orbital period (s)."""
        return 2 * np.pi / self.mean_motion_rad_s

    def _pqw_to_N(self):
        cO, sO = np.cos(self.raan_rad), np.sin(self.raan_rad)
        ci, si = np.cos(self.i_rad), np.sin(self.i_rad)
        cw, sw = np.cos(self.argp_rad), np.sin(self.argp_rad)
        return np.array([
            [cO * cw - sO * sw * ci, -cO * sw - sO * cw * ci, sO * si],
            [sO * cw + cO * sw * ci, -sO * sw + cO * cw * ci, -cO * si],
            [sw * si, cw * si, ci]])

    @checked
    def state(self, t):
        """Position (m) and velocity (m/s) in ``N`` at times ``t`` (s); shapes (..., 3)."""
        t = np.asarray(t, dtype=float)
        M = self.M0_rad + self.mean_motion_rad_s * t
        E = M.copy() if self.e > 0 else M
        for _ in range(50 if self.e > 0 else 0):
            dE = (E - self.e * np.sin(E) - M) / (1 - self.e * np.cos(E))
            E = E - dE
            if np.max(np.abs(dE)) < 1e-14:
                break
        return self._from_eccentric_anomaly(E, np)

    def _from_eccentric_anomaly(self, E, lib):
        a, e, n = self.a_m, self.e, self.mean_motion_rad_s
        cE, sE = lib.cos(E), lib.sin(E)
        b = a * np.sqrt(1 - e**2)
        xp, yp = a * (cE - e), b * sE
        denom = 1 - e * cE
        vxp, vyp = -a * n * sE / denom, b * n * cE / denom
        Q = self._pqw_to_N()
        if lib is np:
            r = xp[..., None] * Q[:, 0] + yp[..., None] * Q[:, 1]
            v = vxp[..., None] * Q[:, 0] + vyp[..., None] * Q[:, 1]
            return r, v
        r = xp * ca.DM(Q[:, 0]) + yp * ca.DM(Q[:, 1])
        v = vxp * ca.DM(Q[:, 0]) + vyp * ca.DM(Q[:, 1])
        return r, v

    def state_function(self, newton_iterations: int = 8) -> ca.Function:
        """``casadi.Function('orbit', [t], [r_N, v_N])``: symbolic position/velocity at ``t`` (s).

        Kepler's equation is solved with a fixed number of Newton steps from ``E = M``
        (exact for circular orbits; for e <= 0.3, 8 steps reach round-off).
        """
        t = ca.SX.sym("t")
        M = self.M0_rad + self.mean_motion_rad_s * t
        E = M
        if self.e > 0:
            for _ in range(newton_iterations):
                E = E - (E - self.e * ca.sin(E) - M) / (1 - self.e * ca.cos(E))
        r, v = self._from_eccentric_anomaly(E, ca)
        return ca.Function("orbit", [t], [r, v], ["t"], ["r_N", "v_N"])

"""The environment a sensor sees at a time (or at a batch of times).

:class:`Environment` assembles an orbit, a magnetic-field model and a Sun model;
``Environment.at(t)`` returns an :class:`EnvironmentSnapshot` with, in ``N`` (ECI) components
and SI units: the spacecraft position ``r_N`` (m) and velocity ``v_N`` (m/s), the unit vector to
the Sun from the spacecraft ``sun_N``, the illuminated fraction of the solar disc
``illumination`` (1 = full Sun), and the geomagnetic field ``B_N`` (T). ``t`` may be a scalar or
an array of shape ``(n,)``; every field then carries the same leading shape, so sensors can be
evaluated over a whole time history in one call.

A snapshot can also be built by hand (:meth:`EnvironmentSnapshot.from_vectors`) for tests or for
geometry that no orbit model produces.
"""
from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as _dc_field

import numpy as np

from attopt.arrays import readonly

from attopt.environment.earth import earth_angular_radius, gmst_rad, nadir_N
from attopt.environment.magnetic_field import TiltedDipole
from attopt.environment.orbit import KeplerOrbit
from attopt.environment.sun import JD_J2000, EclipseModel, SunModel
from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.validate import checked

__all__ = ["EnvironmentSnapshot", "Environment"]


@dataclass(frozen=True, slots=True, eq=False)
class EnvironmentSnapshot:
    """Environment at time(s) ``t``; arrays share the leading shape of ``t``.

    Attributes
    ----------
    t : array (...)
        Mission time (s).
    r_N, v_N : array (..., 3)
        Spacecraft position (m) and velocity (m/s) in ``N``.
    sun_N : array (..., 3)
        Unit vector from the spacecraft to the Sun, ``N``.
    illumination : array (...)
        Visible fraction of the solar disc, in [0, 1] (0 in umbra).
    B_N : array (..., 3)
        Geomagnetic field at ``r_N`` in ``N`` (T).
    """

    t: np.ndarray
    r_N: np.ndarray
    v_N: np.ndarray
    sun_N: np.ndarray
    illumination: np.ndarray
    B_N: np.ndarray

    def __post_init__(self):
        t = readonly(self.t)
        lead = t.shape
        for name in ("r_N", "v_N", "sun_N", "B_N"):
            a = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), lead + (3,))
            if not np.all(np.isfinite(a)):
                raise NonFiniteError(f"environment field {name} is not finite")
            object.__setattr__(self, name, readonly(a))
        s = np.linalg.norm(self.sun_N, axis=-1)
        if np.any(np.abs(s - 1) > 1e-9):
            raise SpecError("sun_N must be a unit vector", field="sun_N")
        if np.any(np.linalg.norm(self.r_N, axis=-1) <= 0):
            raise SpecError("spacecraft position must be non-zero", field="r_N")
        ill = np.broadcast_to(np.asarray(self.illumination, dtype=float), lead)
        if np.any(~np.isfinite(ill)) or np.any((ill < 0) | (ill > 1)):
            raise SpecError("illumination must be in [0, 1]", field="illumination")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "illumination", readonly(ill))

    @classmethod
    @checked
    def from_vectors(cls, t, r_N, sun_N, B_N=(0.0, 0.0, 3e-5), v_N=(0.0, 0.0, 0.0),
                     illumination=1.0) -> "EnvironmentSnapshot":
        """Build a snapshot from given vectors (``sun_N`` is normalised here)."""
        try:
            s = np.asarray(sun_N, dtype=float)
        except (TypeError, ValueError):
            raise SpecError(f"must be a 3-vector, got {sun_N!r}", field="sun_N") from None
        if s.shape[-1:] != (3,):
            raise DimensionError(f"sun_N must have last dimension 3, got shape {s.shape}",
                                 field="sun_N")
        if not np.all(np.linalg.norm(s, axis=-1) > 0):
            raise SpecError("must be a non-zero direction", field="sun_N")
        return cls(t=t, r_N=r_N, v_N=v_N, sun_N=s / np.linalg.norm(s, axis=-1, keepdims=True),
                   illumination=illumination, B_N=B_N)

    @property
    def shape(self) -> tuple:
        """Leading (batch) shape of the snapshot; ``()`` for a single time."""
        return self.t.shape

    @property
    def nadir_N(self) -> np.ndarray:
        """Unit vector from the spacecraft to the Earth's centre, ``N``."""
        return nadir_N(self.r_N)

    @property
    def earth_radius_rad(self) -> np.ndarray:
        """Apparent angular radius of the Earth (rad)."""
        return earth_angular_radius(self.r_N)

    @property
    def in_eclipse(self) -> np.ndarray:
        """True where any part of the solar disc is hidden by the Earth."""
        return self.illumination < 1.0

    def __getitem__(self, idx) -> "EnvironmentSnapshot":
        """Snapshot at batch index ``idx`` (integer, slice or mask)."""
        if self.t.ndim == 0:
            raise DimensionError("a single-time snapshot cannot be indexed")
        return EnvironmentSnapshot(t=self.t[idx], r_N=self.r_N[idx], v_N=self.v_N[idx],
                                   sun_N=self.sun_N[idx], illumination=self.illumination[idx],
                                   B_N=self.B_N[idx])


@dataclass(frozen=True, slots=True)
class Environment:
    """Orbit + magnetic field + Sun: the environment model sensors are evaluated in.

    Attributes
    ----------
    orbit : KeplerOrbit
        Spacecraft orbit; mission time ``t`` (s) is the orbit's time.
    field : object with ``field_N(r_N, t) -> B_N`` (T)
        Geomagnetic field model; the tilted dipole by default.
    sun : SunModel
        Sun ephemeris and shadow model; its ``epoch_jd`` is the date of ``t = 0``.

    Notes
    -----
    The field model carries its own Earth-rotation angle at ``t = 0`` (``gmst0_rad``). Build the
    environment with :meth:`from_epoch` to make the Sun's date and the Earth's rotation agree;
    the plain constructor keeps whatever the given models say (the defaults, J2000 Sun and
    ``gmst0_rad = 0``, are *not* mutually consistent, which only matters when the magnetic
    field and the Sun are used together against real dates).
    """

    orbit: KeplerOrbit
    field: object = _dc_field(default_factory=TiltedDipole)
    sun: SunModel = _dc_field(default_factory=SunModel)

    def __post_init__(self):
        if not isinstance(self.orbit, KeplerOrbit):
            raise SpecError("orbit must be a KeplerOrbit", field="orbit")
        if not callable(getattr(self.field, "field_N", None)):
            raise SpecError("field model must provide field_N(r_N, t)", field="field")
        if not isinstance(self.sun, SunModel):
            raise SpecError("sun must be a SunModel", field="sun")

    @classmethod
    @checked
    def from_epoch(cls, orbit: KeplerOrbit, epoch_jd: float = JD_J2000,
                   eclipse: EclipseModel | str = EclipseModel.CONICAL,
                   igrf: bool = False) -> "Environment":
        """Environment whose Sun ephemeris and Earth rotation (field GMST) share ``epoch_jd``.

        The field is the tilted dipole, or with ``igrf=True`` the full IGRF at that date
        (:class:`attopt.environment.magnetic_field.IGRFField`, needs the optional ``ppigrf``).
        """
        sun = SunModel(epoch_jd=epoch_jd, eclipse=eclipse)     # validates both first
        gmst0 = float(gmst_rad(sun.epoch_jd))
        if igrf:
            import datetime

            from attopt.environment.magnetic_field import IGRFField
            date = datetime.datetime(2000, 1, 1, 12) + datetime.timedelta(days=sun.epoch_jd - JD_J2000)
            fld = IGRFField(epoch=date, gmst0_rad=gmst0)
        else:
            fld = TiltedDipole(gmst0_rad=gmst0)
        return cls(orbit=orbit, field=fld, sun=sun)

    @checked
    def at(self, t) -> EnvironmentSnapshot:
        """Snapshot at mission time(s) ``t`` (s, scalar or shape (n,))."""
        t = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(t)):
            raise NonFiniteError("time must be finite")
        r, v = self.orbit.state(t)
        return EnvironmentSnapshot(t=t, r_N=r, v_N=v, sun_N=self.sun.direction_N(t, r),
                                   illumination=self.sun.illumination(t, r),
                                   B_N=self.field.field_N(r, t))

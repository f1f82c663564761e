"""Star tracker: attitude quaternion or star unit vectors, with exclusion cones.

Sensor frame ``S`` (the course notes' convention): the **boresight is +y_S**; a star in direction
``O_S`` is imaged on the focal plane (focal length ``f``) at ``(u, v)`` with::

    tan(phi) = u / f,   tan(lambda) = (v / f) cos(phi),
    O_S = [-sin(phi) cos(lambda), cos(phi) cos(lambda), -sin(lambda)]

(:func:`focal_plane_to_unit`; the inverse is :func:`focal_plane_project`, a pinhole camera:
``u = -f O_x / O_y``, ``v = -f O_z / O_y``). Use ``Mounting.from_boresight(b_B,
axis_S=StarTracker.BORESIGHT_S)`` to point it.

Two outputs:

* :meth:`StarTracker.measure` -- a quaternion ``q_BN``; its error ``q_true^-1 (x) q_meas`` is a
  small rotation drawn in ``S`` with 1-sigma ``sigma_cross_rad`` about the two axes across the
  boresight and the larger ``sigma_roll_rad`` about the boresight (a tracker resolves roll from
  star positions only a FOV-radius lever arm away), plus the misalignment as a fixed bias.
* :meth:`StarTracker.observe_stars` -- the catalogue stars in the field of view, projected on the
  focal plane, with centroid noise ``sigma_centroid_m``, back-projected to unit vectors in ``B``,
  with their catalogue vectors in ``N`` (for QUEST/MEKF or star identification).

Validity: the Sun more than ``sun_exclusion_rad`` from the boresight, the Earth's limb more than
``earth_exclusion_rad`` from it, the body rate below ``max_rate_rad_s``, and at least
``min_stars`` catalogue stars brighter than ``mag_limit`` in the field of view.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section "Star
sensors" (p. 21); see docs/references.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from scipy.spatial import cKDTree

from attopt.dynamics.quaternion import dcm_to_quat, quat_rotate_to_inertial, quat_to_dcm
from attopt.environment.earth import angle_between
from attopt.environment.stars import StarCatalogue, load_default_catalogue
from attopt.errors import DimensionError, SpecError
from attopt.validate import checked
from attopt.sensors.base import (Measurement, MeasurementKind, Mounting, check_finite,
                                 check_nonneg, check_positive, prepare_inputs, rotvec_to_dcm)

__all__ = ["StarTracker", "focal_plane_project", "focal_plane_to_unit"]


@checked(positive=('focal_length_m',))
def focal_plane_to_unit(u, v, focal_length_m: float) -> np.ndarray:
    """Unit vector in ``S`` (boresight +y_S) of the star imaged at ``(u, v)`` (m) -- the notes'
    formula ``O = [-sin(phi) cos(lambda), cos(phi) cos(lambda), -sin(lambda)]``."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    phi = np.arctan(u / focal_length_m)
    lam = np.arctan(v / focal_length_m * np.cos(phi))
    return np.stack([-np.sin(phi) * np.cos(lam), np.cos(phi) * np.cos(lam), -np.sin(lam)], -1)


@checked(positive=('focal_length_m',))
def focal_plane_project(O_S, focal_length_m: float):
    """Focal-plane coordinates ``(u, v)`` (m) of unit vectors ``O_S`` (..., 3) in ``S``.

    Inverse of :func:`focal_plane_to_unit`; ``O_y > 0`` (in front of the lens) is required and a
    :class:`SpecError` is raised otherwise.
    """
    O = np.asarray(O_S, dtype=float)
    if O.shape[-1:] != (3,):
        raise DimensionError(f"O_S must have last dimension 3, got {O.shape}")
    if np.any(O[..., 1] <= 0):
        raise SpecError("direction behind the focal plane (O_y <= 0)", field="O_S")
    return -focal_length_m * O[..., 0] / O[..., 1], -focal_length_m * O[..., 2] / O[..., 1]


_TREES: dict = {}


def _bright_tree(cat: StarCatalogue, mag_limit: float) -> cKDTree:
    """k-d tree of the catalogue stars brighter than ``mag_limit`` (cached per catalogue)."""
    key = (id(cat), float(mag_limit))
    hit = _TREES.get(key)
    if hit is None or hit[0] is not cat:
        if len(_TREES) > 16:
            _TREES.clear()
        hit = (cat, cKDTree(cat.unit_N[cat.vmag <= mag_limit]))
        _TREES[key] = hit
    return hit[1]


@dataclass(frozen=True, slots=True, eq=False)
class StarTracker:
    """Star tracker model.

    Attributes
    ----------
    mounting : Mounting
        ``S`` in ``B``; boresight is ``+y_S``.
    fov_half_angle_rad : float
        Half-angle of the (circular) field of view (rad), in (0, pi/4].
    sigma_cross_rad, sigma_roll_rad : float
        1-sigma attitude noise across and about the boresight (rad); roll >= cross expected.
    sigma_centroid_m : float
        Star centroid noise on the focal plane per axis (m) for :meth:`observe_stars`.
    focal_length_m : float
        Focal length (m).
    sun_exclusion_rad, earth_exclusion_rad : float
        Minimum angle boresight-Sun and boresight-Earth limb (rad).
    max_rate_rad_s : float
        Maximum body rate magnitude for a valid solution (rad/s).
    mag_limit : float
        Faintest visual magnitude detected.
    min_stars, max_stars : int
        Stars needed for a solution; at most ``max_stars`` brightest are reported.
    rate_hz : float
        Output rate (Hz).
    catalogue : StarCatalogue
        Star catalogue of the sky (the shipped synthetic one by default).
    """

    BORESIGHT_S: ClassVar[tuple] = (0.0, 1.0, 0.0)

    mounting: Mounting = field(default_factory=Mounting)
    fov_half_angle_rad: float = np.deg2rad(10.0)
    sigma_cross_rad: float = np.deg2rad(5.0 / 3600)
    sigma_roll_rad: float = np.deg2rad(40.0 / 3600)
    sigma_centroid_m: float = 2.0e-6
    focal_length_m: float = 0.05
    sun_exclusion_rad: float = np.deg2rad(30.0)
    earth_exclusion_rad: float = np.deg2rad(20.0)
    max_rate_rad_s: float = np.deg2rad(2.0)
    mag_limit: float = 6.0
    min_stars: int = 3
    max_stars: int = 20
    rate_hz: float = 5.0
    catalogue: StarCatalogue = field(default_factory=load_default_catalogue)

    def __post_init__(self):
        if not isinstance(self.mounting, Mounting):
            raise SpecError("must be a Mounting", field="mounting")
        check_positive(self.fov_half_angle_rad, "fov_half_angle_rad")
        if self.fov_half_angle_rad > np.pi / 4:
            raise SpecError("field of view half-angle must be at most pi/4 rad",
                            field="fov_half_angle_rad")
        for name in ("sigma_cross_rad", "sigma_roll_rad", "sigma_centroid_m",
                     "sun_exclusion_rad", "earth_exclusion_rad"):
            check_nonneg(getattr(self, name), name)
        for name in ("focal_length_m", "max_rate_rad_s", "rate_hz"):
            check_positive(getattr(self, name), name)
        if self.sun_exclusion_rad > np.pi or self.earth_exclusion_rad > np.pi:
            raise SpecError("exclusion angles must be at most pi rad", field="sun_exclusion_rad")
        if not (isinstance(self.min_stars, (int, np.integer)) and self.min_stars >= 1):
            raise SpecError("must be an integer >= 1", field="min_stars")
        if not (isinstance(self.max_stars, (int, np.integer)) and self.max_stars >= self.min_stars):
            raise SpecError("must be an integer >= min_stars", field="max_stars")
        if check_finite(self.mag_limit, "mag_limit").shape != ():
            raise SpecError("must be a scalar visual magnitude", field="mag_limit")
        if not isinstance(self.catalogue, StarCatalogue):
            raise SpecError("must be a StarCatalogue", field="catalogue")

    @property
    def boresight_B(self) -> np.ndarray:
        """Nominal boresight in ``B``."""
        return self.mounting.axis_B(self.BORESIGHT_S)

    @property
    def cov_B(self) -> np.ndarray:
        """Attitude-error covariance (rad^2) in ``B`` of :meth:`measure`."""
        A = self.mounting.A_SB
        d = np.array([self.sigma_cross_rad, self.sigma_roll_rad, self.sigma_cross_rad]) ** 2
        return A.T @ np.diag(d) @ A

    def _validity(self, q, w, env):
        """Boolean validity and the per-reason flags (arrays of the batch shape)."""
        bs_N = quat_rotate_to_inertial(q, self.boresight_B)
        sun_ok = angle_between(bs_N, env.sun_N) > self.sun_exclusion_rad
        earth_ok = (angle_between(bs_N, env.nadir_N) - env.earth_radius_rad
                    > self.earth_exclusion_rad)
        rate_ok = np.linalg.norm(w, axis=-1) <= self.max_rate_rad_s
        cat = self.catalogue
        tree = _bright_tree(cat, self.mag_limit)
        chord = 2 * np.sin(self.fov_half_angle_rad / 2) * (1 + 1e-12)
        n_in = np.asarray(tree.query_ball_point(bs_N.reshape(-1, 3), chord, return_length=True)
                          ).reshape(bs_N.shape[:-1])
        stars_ok = n_in >= self.min_stars
        flags = {"sun_ok": sun_ok, "earth_ok": earth_ok, "rate_ok": rate_ok,
                 "stars_ok": stars_ok, "n_stars_in_fov": n_in}
        return sun_ok & earth_ok & rate_ok & stars_ok, flags

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Attitude quaternion measurement at time(s) ``t_s``.

        Returns
        -------
        Measurement
            ``kind=QUATERNION``; ``value``: measured ``q_BN`` (same hemisphere as the truth);
            ``cov_B``: error covariance (rad^2, ``B``); ``aux``: the validity reasons
            (``sun_ok``, ``earth_ok``, ``rate_ok``, ``stars_ok``, ``n_stars_in_fov``).
        """
        t, q, w = prepare_inputs(t_s, q_BN, omega_B, env)
        valid, flags = self._validity(q, w, env)
        sig = np.array([self.sigma_cross_rad, self.sigma_roll_rad, self.sigma_cross_rad])
        dth_S = rng.standard_normal(q.shape[:-1] + (3,)) * sig
        A = self.mounting.A_SB
        A_meas = (A.T @ rotvec_to_dcm(dth_S) @ rotvec_to_dcm(self.mounting.misalignment_rad)
                  @ A @ quat_to_dcm(q))
        qm = dcm_to_quat(A_meas)
        qm = np.where(np.sum(qm * q, -1, keepdims=True) < 0, -qm, qm)
        cov = np.broadcast_to(self.cov_B, q.shape[:-1] + (3, 3))
        return Measurement(t=t, value=qm, valid=valid, kind=MeasurementKind.QUATERNION,
                           cov_B=cov, aux=flags)

    @checked
    def observe_stars(self, t_s: float, q_BN, omega_B, env, rng: np.random.Generator
                      ) -> Measurement:
        """Star unit vectors seen at a single time ``t_s`` (s).

        Stars within the FOV and brighter than ``mag_limit`` (at most ``max_stars``, brightest
        first) are projected onto the focal plane through the *true* (misaligned) mounting,
        perturbed by centroid noise, back-projected with the notes' formula and rotated to ``B``
        with the nominal mounting.

        Returns
        -------
        Measurement
            A batch of ``k`` unit-vector measurements (all at ``t_s``): ``u_B`` (k, 3) in ``B``,
            ``ref_N`` (k, 3) catalogue vectors in ``N``, ``sigma_rad`` (k,) per-axis angular
            1-sigma (``sigma_centroid / f`` times the RMS of the radial ``cos^2`` and tangential
            ``cos`` factors of the off-axis angle), ``valid`` (k,) (all
            False when the frame is excluded), ``aux``: ``id``, ``vmag``, ``uv_m`` (k, 2),
            ``frame_valid``.
        """
        t, q, w = prepare_inputs(t_s, q_BN, omega_B, env)
        if t.ndim != 0:
            raise DimensionError("observe_stars takes a single time")
        frame_valid, flags = self._validity(q, w, env)
        cat = self.catalogue
        A_SN = self.mounting.true_sensor_from_inertial(q)
        bs_N = A_SN[1]  # true boresight (+y_S) in N
        idx = cat.in_cone(bs_N, self.fov_half_angle_rad, self.mag_limit)[: self.max_stars]
        ref_N = cat.unit_N[idx]
        O_S = ref_N @ A_SN.T
        u, v = focal_plane_project(O_S, self.focal_length_m)
        u = u + self.sigma_centroid_m * rng.standard_normal(u.shape)
        v = v + self.sigma_centroid_m * rng.standard_normal(v.shape)
        u_B = self.mounting.to_body(focal_plane_to_unit(u, v, self.focal_length_m))
        # a centroid error d on the focal plane is an angle d cos^2(a)/f radially and d cos(a)/f
        # tangentially at off-axis angle a (pinhole: r = f tan a); the single per-axis sigma
        # of the QUEST model is their RMS, so E|error|^2 = 2 sigma^2 holds exactly
        cos_off = np.clip(O_S[:, 1], 1e-9, 1.0)
        sigma = (self.sigma_centroid_m / self.focal_length_m
                 * np.sqrt(0.5 * (cos_off**4 + cos_off**2)))
        k = len(idx)
        return Measurement(t=np.full(k, float(t)), value=u_B,
                           valid=np.full(k, bool(frame_valid)), kind=MeasurementKind.UNIT_VECTOR,
                           u_B=u_B, ref_N=ref_N, sigma_rad=sigma,
                           aux={"id": cat.ids[idx], "vmag": cat.vmag[idx],
                                "uv_m": np.stack([u, v], -1).reshape(k, 2),
                                "frame_valid": bool(frame_valid),
                                **{kk: np.asarray(vv) for kk, vv in flags.items()}})

"""GPS interferometric attitude: antenna baselines, carrier-phase differences, integer
ambiguity resolution by search, attitude from the resolved baselines (course notes, "Use of
GPS sensors for attitude determination").

For a baseline ``b`` (master to slave antenna, ``B``) and the unit line of sight ``S`` to a GPS
satellite (``N``), the path difference is ``dr = S_N^T A_BN^T b_B`` and the receiver measures
only the fractional carrier phase::

    dphi = 2 pi (dr / lambda - K) + v,   K integer (unknown),  v noise

Resolution (per baseline, by search): for the three satellites with the strongest geometry, every
integer triple ``K`` in ``|K| <= L/lambda + 1`` gives a candidate ``b_N = S3^-1 lambda (f + K)``;
candidates whose length differs from the known ``L`` by more than ``length_tol_m`` are dropped;
the others are completed with the remaining satellites (nearest integers) and re-solved by least
squares; the best candidate must beat the second best by the ``ratio_threshold`` on the residual
cost (a ratio test), else the ambiguity is declared unresolved and the sample invalid. The
attitude is the least-squares rotation between the resolved ``b_N`` and the known ``b_B``
(Wahba's problem, solved by :mod:`attopt.estimation.wahba`'s SVD method) -- at least two
non-collinear baselines are needed (three antennas).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from attopt.dynamics.quaternion import dcm_to_quat, quat_rotate_to_body, quat_to_dcm
from attopt.environment.orbit import MU_EARTH, R_EARTH
from attopt.errors import DimensionError, SpecError
from attopt.validate import checked
from attopt.sensors.base import (Measurement, MeasurementKind, check_finite, check_nonneg,
                                 check_positive, prepare_inputs, readonly)

__all__ = ["GPS_L1_WAVELENGTH_M", "GpsConstellation", "resolve_baseline", "attitude_from_baselines",
           "GpsAttitudeSensor"]

GPS_L1_WAVELENGTH_M = 299_792_458.0 / 1575.42e6   # 0.1903 m


@dataclass(frozen=True, slots=True)
class GpsConstellation:
    """Walker-delta GPS-like constellation of circular orbits (positions in ``N``, m).

    Attributes
    ----------
    n_planes, per_plane : int
        Planes and satellites per plane (6 x 4 = 24 by default).
    a_m : float
        Orbit radius (m), 26 560 km.
    i_rad : float
        Inclination (rad), 55 deg.
    phasing : int
        Walker phasing factor F.
    """

    n_planes: int = 6
    per_plane: int = 4
    a_m: float = 26_560e3
    i_rad: float = np.deg2rad(55.0)
    phasing: int = 1

    def __post_init__(self):
        for name in ("n_planes", "per_plane"):
            n = getattr(self, name)
            if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1):
                raise SpecError(f"must be an integer >= 1, got {n!r}", field=name)
        if not (isinstance(self.phasing, (int, np.integer)) and not isinstance(self.phasing, bool)
                and 0 <= self.phasing < self.n_planes):
            raise SpecError(f"Walker phasing F must be an integer in [0, n_planes), got "
                            f"{self.phasing!r}", field="phasing")
        if float(check_finite(self.a_m, "a_m")) <= R_EARTH:
            raise SpecError("orbit radius must exceed the Earth's radius", field="a_m")
        i = check_finite(self.i_rad, "i_rad")
        if i.shape != () or not 0 <= float(i) <= np.pi:
            raise SpecError("inclination must be a scalar in [0, pi] rad", field="i_rad")

    @checked
    def positions_N(self, t_s: float) -> np.ndarray:
        """Satellite positions (n, 3) in ``N`` (m) at time ``t_s`` (s)."""
        n_tot = self.n_planes * self.per_plane
        p, s = np.divmod(np.arange(n_tot), self.per_plane)
        raan = 2 * np.pi * p / self.n_planes
        u = (2 * np.pi * s / self.per_plane + 2 * np.pi * self.phasing * p / n_tot
             + np.sqrt(MU_EARTH / self.a_m**3) * float(t_s))
        ci, si = np.cos(self.i_rad), np.sin(self.i_rad)
        x = np.cos(raan) * np.cos(u) - np.sin(raan) * np.sin(u) * ci
        y = np.sin(raan) * np.cos(u) + np.cos(raan) * np.sin(u) * ci
        z = np.sin(u) * si
        return self.a_m * np.stack([x, y, z], -1)


def _wrap_cycles(x):
    return x - np.round(x)


@checked(positive=("length_m", "wavelength_m", "length_tol_m", "ratio_threshold"))
def resolve_baseline(S_N, frac_cycles, length_m: float, wavelength_m: float = GPS_L1_WAVELENGTH_M,
                     length_tol_m: float = 0.02, ratio_threshold: float = 3.0):
    """Integer ambiguity search for one baseline.

    Parameters
    ----------
    S_N : array (n, 3)
        Unit lines of sight to ``n >= 4`` satellites in ``N`` (three fix the candidates, the
        others test them; with exactly three only the length constraint discriminates).
    frac_cycles : array (n,)
        Measured phase differences in cycles, in [-0.5, 0.5).
    length_m : float
        Known baseline length (m).
    wavelength_m, length_tol_m, ratio_threshold : float
        Carrier wavelength (m); length tolerance for candidates (m); required ratio of the
        second-best to the best residual cost.

    Returns
    -------
    b_N : array (3,) or None
        Resolved baseline in ``N`` (m); None if unresolved.
    K : int array (n,) or None
        Integers with ``dr = lambda (f + K)``.
    ratio : float
        Second-best / best cost (inf when only one candidate survived).
    """
    S = check_finite(S_N, "S_N")
    f = check_finite(frac_cycles, "frac_cycles")
    if S.ndim != 2 or S.shape[1] != 3:
        raise DimensionError(f"S_N must have shape (n, 3), got {S.shape}", field="S_N")
    n = S.shape[0]
    if n < 3:
        raise SpecError("need at least three satellites per baseline", field="S_N")
    if f.shape != (n,):
        raise DimensionError(f"frac_cycles must have one phase per satellite ({n},), got "
                             f"{f.shape}", field="frac_cycles")
    if np.any(np.max(np.abs(S), axis=-1) == 0):
        raise SpecError("a line of sight has zero length", field="S_N")
    S = S / np.linalg.norm(S, axis=-1, keepdims=True)
    lam = wavelength_m
    best3 = max(itertools.combinations(range(n), 3),
                key=lambda c: abs(np.linalg.det(S[list(c)])))
    idx = np.array(best3)
    if abs(np.linalg.det(S[idx])) < 1e-9:
        raise SpecError("the lines of sight are coplanar: the baseline is not observable",
                        field="S_N")
    S3inv = np.linalg.inv(S[idx])
    kmax = int(np.ceil(length_m / lam)) + 1
    if (2 * kmax + 1) ** 3 > 10**7:
        raise SpecError(f"a {length_m:g} m baseline at {lam:g} m wavelength needs more than "
                        "10 million integer candidates", field="length_m")
    grid = np.array(list(itertools.product(range(-kmax, kmax + 1), repeat=3)), dtype=float)
    b = (lam * (f[idx] + grid)) @ S3inv.T                              # (m, 3)
    keep = np.abs(np.linalg.norm(b, axis=-1) - length_m) <= length_tol_m
    if not np.any(keep):
        return None, None, 0.0
    b, grid = b[keep], grid[keep]
    # complete with all satellites: nearest integers, then least squares with the length known
    K_all = np.round(b @ S.T / lam - f)                               # (m, n)
    dr = lam * (f + K_all)
    b_ls = np.linalg.lstsq(S, dr.T, rcond=None)[0].T                  # (m, 3)
    res = dr - b_ls @ S.T
    cost = np.sum(res**2, -1) + (np.linalg.norm(b_ls, axis=-1) - length_m) ** 2
    # identical integer vectors are the same candidate
    _, uniq = np.unique(K_all, axis=0, return_index=True)
    order = uniq[np.argsort(cost[uniq])]
    best = order[0]
    ratio = np.inf if order.size == 1 else cost[order[1]] / max(cost[best], 1e-30)
    if ratio < ratio_threshold:
        return None, None, float(ratio)
    return b_ls[best], K_all[best].astype(np.int64), float(ratio)


@checked
def attitude_from_baselines(b_B, b_N, weights=None) -> np.ndarray:
    """Least-squares attitude matrix ``A_BN`` with ``b_B ~ A_BN b_N``.

    Minimising ``sum w_j |b_B,j - A b_N,j|^2`` over rotations is Wahba's problem for the unit
    vectors with weights ``w_j |b_B,j| |b_N,j|``; it is solved by the project's SVD solver
    (:func:`attopt.estimation.wahba.solve_wahba`, ``method="svd"``).

    Parameters
    ----------
    b_B, b_N : array (m, 3)
        Baselines in ``B`` (known) and in ``N`` (resolved), ``m >= 2`` non-collinear (m).
    weights : array (m,), optional

    Returns
    -------
    array (3, 3)

    Raises
    ------
    SpecError
        Collinear baselines (rotation about them unobservable) or bad input.
    """
    from attopt.estimation.wahba import solve_wahba

    bB = check_finite(b_B, "b_B")
    bN = check_finite(b_N, "b_N")
    w = np.ones(len(bB)) if weights is None else check_nonneg(weights, "weights")
    a = w * np.linalg.norm(bB, axis=-1) * np.linalg.norm(bN, axis=-1)
    sol = solve_wahba(bB, bN, a, method="svd", normalize=True, on_invalid="flag")
    if not bool(np.all(sol.valid)):
        raise SpecError("no attitude from these baselines: " + sol.reasons(0), field="b_B")
    return quat_to_dcm(sol.q_BN)


@dataclass(frozen=True, slots=True, eq=False)
class GpsAttitudeSensor:
    """Carrier-phase GPS attitude sensor.

    Attributes
    ----------
    baselines_B : array (m, 3)
        Master-to-slave antenna baselines in ``B`` (m); ``m >= 2`` non-collinear.
    wavelength_m : float
        Carrier wavelength (m), GPS L1 by default.
    sigma_phase_rad : float
        1-sigma noise of each phase difference (rad) (multipath dominated).
    antenna_normal_B : array (3,)
        Antenna boresight in ``B``; satellites below ``elevation_mask_rad`` from the antenna
        plane, or hidden by the Earth (+100 km atmosphere), are not tracked.
    elevation_mask_rad : float
    min_satellites : int
        Tracked satellites needed (>= 4 recommended, >= 3 required).
    length_tol_m, ratio_threshold : float
        Ambiguity search parameters (see :func:`resolve_baseline`).
    constellation : GpsConstellation
    rate_hz : float
    """

    baselines_B: np.ndarray = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    wavelength_m: float = GPS_L1_WAVELENGTH_M
    sigma_phase_rad: float = 0.05
    antenna_normal_B: np.ndarray = (0.0, 0.0, -1.0)
    elevation_mask_rad: float = np.deg2rad(10.0)
    min_satellites: int = 4
    length_tol_m: float = 0.02
    ratio_threshold: float = 3.0
    constellation: GpsConstellation = field(default_factory=GpsConstellation)
    rate_hz: float = 1.0

    def __post_init__(self):
        b = check_finite(self.baselines_B, "baselines_B")
        if b.ndim != 2 or b.shape[1] != 3 or b.shape[0] < 2:
            raise SpecError("need an (m >= 2, 3) array of baselines", field="baselines_B")
        if np.linalg.matrix_rank(b, tol=1e-6) < 2:
            raise SpecError("baselines are collinear", field="baselines_B")
        object.__setattr__(self, "baselines_B", readonly(b))
        n = check_finite(self.antenna_normal_B, "antenna_normal_B")
        if n.shape != (3,) or np.linalg.norm(n) == 0:
            raise SpecError("must be a non-zero 3-vector", field="antenna_normal_B")
        object.__setattr__(self, "antenna_normal_B", readonly(n / np.linalg.norm(n)))
        check_positive(self.wavelength_m, "wavelength_m")
        check_nonneg(self.sigma_phase_rad, "sigma_phase_rad")
        check_nonneg(self.elevation_mask_rad, "elevation_mask_rad")
        if not (isinstance(self.min_satellites, (int, np.integer)) and self.min_satellites >= 3):
            raise SpecError("must be an integer >= 3", field="min_satellites")
        check_positive(self.length_tol_m, "length_tol_m")
        check_positive(self.ratio_threshold, "ratio_threshold")
        check_positive(self.rate_hz, "rate_hz")
        if not isinstance(self.constellation, GpsConstellation):
            raise SpecError("must be a GpsConstellation", field="constellation")

    @checked
    def visible_los_N(self, t_s: float, q_BN, r_N):
        """Unit lines of sight (n, 3) in ``N`` to the tracked satellites."""
        g = self.constellation.positions_N(t_s)
        r = np.asarray(r_N, dtype=float)
        d = g - r
        dist = np.linalg.norm(d, axis=-1)
        s = d / dist[:, None]
        tc = np.clip(-(d @ r) / dist**2, 0, 1)
        closest = np.linalg.norm(r + tc[:, None] * d, axis=-1)
        clear = closest > R_EARTH + 100e3
        s_B = quat_rotate_to_body(q_BN, s)
        above = s_B @ self.antenna_normal_B > np.sin(self.elevation_mask_rad)
        return s[clear & above]

    def measure(self, t_s, q_BN, omega_B, env, rng: np.random.Generator) -> Measurement:
        """Attitude from carrier phases at a single time ``t_s``.

        Returns
        -------
        Measurement
            ``kind=QUATERNION``; ``value``: ``q_BN`` estimate (same hemisphere as the truth);
            ``cov_B``: first-order attitude covariance (rad^2); ``valid``: enough satellites and
            every baseline's ambiguity resolved and the baselines' mutual angles preserved;
            ``aux``: ``K`` (m, n) resolved integers (``-1000000`` for an unresolved
            baseline), ``frac_cycles`` (m, n) measured phases (cycles), ``ratio`` (m,) of the
            ratio test, ``n_satellites``.
        """
        t, q, _ = prepare_inputs(t_s, q_BN, omega_B, env)
        if t.ndim != 0:
            raise SpecError("GpsAttitudeSensor.measure takes a single time", field="t_s")
        S = self.visible_los_N(float(t), q, env.r_N)
        n = S.shape[0]
        m = self.baselines_B.shape[0]
        nan_q = np.full(4, np.nan)
        if n < self.min_satellites:
            return Measurement(t=t, value=nan_q, valid=False, kind=MeasurementKind.QUATERNION,
                               cov_B=np.full((3, 3), np.nan), aux={"n_satellites": n})
        A_true = quat_to_dcm(q)
        lam = self.wavelength_m
        dr = (S @ A_true.T) @ self.baselines_B.T                # (n, m) path differences
        phase = dr / lam + self.sigma_phase_rad / (2 * np.pi) * rng.standard_normal(dr.shape)
        frac = _wrap_cycles(phase)
        b_N, Ks, ratios = [], [], []
        for j in range(m):
            bj, Kj, rj = resolve_baseline(S, frac[:, j], float(np.linalg.norm(self.baselines_B[j])),
                                          lam, self.length_tol_m, self.ratio_threshold)
            b_N.append(bj)
            Ks.append(Kj if Kj is not None else np.full(n, -10**6))
            ratios.append(rj)
        ok = all(b is not None for b in b_N)
        aux = {"K": np.array(Ks), "frac_cycles": frac.T, "ratio": np.array(ratios),
               "n_satellites": n}
        if not ok:
            return Measurement(t=t, value=nan_q, valid=False, kind=MeasurementKind.QUATERNION,
                               cov_B=np.full((3, 3), np.nan), aux=aux)
        b_N = np.array(b_N)
        # consistency: resolved baselines must keep their mutual angles
        G_B = self.baselines_B @ self.baselines_B.T
        consistent = np.max(np.abs(b_N @ b_N.T - G_B)) < 4 * self.length_tol_m * np.max(
            np.linalg.norm(self.baselines_B, axis=-1))
        A = attitude_from_baselines(self.baselines_B, b_N)
        qm = dcm_to_quat(A)
        if np.dot(qm, q) < 0:
            qm = -qm
        # first-order covariance: per-baseline direction error sigma_j, QUEST-like combination
        sig_r = lam * self.sigma_phase_rad / (2 * np.pi)
        P_b = sig_r**2 * np.trace(np.linalg.inv(S.T @ S)) / 3
        info = np.zeros((3, 3))
        for bB in self.baselines_B:
            L = np.linalg.norm(bB)
            u = bB / L
            info += (L**2 / max(P_b, 1e-30)) * (np.eye(3) - np.outer(u, u))
        cov = np.linalg.inv(info) if self.sigma_phase_rad > 0 else np.zeros((3, 3))
        return Measurement(t=t, value=qm, valid=bool(consistent), kind=MeasurementKind.QUATERNION,
                           cov_B=cov, aux=aux)

"""Star identification by direct matching, and its success statistics (course notes, "Star
sensors": unique, ambiguous, missed and wrong associations against the search radius).

Each observed star ``u_B`` is rotated into ``N`` with a first-guess attitude,
``O_N = A_BN_guess^T u_B``, and the on-board catalogue is searched within the angular radius
``epsilon``: no star -> *missed*, one star -> *unique* (correct or *wrong*, known only in
simulation), several -> *ambiguous*. A small ``epsilon`` misses stars when the first guess or
the centroids are poor; a large one makes associations ambiguous or wrong; the best ``epsilon``
maximises the unique-and-correct rate (:func:`star_id_rates` measures it by Monte Carlo).

With ``refine=True`` the notes' second step is taken: the unique associations of the first pass
correct the attitude (Wahba's problem, solved by :mod:`attopt.estimation.wahba`'s QUEST; the
associations the solution disowns -- residual above the second-pass radius and three times the
median -- are dropped and the problem re-solved), and all stars are matched again with that
attitude in a smaller radius.

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section "Star
sensors" (p. 21); see docs/references.md.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from scipy.spatial import cKDTree

from attopt.dynamics.quaternion import (check_unit_quaternion, quat_mul, quat_normalize,
                                        quat_rotate_to_inertial)
from attopt.environment.snapshot import EnvironmentSnapshot
from attopt.environment.stars import StarCatalogue
from attopt.errors import DimensionError, SpecError
from attopt.validate import checked
from attopt.sensors.base import check_nonneg, check_positive, small_rotation_quat
from attopt.sensors.star_tracker import StarTracker

__all__ = ["MatchStatus", "StarIdResult", "StarIdRates", "identify_direct", "star_id_rates"]


class MatchStatus(IntEnum):
    """Outcome of matching one observed star."""

    UNIQUE = 0
    AMBIGUOUS = 1
    MISSED = 2


@dataclass(frozen=True, slots=True, eq=False)
class StarIdResult:
    """Per-star outcome of :func:`identify_direct`.

    Attributes
    ----------
    status : int array (k,)
        :class:`MatchStatus` values.
    matched_id : int array (k,)
        Catalogue id of the unique match, -1 otherwise.
    n_candidates : int array (k,)
        Catalogue stars within the search radius.
    q_BN_refined : array (4,) or None
        The corrected attitude when refinement ran (None otherwise).
    """

    status: np.ndarray
    matched_id: np.ndarray
    n_candidates: np.ndarray
    q_BN_refined: np.ndarray | None = None


@dataclass(frozen=True, slots=True)
class StarIdRates:
    """Fractions of observed stars (sum to 1): unique and correct, unique but wrong,
    ambiguous, missed; ``n_stars`` observed in total."""

    unique_correct: float
    wrong: float
    ambiguous: float
    missed: float
    n_stars: int


@checked(positive=('search_radius_rad', 'refine_radius_rad'), skip=('u_B',))  # NaN rows = missed
def identify_direct(u_B, q_BN_guess, catalogue: StarCatalogue, search_radius_rad: float,
                    refine: bool = False, refine_radius_rad: float | None = None,
                    tree: cKDTree | None = None) -> StarIdResult:
    """Direct matching of observed star directions against a catalogue.

    Parameters
    ----------
    u_B : array (k, 3)
        Observed unit vectors in ``B``; non-finite rows (invalid observations) are reported
        as missed.
    q_BN_guess : array (4,)
        First-guess attitude (scalar last).
    catalogue : StarCatalogue
        On-board catalogue (``N``).
    search_radius_rad : float
        Angular search radius ``epsilon`` (rad), > 0.
    refine : bool
        Correct the attitude from the first pass's unique matches (at least two) and match
        again.
    refine_radius_rad : float, optional
        Search radius of the second pass (rad); ``search_radius_rad / 4`` by default.
    tree : scipy.spatial.cKDTree, optional
        A k-d tree of ``catalogue.unit_N`` to reuse across calls.

    Returns
    -------
    StarIdResult
    """
    u = np.asarray(u_B, dtype=float)
    if u.ndim != 2 or u.shape[1] != 3:
        raise DimensionError(f"u_B must have shape (k, 3), got {u.shape}")
    eps = float(check_positive(search_radius_rad, "search_radius_rad"))
    if eps >= np.pi:
        raise SpecError("search radius must be below pi", field="search_radius_rad")
    q = check_unit_quaternion(q_BN_guess, field="q_BN_guess")
    tree = cKDTree(catalogue.unit_N) if tree is None else tree
    res, row = _match(u, q, catalogue, eps, tree)
    if not refine:
        return res
    uniq = res.status == MatchStatus.UNIQUE
    if np.sum(uniq) < 2:
        return res
    from attopt.estimation.wahba import solve_wahba
    r2 = eps / 4 if refine_radius_rad is None else float(
        check_positive(refine_radius_rad, "refine_radius_rad"))
    b, r = u[uniq], catalogue.unit_N[row[uniq]]
    keep = np.ones(len(b), bool)
    q2 = None
    for _ in range(3):   # solve, drop associations the solution disowns (wrong ones), re-solve
        if np.sum(keep) < 2:
            break
        sol = solve_wahba(b[keep], r[keep], method="quest", on_invalid="flag")
        if not bool(np.all(sol.valid)):
            break
        q2 = np.asarray(sol.q_BN, dtype=float)
        resid = np.arccos(np.clip(np.sum(quat_rotate_to_inertial(q2, b) * r, -1), -1, 1))
        new_keep = resid <= max(r2, 3 * np.median(resid[keep]))
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    if q2 is None:
        return res
    out, _ = _match(u, q2, catalogue, r2, tree)
    q2 = q2.copy()
    q2.setflags(write=False)
    return StarIdResult(status=out.status, matched_id=out.matched_id,
                        n_candidates=out.n_candidates, q_BN_refined=q2)


def _match(u, q, catalogue, eps, tree):
    """One matching pass; returns the result and the catalogue row of each unique match."""
    ok = np.all(np.isfinite(u), axis=-1)
    O_N = quat_rotate_to_inertial(q, np.where(ok[:, None], u, 0.0))
    hits = [h if good else [] for h, good in zip(
        tree.query_ball_point(O_N, 2 * np.sin(eps / 2)) if len(u) else [], ok)]
    n = np.array([len(h) for h in hits], dtype=np.int64)
    status = np.where(n == 0, MatchStatus.MISSED,
                      np.where(n == 1, MatchStatus.UNIQUE, MatchStatus.AMBIGUOUS)).astype(np.int64)
    row = np.array([h[0] if len(h) == 1 else -1 for h in hits], dtype=np.int64)
    mid = np.where(row >= 0, catalogue.ids[np.maximum(row, 0)] if len(row) else row, -1)
    for a in (status, mid, n):
        a.setflags(write=False)
    return StarIdResult(status=status, matched_id=mid, n_candidates=n), row


def _random_quaternions(n, rng):
    q = rng.standard_normal((n, 4))
    return quat_normalize(q)


@checked(positive=('search_radius_rad', 'refine_radius_rad', 'n_frames'))
def star_id_rates(tracker: StarTracker, search_radius_rad: float, rng: np.random.Generator,
                  n_frames: int = 200, attitude_error_rad: float = 0.0,
                  onboard: StarCatalogue | None = None, refine: bool = False,
                  refine_radius_rad: float | None = None) -> StarIdRates:
    """Monte Carlo rates of direct star identification.

    For ``n_frames`` uniformly random attitudes the tracker observes its sky
    (``tracker.catalogue`` down to ``tracker.mag_limit``, with centroid noise); the first guess
    is the truth perturbed by a random rotation with 1-sigma ``attitude_error_rad`` per axis;
    stars are matched against ``onboard`` (the tracker's own catalogue by default; a
    less complete one, e.g. ``tracker.catalogue.brighter_than(5)``, makes wrong matches
    possible because faint observed stars are absent from it); ``refine`` as in
    :func:`identify_direct`.

    Returns
    -------
    StarIdRates
    """
    if not isinstance(tracker, StarTracker):
        raise SpecError("must be a StarTracker", field="tracker")
    check_nonneg(attitude_error_rad, "attitude_error_rad")
    if not (isinstance(n_frames, (int, np.integer)) and n_frames >= 1):
        raise SpecError("must be a positive integer", field="n_frames")
    onboard = tracker.catalogue if onboard is None else onboard
    tree = cKDTree(onboard.unit_N)
    counts = np.zeros(4, dtype=np.int64)   # unique_correct, wrong, ambiguous, missed
    qs = _random_quaternions(n_frames, rng)
    for q in qs:
        bs_N = quat_rotate_to_inertial(q, tracker.boresight_B)
        env = EnvironmentSnapshot.from_vectors(0.0, 7e6 * bs_N, -bs_N)  # Sun, Earth behind
        obs = tracker.observe_stars(0.0, q, None, env, rng)
        if obs.t.size == 0 or not obs.aux["frame_valid"]:
            continue
        dq = small_rotation_quat(attitude_error_rad * rng.standard_normal(3))
        res = identify_direct(obs.u_B, quat_mul(q, dq), onboard, search_radius_rad,
                              refine=refine, refine_radius_rad=refine_radius_rad, tree=tree)
        uniq = res.status == MatchStatus.UNIQUE
        correct = uniq & (res.matched_id == obs.aux["id"])
        counts += [np.sum(correct), np.sum(uniq & ~correct),
                   np.sum(res.status == MatchStatus.AMBIGUOUS),
                   np.sum(res.status == MatchStatus.MISSED)]
    total = int(counts.sum())
    if total == 0:
        raise SpecError("no stars observed in any frame", field="tracker")
    f = counts / total
    return StarIdRates(unique_correct=float(f[0]), wrong=float(f[1]), ambiguous=float(f[2]),
                       missed=float(f[3]), n_stars=total)

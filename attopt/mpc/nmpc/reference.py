"""References an NMPC tracks: a fixed attitude, a time-varying trajectory (e.g. a slew
:class:`~attopt.mpc.slew.Solution` with its feed-forward inputs) and inertial pointing.

A reference is any object with ``sample(t, plant) -> (X_ref, U_ref)``: for times ``t`` (s, shape
(K,)) the reference state in ``plant.x_layout`` order (K, n_x) -- ``q_BN`` (scalar last),
``omega_B`` (rad/s, in B), actuator-state targets -- and the feed-forward input (K, n_u) in
``plant.u_layout`` order. Reference quaternions are only defined up to sign (the cost is sign
invariant, :mod:`attopt.mpc.nmpc.spec`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from attopt.dynamics.quaternion import (check_unit_quaternion, dcm_to_quat, quat_conj,
                                        quat_kinematics, quat_mul)
from attopt.actuators._validate import finite_array
from attopt.errors import DimensionError, SpecError

__all__ = ["AttitudeReference", "TrajectoryReference", "PointingReference"]


def _times(t):
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise SpecError("sample times must be a finite 1-D array (s)", field="t")
    return t


def _fill_actuators(X, plant, states):
    for name, v in states.items():
        if name not in plant.x_layout or name in ("q_BN", "omega_B"):
            raise SpecError(f"no actuator state '{name}' in the plant "
                            f"({', '.join(plant.x_layout.names[2:]) or 'none'})",
                            field=f"actuator_states.{name}")
        sl = plant.x_layout[name]
        n = sl.stop - sl.start
        v = np.asarray(v, dtype=float)
        if v.ndim > 1 or v.size not in (1, n):
            raise DimensionError(f"expected 1 or {n} values for block '{name}', got {v.size}",
                                 field=f"actuator_states.{name}")
        X[:, sl] = np.broadcast_to(v.ravel() if v.ndim else v, (n,))
    return X


@dataclass(frozen=True)
class AttitudeReference:
    """Regulation to a fixed attitude ``q_ref_BN`` with body rate ``omega_ref_B`` (rad/s, B;
    default 0), actuator-state targets ``actuator_states`` (block name -> value, default 0,
    weighted only if the spec weights that block) and zero feed-forward input."""

    q_ref_BN: np.ndarray
    omega_ref_B: np.ndarray = None
    actuator_states: dict = None

    def __post_init__(self):
        object.__setattr__(self, "q_ref_BN", check_unit_quaternion(self.q_ref_BN, tol=1e-6,
                                                                   field="q_ref_BN"))
        w = np.zeros(3) if self.omega_ref_B is None else np.asarray(self.omega_ref_B, float)
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise DimensionError(f"omega_ref_B must be 3 finite numbers, got {self.omega_ref_B!r}",
                                 field="omega_ref_B")
        object.__setattr__(self, "omega_ref_B", w)
        states = self.actuator_states or {}
        if not isinstance(states, dict):
            raise SpecError(f"expected a mapping state block name -> value, got {states!r}",
                            field="actuator_states")
        object.__setattr__(self, "actuator_states", {
            str(k): finite_array(v, f"actuator_states.{k}") for k, v in states.items()})

    def sample(self, t, plant):
        """``(X_ref (K, n_x), U_ref (K, n_u))`` at times ``t`` (s)."""
        t = _times(t)
        X = np.zeros((t.size, plant.n_x))
        X[:, plant.x_layout["q_BN"]] = self.q_ref_BN
        X[:, plant.x_layout["omega_B"]] = self.omega_ref_B
        return _fill_actuators(X, plant, self.actuator_states), np.zeros((t.size, plant.n_u))


@dataclass(frozen=True)
class TrajectoryReference:
    """A tabulated trajectory: node times ``t_s`` (K+1,), states ``X`` (K+1, n_x) and inputs
    ``U`` (K, n_u) held on each interval (zero-order hold), shifted by ``t0_s`` (the controller
    time at which the trajectory starts). Between nodes the attitude is the cubic Hermite
    interpolant of ``q`` with the end slopes ``qdot = 1/2 q (x) [omega_B, 0]`` (renormalised),
    the other states are interpolated linearly; inputs are taken from the interval containing
    ``t``; before the start the first state is held, after the end the last state with zero
    input."""

    t_s: np.ndarray
    X: np.ndarray
    U: np.ndarray
    t0_s: float = 0.0

    def __post_init__(self):
        t = _times(self.t_s)
        X, U = np.asarray(self.X, float), np.asarray(self.U, float)
        if t.size < 2 or np.any(np.diff(t) <= 0):
            raise SpecError("node times must be increasing, at least 2", field="t_s")
        if X.ndim != 2 or X.shape[0] != t.size:
            raise DimensionError(f"X must be ({t.size}, n_x), got {X.shape}", field="X")
        if U.ndim != 2 or U.shape[0] != t.size - 1:
            raise DimensionError(f"U must be ({t.size - 1}, n_u), got {U.shape}", field="U")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            raise SpecError("trajectory has non-finite values", field="X")
        X = X.copy()
        for k in range(1, t.size):  # one sign along the trajectory (interpolation)
            if X[k, :4] @ X[k - 1, :4] < 0:
                X[k, :4] *= -1
        for name, v in (("t_s", t), ("X", X), ("U", U)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)

    @classmethod
    def from_solution(cls, solution, t0_s: float = 0.0) -> "TrajectoryReference":
        """Track a slew :class:`~attopt.mpc.slew.Solution` (its node states and its inputs as
        feed-forward) starting at controller time ``t0_s`` (s)."""
        return cls(np.asarray(solution.t, float), solution.X, solution.U, float(t0_s))

    def sample(self, t, plant):
        """``(X_ref (K, n_x), U_ref (K, n_u))`` at times ``t`` (s, controller time)."""
        t = _times(t) - self.t0_s
        if self.X.shape[1] != plant.n_x or self.U.shape[1] != plant.n_u:
            raise DimensionError(f"trajectory has n_x={self.X.shape[1]}, n_u={self.U.shape[1]}"
                                 f"; the plant n_x={plant.n_x}, n_u={plant.n_u}", field="X")
        tn = self.t_s
        tc = np.clip(t, tn[0], tn[-1])
        i = np.clip(np.searchsorted(tn, tc, side="right") - 1, 0, tn.size - 2)
        a = ((tc - tn[i]) / (tn[i + 1] - tn[i]))[:, None]
        X = (1 - a) * self.X[i] + a * self.X[i + 1]
        h = (tn[i + 1] - tn[i])[:, None]
        iq, iw = plant.x_layout["q_BN"], plant.x_layout["omega_B"]
        q0, q1 = self.X[i, iq], self.X[i + 1, iq]
        d0 = quat_kinematics(q0, self.X[i, iw])         # q_dot at the nodes (1/s)
        d1 = quat_kinematics(q1, self.X[i + 1, iw])
        a2, a3 = a * a, a * a * a
        q = ((2 * a3 - 3 * a2 + 1) * q0 + (a3 - 2 * a2 + a) * h * d0 + (-2 * a3 + 3 * a2) * q1
             + (a3 - a2) * h * d1)
        X[:, iq] = q / np.linalg.norm(q, axis=1, keepdims=True)
        # inputs: the interval containing t (a node time belongs to the interval it starts)
        j = np.searchsorted(tn, t + 1e-9 * max(1.0, abs(tn[-1])), side="right") - 1
        U = np.where(((j >= 0) & (j < tn.size - 1))[:, None],
                     self.U[np.clip(j, 0, tn.size - 2)], 0.0)
        return X, U


@dataclass(frozen=True)
class PointingReference:
    """Point the body boresight ``boresight_B`` at an inertial direction ``target_N(t)``
    (callable: times (K,) s -> (K, 3), need not be unit), with the rotation about the
    boresight fixed by a secondary body axis ``secondary_B`` aligned as well as possible with
    ``secondary_N(t)`` (default: a fixed inertial axis, the one least aligned with the target
    at ``t = 0``). The reference rate ``omega_ref_B`` is the central difference of the
    reference attitude over ``rate_step_s``; feed-forward input zero."""

    boresight_B: np.ndarray
    target_N: Callable
    secondary_B: np.ndarray = None
    secondary_N: Callable = None
    rate_step_s: float = 1e-3

    def __post_init__(self):
        b = np.asarray(self.boresight_B, float)
        if b.shape != (3,) or not np.all(np.isfinite(b)) or np.linalg.norm(b) < 1e-12:
            raise SpecError("boresight_B must be a non-zero 3-vector", field="boresight_B")
        b = b / np.linalg.norm(b)
        object.__setattr__(self, "boresight_B", b)
        if not callable(self.target_N):
            raise SpecError("target_N must be a callable t -> (K, 3) direction in N",
                            field="target_N")
        s = self.secondary_B
        if s is None:
            s = np.eye(3)[int(np.argmin(np.abs(b)))]
        s = np.asarray(s, float)
        if s.shape != (3,) or not np.all(np.isfinite(s)) or \
                not np.linalg.norm(np.cross(b, s)) >= 1e-6:
            raise SpecError("secondary_B must be a 3-vector not parallel to the boresight",
                            field="secondary_B")
        object.__setattr__(self, "secondary_B", s / np.linalg.norm(s))
        r = self.rate_step_s
        if isinstance(r, bool) or not isinstance(r, (int, float, np.integer, np.floating)) \
                or not np.isfinite(r) or r <= 0:
            raise SpecError(f"must be a finite number > 0 (s), got {r!r}", field="rate_step_s")
        object.__setattr__(self, "rate_step_s", float(r))
        if self.secondary_N is None:
            t0 = self._target(np.zeros(1))[0]
            e = np.eye(3)[int(np.argmin(np.abs(t0)))]
            object.__setattr__(self, "secondary_N", lambda t, e=e: np.tile(e, (np.size(t), 1)))

    @classmethod
    def nadir(cls, orbit, boresight_B, along_track_B=None) -> "PointingReference":
        """Nadir pointing along a :class:`~attopt.environment.orbit.KeplerOrbit`: the boresight
        at ``-r_N/|r_N|``, the body axis ``along_track_B`` (default: least aligned with the
        boresight) towards the velocity ``v_N`` (projected)."""
        return cls(boresight_B, lambda t: -orbit.state(np.asarray(t, float))[0],
                   along_track_B, lambda t: orbit.state(np.asarray(t, float))[1])

    @classmethod
    def ground_station(cls, orbit, latitude_rad: float, longitude_rad: float, boresight_B,
                       secondary_B=None, gmst0_rad: float = 0.0,
                       altitude_m: float = 0.0) -> "PointingReference":
        """Point the boresight at a ground station (geocentric latitude/longitude, rad, on the
        spherical Earth of radius ``R_EARTH`` plus ``altitude_m``) seen from ``orbit``: the
        station's inertial position turns with the Earth, ``r_gs_N(t) = R_z(gmst0_rad +
        OMEGA_EARTH t) r_gs_ECEF``; target ``r_gs_N - r_N``, secondary axis towards the orbit
        normal (``secondary_B`` default: least aligned with the boresight)."""
        from attopt.environment.orbit import OMEGA_EARTH, R_EARTH
        lat, lon = float(latitude_rad), float(longitude_rad)
        if not (np.isfinite(lat) and np.isfinite(lon) and abs(lat) <= np.pi / 2):
            raise SpecError(f"latitude must be in [-pi/2, pi/2] rad, got {latitude_rad!r}",
                            field="latitude_rad")
        r_ecef = (R_EARTH + float(altitude_m)) * np.array(
            [np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])

        def station_N(t):
            th = gmst0_rad + OMEGA_EARTH * np.atleast_1d(np.asarray(t, float))
            c, s_ = np.cos(th), np.sin(th)
            return np.stack([c * r_ecef[0] - s_ * r_ecef[1], s_ * r_ecef[0] + c * r_ecef[1],
                             np.full_like(th, r_ecef[2])], axis=1)

        def target(t):
            return station_N(t) - orbit.state(np.atleast_1d(np.asarray(t, float)))[0]

        def normal(t):
            r, v = orbit.state(np.atleast_1d(np.asarray(t, float)))
            return np.cross(r, v)

        return cls(boresight_B, target, secondary_B, normal)

    def _target(self, t):
        v = np.asarray(self.target_N(t), float).reshape(np.size(t), 3)
        n = np.linalg.norm(v, axis=1, keepdims=True)
        if not np.all(np.isfinite(v)) or np.any(n < 1e-12):
            raise SpecError("target_N returned a zero or non-finite direction", field="target_N")
        return v / n

    def attitude(self, t) -> np.ndarray:
        """Reference ``q_BN`` (K, 4) at times ``t`` (s), one sign along ``t``."""
        t = _times(t)
        tN = self._target(t)
        sN = np.asarray(self.secondary_N(t), float).reshape(t.size, 3)
        b, s = self.boresight_B, self.secondary_B
        yb = np.cross(b, s)
        yb /= np.linalg.norm(yb)
        Tb = np.stack([b, np.cross(yb, b), yb], axis=1)  # body triad (columns)
        yn = np.cross(tN, sN)
        nrm = np.linalg.norm(yn, axis=1, keepdims=True)
        if np.any(nrm < 1e-9):
            raise SpecError("secondary_N is parallel to the target direction", field="secondary_N")
        yn /= nrm
        Tn = np.stack([tN, np.cross(yn, tN), yn], axis=2)
        A_BN = Tb[None] @ np.swapaxes(Tn, 1, 2)  # v_B = A_BN v_N
        q = dcm_to_quat(A_BN)
        for k in range(1, t.size):
            if q[k] @ q[k - 1] < 0:
                q[k] = -q[k]
        return q

    def sample(self, t, plant):
        """``(X_ref (K, n_x), U_ref (K, n_u))`` at times ``t`` (s)."""
        t = _times(t)
        h = self.rate_step_s
        q = self.attitude(t)
        qm, qp = self.attitude(t - h), self.attitude(t + h)
        qm = np.where(np.sum(qm * q, 1, keepdims=True) < 0, -qm, qm)
        qp = np.where(np.sum(qp * q, 1, keepdims=True) < 0, -qp, qp)
        qdot = (qp - qm) / (2 * h)
        w = 2 * quat_mul(quat_conj(q), qdot)[:, :3]  # qdot = 1/2 q (x) [w, 0]
        X = np.zeros((t.size, plant.n_x))
        X[:, plant.x_layout["q_BN"]] = q
        X[:, plant.x_layout["omega_B"]] = w
        return X, np.zeros((t.size, plant.n_u))

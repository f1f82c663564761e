"""The closed loop: truth, navigation, controllers, allocation, hardware, once per loop period.

Timing (one loop period ``dt_s``, the truth's control period; every rate divides ``1/dt_s``):

1. the environment at ``t_k`` (orbit, field, Sun);
2. navigation at ``t_k`` (:mod:`attopt.simulation.navigation`): perfect or sensors + MEKF;
3. every controller due at ``t_k`` (its own rate) maps the estimate to a :class:`Command`,
   held until its next call; its wall time is recorded;
4. the torque commands go through the allocator (wheels, CMGs, thrusters, magnetorquers or an
   ideal body torque) to actuator inputs; direct inputs of controllers are added;
5. the actuator hardware (:mod:`attopt.simulation.hardware`): delay, quantisation, failure,
   saturation, hold or thruster modulation, per truth sub-step;
6. the truth advances one period (:class:`~attopt.simulation.truth.TruthSimulator`).

So a command computed from the state at ``t_k`` acts on ``[t_k, t_k+1)`` (plus any hardware
delay) -- the sample-and-hold convention of Basilisk's flight-software tasks.

Fast path: where the whole loop body is closed form (perfect navigation, one mrpFeedback
holding an inertial target, wheels through the QP or pseudo-inverse allocation, plain
hardware), the periods are flown compiled in chunks by :mod:`attopt.simulation.fastpath` and
any period whose QP answer is not the pseudo-inverse goes through this Python loop; same
results to rounding, ``counters['fast_path']`` says how many periods took it (``fast_path=False``
turns it off).

Actuator failure handling: the failed actuator delivers nothing from its failure time; the
allocator is reconfigured without it ``detection_delay_s`` later (FDIR), so the remaining set
takes over (a wheel failure on a 4-wheel pyramid leaves 3 wheels, still three-axis).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from attopt.dynamics.quaternion import quat_angle, quat_error
from attopt.errors import NonFiniteError, SpecError
from attopt.simulation.controllers import Command
from attopt.simulation.hardware import HardwareChain
from attopt.simulation.truth import TruthSimulator

__all__ = ["TorqueAllocation", "ClosedLoop", "SimulationRun"]


class TorqueAllocation:
    """Body torque (N m, B) -> actuator inputs of the torque-producing set of a plant.

    ``kind``: ``"wheels"`` (:class:`~attopt.mpc.allocation.WheelAllocator` with the wheels'
    speed-dependent limits), ``"cmg"`` (:class:`~attopt.mpc.allocation.CMGAllocator` at the
    current gimbal angles), ``"thrusters"`` (:class:`~attopt.mpc.allocation.ThrusterAllocator`),
    ``"magnetorquers"`` (:class:`~attopt.mpc.allocation.MagneticAllocator` with the measured
    field), ``"body_torque"`` (ideal: clipped to the limits), or ``"pinv"`` for wheels (the
    unconstrained pseudo-inverse, Basilisk's ``rwMotorTorque``).
    """

    def __init__(self, kind: str, spec, *, dt_s: float | None = None):
        from attopt.mpc import allocation as al
        self.kind, self.spec, self.dt_s = kind, spec, dt_s
        self.active = None if not hasattr(spec, "n") else np.arange(spec.n)
        self.n_saturated = 0
        self._build(spec)
        self._al = al

    def _build(self, spec):
        from attopt.mpc import allocation as al
        if self.kind == "wheels":
            self.alloc = al.WheelAllocator(spec, dt_s=self.dt_s)
        elif self.kind == "cmg":
            self.alloc = al.CMGAllocator(spec)
        elif self.kind == "thrusters":
            self.alloc = al.ThrusterAllocator(spec)
        elif self.kind == "magnetorquers":
            self.alloc = al.MagneticAllocator(spec)
        else:
            self.alloc = None
        self.current = spec

    def remove(self, index: int):
        """Reconfigure without actuator ``index`` (of the original set)."""
        if self.kind not in ("wheels", "pinv"):
            raise SpecError(f"reconfiguration after a failure is implemented for wheels, not "
                            f"{self.kind}", field="faults")
        pos = int(np.flatnonzero(self.active == index)[0])
        spec = self.current.without(pos)
        self.active = np.delete(self.active, pos)
        self._build(spec)

    def inputs(self, torque_B, est) -> dict:
        T = np.asarray(torque_B, dtype=float)
        if self.kind == "body_torque":
            return {"tau_B": T}
        n_full = self.spec.n
        if self.kind == "pinv":
            u = -np.linalg.pinv(self.current.axes_B) @ T
            full = np.zeros(n_full)
            full[self.active] = u
            return {"tau_w": full}
        if self.kind == "wheels":
            h = est.actuator_states["h_w"][self.active]
            r = self.alloc.allocate(T, h, est.omega_B)
            full = np.zeros(n_full)
            full[self.active] = r.u
            out = {"tau_w": full}
        elif self.kind == "cmg":
            r = self.alloc.allocate(T, est.actuator_states["delta"])
            out = {"delta_dot": r.u}
        elif self.kind == "thrusters":
            r = self.alloc.allocate(T)
            out = {"F": r.u}
        else:
            B = est.field_B_T
            if B is None or not np.any(B):
                return {"m": np.zeros(self.spec.n)}
            r = self.alloc.allocate(T, B)
            out = {"m": r.u[: self.spec.n]}
        if not r.feasible:
            self.n_saturated += 1
        return out


@dataclass(frozen=True, eq=False)
class SimulationRun:
    """Time histories and counters of one closed-loop run (SI, B unless the name says N).

    ``t_s`` (m,), ``x`` (m, n_x) truth in ``plant.x_layout`` order, ``q_est_BN`` (m, 4),
    ``omega_est_B`` (m, 3), ``sigma_att_rad`` (m, 3) navigation 1-sigma, ``err_point_rad`` (m,)
    angle between B and the reference R (NaN without guidance), ``err_est_rad`` (m,) angle between
    the estimate and the truth, ``u`` (m, n_u) plant inputs averaged over each period,
    ``torque_cmd_B`` (m, 3) commanded body torque, ``controller_time_s`` name -> per-call wall
    times, ``counters`` dict, ``faults`` list of dicts (what was injected, when).
    """

    plant: object
    t_s: np.ndarray
    x: np.ndarray
    q_est_BN: np.ndarray
    omega_est_B: np.ndarray
    sigma_att_rad: np.ndarray
    err_point_rad: np.ndarray
    err_est_rad: np.ndarray
    u: np.ndarray
    torque_cmd_B: np.ndarray
    controller_time_s: dict
    counters: dict
    faults: list
    wall_time_s: float
    extra: dict = field(default_factory=dict)

    def block(self, name: str) -> np.ndarray:
        """Truth state block by name (e.g. ``run.block('h_w')``)."""
        return self.x[:, self.plant.x_layout[name]]

    def input_block(self, name: str) -> np.ndarray:
        """Plant input block by name, averaged over each recorded period (e.g. ``'tau_w'``)."""
        return self.u[:, self.plant.u_layout[name]]

    def save(self, out_dir, *, plots: bool = True, force: bool = False,
             animate: bool = False) -> dict:
        """Write the run into the folder ``out_dir``, all or nothing; returns the summary
        (:func:`attopt.simulation.run.save_run`: ``history.csv``/``.npz``, ``summary.json``,
        the PNG plots unless ``plots=False``, ``animation.mp4``/``.gif`` with ``animate``).
        An existing non-empty folder is refused unless ``force`` (:mod:`attopt.io`)."""
        from attopt.simulation.run import save_run
        return save_run(self, out_dir, plots=plots, force=force, animate=animate)


class _LazyEnvironment:
    """The environment at ``t``, evaluated on first use (most loop periods need none: the
    sensors sample slower than the loop) -- ``snapshot()`` or the field alone (``B_N``)."""

    __slots__ = ("env", "t", "full", "field", "_snap", "_B")

    def __init__(self, env, t, full, field):
        self.env, self.t, self.full, self.field = env, t, full, field
        self._snap = self._B = None

    def snapshot(self):
        if self._snap is None and self.env is not None:
            self._snap = self.env.at(self.t)
        return self._snap

    @property
    def B_N(self):
        if self._B is None and self.env is not None:
            if self._snap is not None:
                self._B = self._snap.B_N
            else:
                r_N, _ = self.env.orbit.state(self.t)
                self._B = self.env.field.field_N(r_N, self.t)
        return self._B


class ClosedLoop:
    """One closed-loop run (see the module docstring).

    Parameters
    ----------
    plant : the truth plant; x0 : its initial state (plant order, SI)
    dt_s : loop period (s); substeps : RK4 sub-steps per period (None: default step)
    controllers : list of :class:`~attopt.simulation.controllers.Controller` (their commands add)
    allocation : :class:`TorqueAllocation` or None (no torque commands)
    hardware : part name -> :class:`~attopt.simulation.hardware.ActuatorHardware`
    navigation : :class:`~attopt.simulation.navigation.TruthNavigation` or ``MEKFNavigation``
    environment : :class:`attopt.environment.snapshot.Environment` or None
    guidance : reference for the pointing error (None: no pointing error)
    failures : list of ``(part_name, index, t_s, detection_delay_s)``
    record_every : record one loop period in this many
    fast_path : fly the periods with a closed-form loop body compiled in chunks
        (:mod:`attopt.simulation.fastpath`; same results to rounding); False: all in Python
    """

    def __init__(self, plant, x0, dt_s, *, controllers, navigation, allocation=None,
                 hardware=None, environment=None, guidance=None, substeps=None, failures=(),
                 record_every: int = 1, faults_log=(), fast_path: bool = True):
        self.plant = plant
        self.x0 = np.asarray(x0, dtype=float)
        self.truth = TruthSimulator(plant, dt_s, substeps)
        self.dt_s = self.truth.dt_s
        self.controllers = list(controllers)
        self.every = []
        from attopt.scenario.loader import check_divides
        for c in self.controllers:
            check_divides(c.rate_hz, 1.0 / self.dt_s, "controller.rate_hz", "the loop rate",
                          why="")
            self.every.append(int(round((1.0 / self.dt_s) / c.rate_hz)))
        self.navigation = navigation
        self.allocation = allocation
        hw = dict(hardware or {})
        for part_name, index, tf, _ in failures:
            if part_name not in hw:
                raise SpecError(f"no actuator set '{part_name}' to fail", field="faults")
            hw[part_name].failures[int(index)] = float(tf)
        self.hardware = HardwareChain(plant, hw)
        self.environment = environment
        self.guidance = guidance
        self.failures = [tuple(f) for f in failures]
        self.record_every = max(1, int(record_every))
        self.faults_log = list(faults_log)
        self.fast_path = bool(fast_path)

    def run(self, duration_s: float, progress=None) -> SimulationRun:
        """Fly ``duration_s`` (s); ``progress(n)`` is called with the periods done (tqdm)."""
        K = int(round(duration_s / self.dt_s))
        if K < 1:
            raise SpecError("the run is shorter than one loop period", field="duration_s")
        pl = self.plant
        xl = pl.x_layout
        x = self.x0.copy()
        held = [Command() for _ in self.controllers]
        times = {c.name: [] for c in self.controllers}
        fallbacks = {c.name: 0 for c in self.controllers}
        pending = sorted(((tf + dd, part, idx) for part, idx, tf, dd in self.failures))
        rec = {k: [] for k in ("t", "x", "q", "w", "s", "u", "T")}
        from attopt.simulation.controllers import Need
        needs = Need.NONE
        for c in self.controllers:
            needs |= c.needs
        self._full_env = getattr(self.navigation, "kind", "") != "truth"
        self._field_only = bool(needs & Need.FIELD)
        n_u = pl.n_u
        wall0 = time.perf_counter()
        sub = self.truth.substeps
        fast, why = (None, "off")
        if self.fast_path:
            from attopt.simulation.fastpath import fast_path_for
            fast, why = fast_path_for(self)
        fstat = {"used": fast is not None, "reason": why, "periods": 0, "chunks": 0,
                 "rejected": 0, "segments": 0}
        # The fast path flies segments of one configuration (failed wheels, allocator set):
        # a segment ends before the next failure or reconfiguration; the periods where one
        # takes effect run in Python, then a segment of the new configuration is compiled.
        fail_times = sorted(tf for _, _, hw in self.hardware.items for tf in hw.failures.values())
        eligible = fast is not None
        k_stop = -1       # end of the current segment (periods k < k_stop); -1: none built
        next_try, backoff, probe = 0, 1, True
        nav_env = self._full_env or self._field_only
        k = 0
        while k <= K:
            if eligible and k >= k_stop and k < K and not (
                    pending and pending[0][0] <= k * self.dt_s + 1e-12):
                # a new segment from period k: no reconfiguration is due at k, failures at
                # t_k are in effect (ActuatorHardware.failed_mask), none is due before stop
                t = k * self.dt_s
                nxt = [tf for tf in fail_times if tf > t] + [p[0] for p in pending]
                stop = K if not nxt else min(K, int(np.floor(min(nxt) / self.dt_s + 1e-9)))
                if stop > k:
                    if k_stop >= 0 or k > 0:    # not the path built at t = 0 above
                        fast, _ = fast_path_for(self, t)
                        eligible = fast is not None
                    k_stop = stop
                    fstat["segments"] += eligible
                    next_try, backoff, probe = k, 1, True
            if eligible and k >= next_try and k < k_stop:
                t0w = time.perf_counter()
                m, n_try, Xf, Uf, Tf, satf, dfc = fast.run(x, k, k_stop - k, probe)
                fstat["chunks"] += 1
                if m:
                    if not np.all(np.isfinite(Xf)):
                        raise NonFiniteError(f"truth state became non-finite after t = "
                                             f"{k * self.dt_s:g} s")
                    Xb = np.vstack([x[None, :], Xf[:-1]])
                    ks = k + np.arange(m)
                    sel = np.flatnonzero(ks % self.record_every == 0)
                    rec["t"].extend((ks[sel] * self.dt_s).tolist())
                    rec["x"].extend(Xb[sel])
                    rec["q"].extend(Xb[sel][:, xl["q_BN"]])
                    rec["w"].extend(Xb[sel][:, xl["omega_B"]])
                    rec["s"].extend(np.zeros((len(sel), 3)))
                    rec["u"].extend(Uf[sel])
                    rec["T"].extend(Tf[sel])
                    fast.hw.n_saturated += int(satf.sum())
                    self.truth.max_norm_defect = max(self.truth.max_norm_defect,
                                                     float(dfc.max()))
                    fast.ctrl._t_prev = (k + m - 1) * self.dt_s
                    x = Xf[-1].copy()
                    k += m
                    fstat["periods"] += m
                    cname = self.controllers[0].name
                    times[cname].extend([(time.perf_counter() - t0w) / m] * m)
                    if progress is not None:
                        progress(m)
                if m < n_try:                   # a rejected period: through Python
                    fstat["rejected"] += 1
                    backoff = 1 if m else min(2 * backoff, 64)
                    next_try = k + backoff
                    probe = True
                else:
                    probe = False
                continue
            t = k * self.dt_s
            env_now = _LazyEnvironment(self.environment, t, self._full_env, self._field_only)
            est = self.navigation.estimate(t, x, env_now if nav_env else None)
            while pending and pending[0][0] <= t + 1e-12:
                _, part, idx = pending.pop(0)
                if self.allocation is not None and self.allocation.kind in ("wheels", "pinv"):
                    self.allocation.remove(idx)
                self.faults_log.append({"type": "reconfiguration", "actuator": part,
                                        "index": idx, "time_s": t})
            for j, c in enumerate(self.controllers):
                if k % self.every[j] == 0:
                    t0 = time.perf_counter()
                    held[j] = c.step(t, est)
                    times[c.name].append(time.perf_counter() - t0)
                    if held[j].fallback:
                        fallbacks[c.name] += 1
            T = np.zeros(3)
            cmds = {}
            any_torque = False
            for cmd in held:
                if cmd.torque_B is not None:
                    T = T + cmd.torque_B
                    any_torque = True
            if any_torque and self.allocation is not None:
                for b, v in self.allocation.inputs(T, est).items():
                    cmds[b] = cmds.get(b, 0.0) + v
            for cmd in held:
                for b, v in cmd.inputs.items():
                    cmds[b] = cmds.get(b, 0.0) + np.asarray(v, dtype=float)
            U = self.hardware.apply(cmds, t, x, self.dt_s, sub) if k < K else np.zeros((n_u, sub))
            if k % self.record_every == 0 or k == K:
                rec["t"].append(t)
                rec["x"].append(x.copy())
                rec["q"].append(est.q_BN)
                rec["w"].append(est.omega_B)
                rec["s"].append(self.navigation.sigma_att_rad())
                rec["u"].append(U.mean(axis=1))
                rec["T"].append(T)
            if k == K:
                break
            x = self.truth.advance(x, U, t)
            k += 1
            if progress is not None:
                progress(1)
        wall = time.perf_counter() - wall0
        if not np.all(np.isfinite(np.array(rec["x"]))):
            raise NonFiniteError("the closed loop produced non-finite states")
        hw_sat = {hw.name: hw.n_saturated for _, _, hw in self.hardware.items}
        counters = {"loop_periods": K, "fallbacks": fallbacks,
                    "hardware_saturated_periods": hw_sat,
                    "allocation_saturated": (0 if self.allocation is None
                                             else self.allocation.n_saturated),
                    "max_quaternion_norm_defect": self.truth.max_norm_defect,
                    "rk4_step_s": self.truth.h_s, "fast_path": fstat}
        for c in self.controllers:
            extra = getattr(c, "counters", None)
            if callable(extra):
                counters[c.name] = extra()
        nav_stats = getattr(self.navigation, "stats", {})
        X = np.array(rec["x"])
        tt = np.array(rec["t"])
        q_true = X[:, xl["q_BN"]]
        q_est = np.array(rec["q"])
        if self.guidance is not None:
            q_ref = np.array([self.guidance.at(ti)[0] for ti in tt])
            ep = quat_angle(quat_error(q_ref, q_true))
        else:
            ep = np.full(len(tt), np.nan)
        ee = quat_angle(quat_error(q_est, q_true))
        return SimulationRun(pl, tt, X, q_est,
                             np.array(rec["w"]), np.array(rec["s"]), ep,
                             ee, np.array(rec["u"]), np.array(rec["T"]),
                             {k: np.array(v) for k, v in times.items()}, counters,
                             self.faults_log, wall, {"navigation": nav_stats})

"""The result of a slew solve, its self-describing summary and :meth:`Solution.save`."""
from __future__ import annotations

import enum
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - typing only
    from attopt.mpc.slew.verify import Verification
    from attopt.problem.spec import SlewProblem

__all__ = ["Solution", "SolveOutcome", "SUMMARY_FILES"]

SUMMARY_FILES = ("summary.json", "trajectory.csv", "trajectory.npz", "inputs.csv", "inputs.npz",
                 "dense.csv", "dense.npz")
"""The data files :meth:`Solution.save` writes (plus the PNG plots unless ``plots=False``)."""

BINDING_RELATIVE_MARGIN = 1e-3
"""A constraint is reported as binding when its smallest margin is below this fraction of its
limit (or it is violated)."""


class SolveOutcome(enum.Enum):
    """What a slew solve achieved; :attr:`Solution.status` keeps the optimiser's own word
    (IPOPT's ``return_status``) as the detail.

    ``OPTIMAL``: the final stage converged to optimality and the re-integrated trajectory
    verified; ``ACCEPTABLE``: verified, but the final stage stopped at IPOPT's acceptable level
    (a looser tolerance, see ``summary['optimality']``); ``UNVERIFIED``: the optimiser converged
    but the verification (integration defect, end conditions, dense path constraints) failed;
    ``FAILED``: the optimiser did not converge.
    """

    OPTIMAL = "optimal"
    ACCEPTABLE = "acceptable"
    UNVERIFIED = "unverified"
    FAILED = "failed"


_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class Solution:
    """A solved (or failed, with ``allow_failure=True`` or on ``SolverFailed.solution``) slew.

    Attributes
    ----------
    problem : SlewProblem
        The :class:`~attopt.problem.spec.SlewProblem` solved.
    success : bool
        Solved by the optimiser *and* verified.
    status : str
        The optimiser's status of the final stage (IPOPT's ``return_status``).
    objective : float
        Objective value (s for minimum time; N^2 m^2 s for body-torque energy).
    final_time_s : float
        t_f (s).
    t : ndarray (K+1,)
        Node times (s).
    x : dict[str, ndarray]
        State block name -> node values, e.g. ``x['q_BN']`` (K+1, 4) scalar last,
        ``x['omega_B']`` (K+1, 3) rad/s in B.
    u : dict[str, ndarray]
        Input block name -> values held on each interval, e.g. ``u['tau_B']`` (K, 3) N m in B.
    verification : Verification
        :class:`~attopt.mpc.slew.verify.Verification` (dense re-integrated trajectory inside).
    stats : dict
        Solver statistics (iterations, solve_time_s, stages, multistart table, refinement,
        ``failed_stage`` of a failed solve).
    """

    problem: SlewProblem
    success: bool
    status: str
    objective: float
    final_time_s: float
    t: np.ndarray
    x: dict
    u: dict
    verification: Verification
    stats: dict = field(default_factory=dict)

    @property
    def outcome(self) -> SolveOutcome:
        """:class:`SolveOutcome` of this solve (``status`` is its detail)."""
        if self.status not in _CONVERGED:
            return SolveOutcome.FAILED
        if not self.success:
            return SolveOutcome.UNVERIFIED
        optimal = self.stats.get("optimality", {}).get("optimal", self.status == _CONVERGED[0])
        return SolveOutcome.OPTIMAL if optimal else SolveOutcome.ACCEPTABLE

    @property
    def X(self) -> np.ndarray:
        """All node states side by side, (K+1, n_x), in the plant's state layout."""
        return np.concatenate([self.x[k] for k in self.x], axis=1)

    @property
    def U(self) -> np.ndarray:
        """All inputs side by side, (K, n_u), in the plant's input layout."""
        return np.concatenate([self.u[k] for k in self.u], axis=1)

    # ------------------------------------------------------------------ summary
    def constraints(self) -> dict:
        """Every constraint checked on the dense trajectory, self-describing.

        Name -> ``{"kind", "unit", "limit", "margin", "violation", "relative_margin"}``:
        ``margin`` is the smallest distance to the bound on the dense re-integrated trajectory
        (negative = violated) in ``unit``; ``limit`` the smallest bound size over the components
        in the same unit (cone half-angle, rate limit, actuator bound); ``relative_margin`` the
        smallest of margin / bound per component -- the verification's own figure
        (:class:`~attopt.mpc.slew.verify.Verification`).
        Input and actuator-state bounds are reported per block (each in its own unit).
        """
        from attopt.mpc.slew.verify import _bound_scale
        v = self.verification
        p = self.problem
        out = {}

        def put(name, kind, unit, limit, margin, relative):
            # limit, margin and relative margin as the verification computes them (per
            # component: the relative margin is the smallest margin / bound over the axes)
            limit = float(limit) if limit is not None and np.isfinite(limit) and limit > 0 \
                else None
            margin = float(margin)
            out[name] = {"kind": kind, "unit": unit, "limit": limit, "margin": margin,
                         "violation": max(0.0, -margin), "relative_margin": float(relative)}

        def put_verified(name, kind, unit):
            put(name, kind, unit, v.limits.get(name), v.margins[name], v.relative_margins[name])

        def put_block(name, kind, unit, values, lo, hi):
            m = np.minimum(values - lo, hi - values)
            put(name, kind, unit, float(np.min(_bound_scale(lo, hi))), float(np.min(m)),
                float(np.min(m / _bound_scale(lo, hi))))

        for c in p.cones:
            key = f"{c.kind.value}:{c.name}"
            if key in v.margins:
                put_verified(key, f"{c.kind.value} cone", "rad")
        if "rate_limit" in v.margins:
            put_verified("rate_limit", "body rate per axis", "rad/s")
        if "rate_norm_limit" in v.margins:
            put_verified("rate_norm_limit", "body rate norm", "rad/s")
        plant = p.plant()
        for b in plant.u_layout.blocks:
            U = self.u.get(b.name)
            lo, hi = np.array(b.lower), np.array(b.upper)
            if U is None or U.size == 0 or not np.any(np.isfinite(lo) | np.isfinite(hi)):
                continue
            put_block(f"input:{b.name}", "input bound", b.unit, U, lo, hi)
        xs = plant.x_layout.split(np.asarray(v.x_fine))
        for b in plant.x_layout.blocks:
            if b.name in ("q_BN", "omega_B"):
                continue
            lo, hi = np.array(b.lower), np.array(b.upper)
            if not np.any(np.isfinite(lo) | np.isfinite(hi)):
                continue
            put_block(f"state:{b.name}", "actuator state bound", b.unit, xs[b.name], lo, hi)
        for c in plant.constraints:
            if c.name in v.margins:
                put_verified(c.name, "actuator path constraint", (c.unit or "").strip("()"))
        return out

    def binding_constraints(self) -> list:
        """Names of the constraints that bind (relative margin below
        :data:`BINDING_RELATIVE_MARGIN`, or violated), plus ``objective.max_final_time_s`` when a
        free final time ended at its cap."""
        names = [k for k, c in self.constraints().items()
                 if c["violation"] > 0 or (c["relative_margin"] is not None
                                           and c["relative_margin"] < BINDING_RELATIVE_MARGIN)]
        if self._at_time_cap():
            names.append("objective.max_final_time_s")
        return names

    def _at_time_cap(self) -> bool:
        cap = self.problem.objective.max_final_time_s
        return (cap is not None and self.problem.objective.final_time_s is None
                and self.final_time_s >= cap * (1 - 1e-6))

    def hint(self) -> str | None:
        """One line on the likely cause of a failed solve (None when it succeeded)."""
        if self.success:
            return None
        p, v = self.problem, self.verification
        if self._at_time_cap():
            need = [f"the eigenaxis slew takes {self.stats['eigenaxis_time_s']:.4g} s"] \
                if "eigenaxis_time_s" in self.stats else []
            rl = p.rate_limit
            if rl is not None and (rl.max_rad_s is not None or rl.max_norm_rad_s is not None):
                from attopt.dynamics.quaternion import quat_angle, quat_error
                theta = float(quat_angle(quat_error(p.initial.attitude.q_BN,
                                                    p.final.attitude.q_BN)))
                w = (rl.max_norm_rad_s if rl.max_norm_rad_s is not None
                     else float(np.linalg.norm(rl.max_rad_s)))
                need.append(f"the rate limit alone needs at least {theta / w:.4g} s")
            return (f"every candidate ended at the final-time cap objective.max_final_time_s = "
                    f"{p.objective.max_final_time_s:g} s, likely too short for the torque/rate "
                    f"limits ({'; '.join(need)}): raise the cap or relax the limits")
        worst = max(self.constraints().items(), key=lambda kv: kv[1]["violation"], default=None)
        if worst is not None and worst[1]["violation"] > 0:
            name, c = worst
            return (f"constraint '{name}' is violated by {c['violation']:.3g} {c['unit']} on "
                    "the re-integrated trajectory: more solver.intervals, or relax that limit")
        tol = v.tolerance if isinstance(v.tolerance, (int, float)) else 1e-5
        if v.final_attitude_error_rad > tol:
            return (f"the end attitude is missed by {np.degrees(v.final_attitude_error_rad):.3g}"
                    " deg: the limits may make the target unreachable in the allowed time; "
                    "try more solver.multistart or solver.max_iterations")
        return (f"the optimiser stopped with status {self.status}: try more solver.multistart "
                "or solver.max_iterations, or check the limits")

    def summary(self) -> dict:
        """The figures written to ``summary.json`` (JSON-serialisable; every key carrying a
        unit names it, or its entry has a ``unit`` field)."""
        v = self.verification
        cons = self.constraints()
        worst = {}
        for name, c in cons.items():
            key = f"{name}_{_suffix(c['unit'])}" if _suffix(c["unit"]) else name
            worst[key] = c["violation"]
        rel = [max(0.0, -c["relative_margin"]) for c in cons.values()]
        s = {
            "problem": self.problem.name,
            "status": self.status,
            "outcome": self.outcome.value,
            "success": bool(self.success),
            "verified": bool(v.passed),
            "objective": float(self.objective),
            "objective_kind": self.problem.objective.kind.value,
            "objective_unit": _objective_unit(self),
            "final_time_s": float(self.final_time_s),
            "max_constraint_violation": worst,
            "max_relative_constraint_violation": max(rel, default=0.0),
            "integration_defect": float(v.integration_defect),
            "final_attitude_error_rad": float(v.final_attitude_error_rad),
            "final_rate_error_rad_s": float(v.final_rate_error_rad_s),
            "verification_tolerance": v.tolerance,
            "constraints": cons,
            "binding_constraints": self.binding_constraints(),
            "solve_time_s": float(self.stats.get("solve_time_s", float("nan"))),
            "iterations": int(self.stats.get("iterations", 0)),
            "solver": self.stats.get("solver", "ipopt"),
            "method": self.problem.solver.method.value,
            "intervals": int(self.problem.solver.intervals),
        }
        if not self.success:
            s["failed_stage"] = self.stats.get("failed_stage",
                                               "verification" if not v.passed else "optimiser")
            s["hint"] = self.hint()
        for key in ("optimality", "multistart_summary", "discretisation", "refinement",
                    "eigenaxis_time_s", "multistart", "stages", "final_time_unrefined_s"):
            if key in self.stats:
                s[key] = self.stats[key]
        return s

    # ------------------------------------------------------------------ files
    def histories(self) -> dict:
        """The time histories :meth:`save` writes, as ``{file stem: {quantity: (array, unit)}}``
        (``trajectory``: node states; ``inputs``: held inputs with interval start/end;
        ``dense``: the re-integrated trajectory of the verification)."""
        plant = self.problem.plant()
        xunit = {b.name: b.unit for b in plant.x_layout.blocks}
        uunit = {b.name: b.unit for b in plant.u_layout.blocks}
        traj = {"t": (self.t, "s")}
        traj.update({k: (a, xunit.get(k, "")) for k, a in self.x.items()})
        inputs = {"t_start": (self.t[:-1], "s"), "t_end": (self.t[1:], "s")}
        inputs.update({k: (a, uunit.get(k, "")) for k, a in self.u.items()})
        v = self.verification
        dense = {"t": (v.t_fine, "s")}
        dense.update({k: (a, xunit.get(k, ""))
                      for k, a in plant.x_layout.split(np.asarray(v.x_fine)).items()})
        return {"trajectory": traj, "inputs": inputs, "dense": dense}

    def save(self, out_dir, *, plots: bool = True, force: bool = False, animate: bool = False,
             extra: dict | None = None) -> dict:
        """Write the solution into the folder ``out_dir``, all or nothing; returns the summary.

        Files: ``summary.json`` (:meth:`summary`, updated with ``extra``), ``trajectory``,
        ``inputs`` and ``dense`` as CSV (columns named with frame and unit, e.g.
        ``omega_B_x_rad_s``) and NPZ, and the PNG plots of :mod:`attopt.plots.slew` unless
        ``plots=False`` (``animate=True`` adds ``animation.mp4``/``.gif`` when a writer
        exists). The rule for an existing folder is :mod:`attopt.io`'s: refused when not
        empty unless ``force``, then replaced atomically.
        """
        from attopt.io import atomic_output_dir
        with atomic_output_dir(out_dir, force=force) as tmp:
            return self.write_into(tmp, plots=plots, animate=animate, extra=extra)

    def write_into(self, folder, *, plots: bool = True, animate: bool = False,
                   extra: dict | None = None) -> dict:
        """Write the files of :meth:`save` into an existing (temporary) folder; returns the
        summary. Use :meth:`save` unless you manage the folder yourself."""
        from attopt.io import write_histories, write_json
        folder = Path(folder)
        for stem, cols in self.histories().items():
            write_histories(folder / stem, cols)
        summary = self.summary()
        summary.update(extra or {})
        if plots:
            from attopt.plots.slew import animate_solution, plot_solution
            files = plot_solution(self, folder)
            if animate:
                anim = animate_solution(self, folder)
                summary["animation"] = anim.name if anim is not None else None
                files.append(anim)
            summary["plots"] = sorted(f.name for f in files if f is not None)
        write_json(folder / "summary.json", summary)
        return summary


def _suffix(unit):
    from attopt.io import unit_suffix
    return unit_suffix(unit)


def _objective_unit(sol) -> str:
    from attopt.problem.spec import ObjectiveKind
    kind = sol.problem.objective.kind
    if kind is ObjectiveKind.MINIMUM_TIME:
        return "s"
    if kind is ObjectiveKind.MINIMUM_ENERGY:
        units = {b.unit for b in sol.problem.plant().u_layout.blocks}
        if units == {"N"}:          # thrusters: effort rate is the propellant mass flow
            return "kg"
        if len(units) == 1:
            u = units.pop()
            return f"({u})^2 s" if " " in u else f"{u}^2 s"
        return "sum of the actuators' integrated effort rates (mixed units)"
    return "s + weighted effort (see objective.time_weight / energy_weight)"

"""The NMPC of :mod:`attopt.mpc.nmpc` behind the loop's :class:`Controller` interface.

:class:`NMPCController` calls ``NMPC.step(t, x_est)`` (for the RTI: feedback, then the
preparation of the next step) with the navigation's full state estimate (plant order) and
commands the actuator inputs directly (``plant.u_layout`` blocks); the hardware chain still
applies delay, quantisation, failures and saturation. Its rate is the NMPC's ``1 / dt_s``.
A step whose input comes from a fallback (shifted plan or safe law) is flagged in the command
and counted by the loop; :meth:`NMPCController.counters` reports the controller's own counters
and the step statuses.
"""
from __future__ import annotations

import numpy as np

from attopt.errors import SpecError
from attopt.simulation.controllers import Command, Controller, Need

__all__ = ["NMPCController", "nmpc_controller"]


class NMPCController(Controller):
    """Adapter of an :class:`attopt.mpc.nmpc.NMPC` (see the module docstring)."""

    name = "nmpc"
    needs = Need.FULL_STATE | Need.ATTITUDE | Need.RATE | Need.ACTUATOR_STATES

    def __init__(self, nmpc):
        super().__init__(1.0 / nmpc.spec.dt_s)
        self.nmpc = nmpc
        self.statuses = {}
        self.feedback_times = []
        self.preparation_times = []

    def reset(self):
        self.nmpc.reset()
        self.statuses = {}

    def step(self, t_s, est):
        from attopt.mpc.nmpc import Fallback
        r = self.nmpc.step(t_s, est.x)
        self.statuses[r.status.value] = self.statuses.get(r.status.value, 0) + 1
        self.feedback_times.append(r.time_feedback_s)
        self.preparation_times.append(r.time_preparation_s)
        inputs = {k: np.asarray(v) for k, v in self.nmpc.plant.u_layout.split(r.u).items()}
        fb = None if r.fallback is Fallback.NONE else r.fallback.value
        return Command(inputs=inputs, detail=f"{r.status.value}: {r.detail}", fallback=fb)

    def counters(self) -> dict:
        n = self.nmpc
        ft = np.asarray(self.feedback_times)
        qb = n.qp_backend
        return {"solver": n.spec.solver.value,
                "qp_backend": None if qb is None else getattr(qb, "value", str(qb)),
                "steps": n.n_steps, "fallbacks": n.n_fallbacks, "shifted_plan": n.n_shifted,
                "safe_law": n.n_safe, "failures": n.n_failures, "statuses": dict(self.statuses),
                "feedback_time_median_s": float(np.median(ft)) if len(ft) else None,
                "feedback_time_p99_s": float(np.percentile(ft, 99)) if len(ft) else None}


def _reference(sc, guidance):
    from attopt.mpc.nmpc import AttitudeReference, PointingReference
    t = sc.model.manoeuvre.type
    if t in ("hold", "slew"):
        return AttitudeReference(sc.problem.final.attitude.q_BN)
    if t == "nadir":
        return PointingReference.nadir(sc.environment.orbit, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    raise SpecError(f"the NMPC does not fly manoeuvre '{t}'", field="manoeuvre.type")


def nmpc_controller(sc, c, guidance, backend=None) -> NMPCController:
    """The :class:`NMPCController` of a scenario's ``controller`` section ``c``."""
    from attopt.mpc.nmpc import NMPC, NMPCSpec
    spec = NMPCSpec.from_dict(c.nmpc, sc.source)
    if abs(spec.dt_s * c.rate_hz - 1) > 1e-9:
        raise SpecError(f"the NMPC runs at 1 / dt_s = {1 / spec.dt_s:g} Hz; set "
                        f"controller.rate_hz to it", field="controller.rate_hz")
    # the prediction model is the flight software's plant (flight_software section; the truth
    # plant without it): same layouts, its own inertia and actuator models
    return NMPCController(NMPC(sc.flight_plant, spec, _reference(sc, guidance),
                               backend=backend))

"""The result of one NMPC control step (:class:`NMPCStep`) and its status enums."""
from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

__all__ = ["StepStatus", "Fallback", "NMPCStep"]


class StepStatus(enum.Enum):
    """Outcome of the optimiser for one step (the applied input is always finite and within
    bounds, see :class:`Fallback`).

    SOLVED: RTI QP solved, or the converged solver met its tolerance.
    MAX_ITERATIONS: a converged solver hit its iteration cap (input from the fallback).
    QP_FAILED: the QP solver failed (infeasible, iteration cap, numerical trouble).
    NONFINITE: the model produced NaN/Inf (preparation or solution).
    SOLVER_FAILED: the NLP solver (IPOPT / sqpmethod) reported a failure.
    """

    SOLVED = "solved"
    MAX_ITERATIONS = "max_iterations"
    QP_FAILED = "qp_failed"
    NONFINITE = "nonfinite"
    SOLVER_FAILED = "solver_failed"


class Fallback(enum.Enum):
    """Where the applied input came from: NONE (this step's solution), SHIFTED_PLAN (the
    previous successful plan, shifted in time), SAFE_LAW (rate damping within the limits,
    :mod:`attopt.mpc.nmpc.fallback`)."""

    NONE = "none"
    SHIFTED_PLAN = "shifted_plan"
    SAFE_LAW = "safe_law"


@dataclass(frozen=True, slots=True, eq=False)
class NMPCStep:
    """One control step.

    Attributes
    ----------
    t_s : controller time of the step (s)
    u : input to apply, ``plant.u_layout`` order, SI, clipped to the input box
    x_pred : predicted states at the N+1 nodes (N+1, n_x) (for a fallback: the shifted plan,
        or the measured state repeated)
    u_pred : predicted inputs (N, n_u)
    status : :class:`StepStatus`; ``detail`` says more (solver message)
    fallback : :class:`Fallback`
    iterations : SQP / interior-point iterations (1 for the RTI), QP iterations not counted
    kkt_residual : KKT residual (definition in :mod:`attopt.mpc.nmpc.rti`; IPOPT/sqpmethod:
        max of their primal and dual infeasibility)
    time_preparation_s, time_feedback_s : wall time of the preparation used by this step and
        of the feedback phase (s); converged solvers report everything as feedback
    max_slack : largest keep-out slack of the plan (0 when every cone holds at the nodes)
    """

    t_s: float
    u: np.ndarray
    x_pred: np.ndarray
    u_pred: np.ndarray
    status: StepStatus
    detail: str
    fallback: Fallback
    iterations: int
    kkt_residual: float
    time_preparation_s: float
    time_feedback_s: float
    max_slack: float

    def __post_init__(self):
        for name in ("u", "x_pred", "u_pred"):
            a = getattr(self, name)
            if not (isinstance(a, np.ndarray) and a.dtype == float and not a.flags.writeable):
                a = np.array(a, dtype=float)  # own read-only copy
                a.setflags(write=False)
                object.__setattr__(self, name, a)

    @property
    def ok(self) -> bool:
        """The step's own solution was applied (no fallback)."""
        return self.fallback is Fallback.NONE

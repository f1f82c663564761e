"""The QP backend of :class:`~attopt.mpc.allocation.QPAllocator`: the exact formulation, and the
solvers that can answer it, selectable by name.

Formulation (what every backend solves; generated C must solve the same)
-----------------------------------------------------------------------
Data: effectiveness matrix ``M`` (k x n), limits ``lower <= 0 <= upper`` (n, may be infinite),
quadratic effort weights ``w > 0`` (n), linear effort weights ``c >= 0`` (n), target ``T`` (k).

Scaling (fixed at construction, from the *nominal* limits):

* ``d_i = max(|lower_i|, |upper_i|)``, replaced by 1 where it is 0 or infinite; ``D = diag(d)``;
* ``cs = 1 / max_i(w_i d_i^2 + c_i d_i)`` (objective normalised to O(1));
* variables ``z = u / d`` (so ``|z_i| <= 1`` at the nominal limits);
* bounds ``zl = max(lower / d, -1e30)``, ``zu = min(upper / d, 1e30)`` (1e30 = infinity for DAQP
  and OSQP); per-call limits are scaled by the same ``d``.

Target scaling (per call, so that any finite command can be handled): with ``m = max_j |T_j|``,
``tau = 2^(e-1)`` where ``m = f 2^e``, ``f in [0.5, 1)`` (``frexp``; so ``m / tau in [1, 2)``)
when ``m`` is outside ``(1e-150, 1e150)``, else ``tau = 1``; ``T^ = T / tau`` (exact). Stage 1 (closed form, :mod:`.geometry`) gives
``g = min(tau, min_c h(c) / c.T^)``, the effective target is ``t = g T^`` (``= T`` when
feasible) and the reported scale is ``s = g / tau``.

Main QP (stage 2), in ``z``::

    minimise    1/2 z^T P z + q^T z,      P = cs diag(w d^2),   q = cs c d
    subject to  (M D) z = t               (k equality rows)
                zl <= z <= zu             (n simple bounds)

When the command is saturated (``s < 1``) and stage 1 found the facet ``c`` the ray leaves by,
every generator with ``|c.m_i| > 1e-10 max_j |c.m_j|`` is fixed at the limit of the sign of
``c.m_i`` (``zl_i = zu_i``, an equality bound): on that facet this is implied by optimality, and
it leaves the solver a consistent problem in the free variables. Should the solver still fail
(dependent free columns), the same QP is solved once more without the fixing and with
``t = (1 - 1e-12) g T^`` (just inside the set). The answer is ``u = clip(d z, lower, upper)``,
accepted when ``|M u - t| <= tolerance * max(|t|, R)``, ``R = |(|M| d)|`` (else the
KKT-verified active-set step of :mod:`.shortcuts`, else status ``INACCURATE``); a solver
failure gives ``FALLBACK`` (clipped weighted pseudo-inverse).

Least-error problem (``Saturation.LEAST_ERROR``, or a direction that cannot be produced), stage A::

    minimise    1/2 z^T (rho (M D)^T (M D) + 1e-9 P) z - rho ((M D)^T T)^T z
    subject to  zl <= z <= zu,            rho = 1 / (R max(|T|, R)),  R = |(|M| d)|

(``R`` the range of the set; the 1e-9 effort term makes the Hessian definite), then the main
QP with ``t = M u_A`` (stage B), kept only if it does not increase the error.

Backends
--------
``"daqp"`` (default)   DAQP's own Python API (``daqp.solve``, dual active set, exact to rounding;
                       ~4 us per call on the pyramid) -- the hot path. qpsolvers adds ~10 us of
                       conversion per call, hence the direct call.
``"qpsolvers:NAME"``   any solver ``qpsolvers`` offers that is installed
                       (``qpsolvers.available_solvers``: e.g. ``qpsolvers:daqp``,
                       ``qpsolvers:osqp``); through ``qpsolvers.solve_problem``, warm-started
                       from the previous solution where the solver supports it. The generic,
                       selectable path; OSQP through it is set up on every call (~0.5 ms).

:func:`available_backends` lists the names usable on this machine. Timings side by side:
``benchmarks/bench_allocation.py``.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from attopt.errors import SpecError
from attopt.validate import checked

__all__ = ["QPOutcome", "DaqpBackend", "QpsolversBackend", "make_backend", "available_backends",
           "DEFAULT_BACKEND", "INF"]

#: bound magnitude treated as infinite by DAQP and OSQP
INF = 1e30
#: the fastest measured backend (benchmarks/bench_allocation.py)
DEFAULT_BACKEND = "daqp"


@dataclass(frozen=True, slots=True)
class QPOutcome:
    """One backend answer: ``x`` (n,) when ``ok``, else ``None``; ``detail`` says why not."""

    x: np.ndarray | None
    ok: bool
    iterations: int
    detail: str


class DaqpBackend:
    """DAQP through its own Python API (``daqp.solve``), cold-started each call (an active-set
    solve of a 4-variable problem takes a few iterations)."""

    name = "daqp"

    def __init__(self, *, eps: float = 1e-3, max_iter: int = 400):
        import daqp
        self._solve = daqp.solve
        # DAQP's tolerances are absolute in the scaled variables (|z| <= 1): tight, because the
        # answer must be exact; eps of the allocator (an ADMM tolerance) does not apply.
        self._opts = dict(primal_tol=1e-12, iter_limit=max(int(max_iter), 100))
        self._sense = {}

    def solve(self, H, f, A, b, zl, zu, fixed=None) -> QPOutcome:
        """Solve ``min 1/2 x^T H x + f^T x : A x = b, zl <= x <= zu`` (``A`` may have 0 rows);
        ``fixed`` marks bounds with ``zl = zu`` (passed as equalities)."""
        n, k = H.shape[0], A.shape[0]
        key = (n, k) if fixed is None else (n, k, fixed.tobytes())
        sense = self._sense.get(key)
        if sense is None:
            sense = np.zeros(n + k, dtype=np.int32)
            sense[n:] = 5  # equality rows
            if fixed is not None:
                sense[:n][fixed] = 5
            if len(self._sense) < 512:
                self._sense[key] = sense
        bu = np.concatenate([zu, b])
        bl = np.concatenate([zl, b])
        x, _, flag, info = self._solve(H, f, A, bu, bl, sense.copy(), **self._opts)
        it = int(info.get("iterations", 0)) if isinstance(info, dict) else 0
        if flag != 1 or not np.all(np.isfinite(x)):
            return QPOutcome(None, False, it, f"daqp exit flag {flag}")
        return QPOutcome(np.asarray(x, dtype=float), True, it, "daqp optimal")


class QpsolversBackend:
    """Any installed ``qpsolvers`` solver, through ``qpsolvers.Problem`` / ``solve_problem``."""

    def __init__(self, solver: str, *, eps: float = 1e-3, max_iter: int = 400):
        import qpsolvers
        self._qps = qpsolvers
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self._sparse = solver in qpsolvers.sparse_solvers and solver not in \
            qpsolvers.dense_solvers
        if solver == "osqp":  # polished ADMM: active-set exact
            self._opts = dict(eps_abs=min(eps, 1e-6), eps_rel=min(eps, 1e-6), polishing=True,
                              polish_refine_iter=3, max_iter=20 * int(max_iter))
        elif solver == "daqp":
            self._opts = dict(primal_tol=1e-12)
        else:
            self._opts = {}
        self._x0 = None

    def solve(self, H, f, A, b, zl, zu, fixed=None) -> QPOutcome:
        """As :meth:`DaqpBackend.solve`."""
        qps = self._qps
        P, Aeq = H, (A if A.shape[0] else None)
        if self._sparse:
            import scipy.sparse as sp
            P = sp.csc_matrix(H)
            Aeq = None if Aeq is None else sp.csc_matrix(Aeq)
        prob = qps.Problem(P, f, None, None, Aeq, b if Aeq is not None else None, zl, zu)
        x0 = self._x0 if self._x0 is not None and self._x0.shape == f.shape else None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # qpsolvers warns on every non-optimal exit
                sol = qps.solve_problem(prob, solver=self.solver, initvals=x0, **self._opts)
        except (qps.SolverError, qps.ProblemError, ValueError, ArithmeticError) as exc:
            return QPOutcome(None, False, 0, f"{self.name} raised {type(exc).__name__}: {exc}")
        info = sol.extras.get("info") if isinstance(sol.extras, dict) else None
        it = int(getattr(info, "iter", 0) or 0)
        if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
            return QPOutcome(None, False, it, f"{self.name}: no solution found")
        self._x0 = np.asarray(sol.x, dtype=float)
        return QPOutcome(self._x0.copy(), True, max(it, 1), f"{self.name} optimal")


@checked
def available_backends() -> tuple[str, ...]:
    """Backend names usable here: ``"daqp"`` (if installed) and ``"qpsolvers:<name>"`` for each
    solver in ``qpsolvers.available_solvers``."""
    names = []
    try:
        import daqp  # noqa: F401
        names.append("daqp")
    except ImportError:
        pass
    try:
        import qpsolvers
        names += [f"qpsolvers:{s}" for s in qpsolvers.available_solvers]
    except ImportError:
        pass
    return tuple(names)


@checked(positive=("eps", "max_iter"))
def make_backend(name: str, *, eps: float = 1e-3, max_iter: int = 400):
    """Backend object for ``name`` (see :func:`available_backends`); :class:`SpecError` naming
    ``backend`` if unknown or not installed. ``eps`` (> 0, dimensionless): tolerance of
    iterative backends; ``max_iter``: positive integer iteration cap."""
    if int(max_iter) != max_iter:
        raise SpecError(f"max_iter must be an integer, got {max_iter}", field="max_iter")
    avail = available_backends()
    if not isinstance(name, str) or name not in avail:
        raise SpecError(f"unknown or unavailable QP backend {name!r}; available here: "
                        f"{', '.join(avail) or 'none'}", field="backend")
    if name == "daqp":
        return DaqpBackend(eps=eps, max_iter=max_iter)
    return QpsolversBackend(name.split(":", 1)[1], eps=eps, max_iter=max_iter)

"""The receding-horizon controller :class:`NMPC` over a :class:`~attopt.dynamics.plant.Plant`.

``NMPC(plant, spec, reference).step(t_s, x) -> NMPCStep``. The RTI splits into
:meth:`NMPC.feedback` (the QP once the state is known: the input latency) and
:meth:`NMPC.prepare` (linearisation and condensing for the next step); ``step`` is feedback then
prepare. Converged solvers (Gauss-Newton SQP on the same QPs, ``sqpmethod`` exact Hessian,
IPOPT) warm-start from the shifted previous plan.

Failure handling: when a step fails (QP failure, iteration cap, non-finite model values, NLP
failure) the applied input is the previous successful plan shifted to the current time
(``Fallback.SHIFTED_PLAN``, at most ``spec.fallback.max_shifted_steps`` consecutive steps and
while the plan lasts), then the safe rate-damping law of :mod:`attopt.mpc.nmpc.fallback`
(``Fallback.SAFE_LAW``). Both are flagged in the step result and counted
(``n_fallbacks``, ``n_shifted``, ``n_safe``, ``n_failures``).
"""
from __future__ import annotations

import math
import time

import numpy as np

from attopt.errors import DimensionError, NonFiniteError, SpecError
from attopt.mpc.nmpc.fallback import SafeLaw
from attopt.mpc.nmpc.formulation import build_formulation
from attopt.mpc.nmpc.nlp import OCPNLP
from attopt.mpc.nmpc.qp import make_engine, resolve_backend
from attopt.mpc.nmpc.reference import AttitudeReference
from attopt.mpc.nmpc.result import Fallback, NMPCStep, StepStatus
from attopt.mpc.nmpc.rti import condensed_qp_function, prepare_function
from attopt.mpc.nmpc.spec import NMPCSolver, NMPCSpec

__all__ = ["NMPC"]


def _finite(a) -> bool:
    """``np.isfinite(a).all()``: a finite sum proves it (NaN and Inf propagate into the sum);
    a non-finite sum (a bad entry, or an overflow of finite ones) gets the exact check."""
    return math.isfinite(a.sum()) or bool(np.isfinite(a).all())


_F8 = np.dtype(np.float64)


class NMPC:
    """Nonlinear MPC of ``plant`` (an assembled :class:`~attopt.dynamics.plant.Plant`).

    Parameters
    ----------
    plant : the plant (state ``plant.x_layout``, input ``plant.u_layout``, SI units)
    spec : :class:`~attopt.mpc.nmpc.spec.NMPCSpec`
    reference : an object with ``sample(t, plant) -> (X_ref, U_ref)``
        (:mod:`attopt.mpc.nmpc.reference`)
    backend : QP engine of the RTI / Gauss-Newton SQP: None (``spec.qp_backend``), a
        :class:`~attopt.mpc.nmpc.spec.QPBackend`, a name registered with
        :func:`attopt.mpc.nmpc.qp.register_backend` (e.g. ``"c"``) or an engine object.

    Attributes
    ----------
    functions : name -> ``casadi.Function`` of the symbolic pieces (``F``, ``residual``,
        ``stage``, ``node``, ``stage_constraints``, ``node_constraints``, ``soft_constraints``,
        ``prepare`` -- the stacked linearisation of the whole horizon --, ``condensed_qp`` --
        the condensed QP data of one preparation, :mod:`.rti` -- and ``safe_law_model``)
    formulation : the :class:`~attopt.mpc.nmpc.formulation.Formulation`
    qp_backend : the QP engine in use (:class:`~attopt.mpc.nmpc.spec.QPBackend`, AUTO
        resolved; a registered name or the engine object as given; None for IPOPT / sqpmethod)
    n_steps, n_fallbacks, n_shifted, n_safe, n_failures : counters
    """

    def __init__(self, plant, spec: NMPCSpec, reference, backend=None):
        if not isinstance(spec, NMPCSpec):
            raise SpecError("expected an NMPCSpec", field="spec")
        self.plant, self.spec = plant, spec
        self.formulation = form = build_formulation(plant, spec)
        self._safe = SafeLaw(plant, spec.fallback.rate_gain_1_s)
        self.functions = {"F": form.F, "residual": form.residual, "stage": form.stage,
                          "node": form.node, "stage_constraints": form.stage_constraints,
                          "node_constraints": form.node_constraints,
                          "soft_constraints": form.soft_constraints,
                          "safe_law_model": self._safe.function}
        self._engine = None
        self._nlp = None
        if spec.solver in (NMPCSolver.RTI, NMPCSolver.SQP_GAUSS_NEWTON):
            self._engine = make_engine(form, spec, backend)
            self.qp_backend = getattr(self._engine, "backend", None) or resolve_backend(
                spec, backend)
            cond = getattr(self._engine, "condenser", None)
            self.functions["prepare"] = cond.prepare if cond is not None else prepare_function(form)
        else:
            self.qp_backend = None
            self._nlp = OCPNLP(form, spec)
            self.functions["prepare"] = prepare_function(form)
        self.functions["condensed_qp"] = condensed_qp_function(form, self.functions["prepare"])
        self._iq = plant.x_layout["q_BN"]
        # hot-path constants, looked up once (Layout sizes are computed properties, enum
        # comparisons and bound-method look-ups cost a few hundred ns each per step)
        self._nx, self._N, self._dt = plant.n_x, spec.horizon_intervals, spec.dt_s
        self._u_lo, self._u_up = form.u_lo, form.u_up
        self._is_rti = spec.solver is NMPCSolver.RTI
        self._is_gn = spec.solver is NMPCSolver.SQP_GAUSS_NEWTON
        self._qtol = spec.quaternion_tolerance
        self._shift_ws = getattr(self._engine or self._nlp, "shift_warm_start", None)
        # row indices of the shift by one node, last row repeated (X: N+1 rows, U and S: N)
        N = self._N
        self._next_x = np.append(np.arange(1, N + 1), N)
        self._next_u = np.append(np.arange(1, N), N - 1)
        self.set_reference(reference)
        self.reset()

    # ------------------------------------------------------------------ public API
    @property
    def backend(self):
        """The QP engine (None for IPOPT / sqpmethod)."""
        return self._engine

    def set_reference(self, reference) -> None:
        """Track ``reference`` from the next step on (checked on one sample now)."""
        if not callable(getattr(reference, "sample", None)):
            raise SpecError("the reference needs a sample(t, plant) method", field="reference")
        X, U = reference.sample(np.zeros(1), self.plant)
        if X.shape != (1, self.plant.n_x) or U.shape != (1, self.plant.n_u):
            raise DimensionError("reference.sample returned the wrong shapes "
                                 f"{X.shape}, {U.shape}", field="reference")
        self.reference = reference
        self._data = None  # parameters changed: re-prepare
        # a fixed attitude (frozen dataclass) samples the same rows at every time: keep them
        self._const_params = None
        if type(reference) is AttitudeReference:
            N = self.spec.horizon_intervals
            Xr, Ur = reference.sample(np.zeros(N + 1), self.plant)
            self._const_params = np.hstack([np.zeros((N + 1, 1)), Xr, Ur])
            self._tk = self.spec.dt_s * np.arange(N + 1)

    def reset(self, X_guess=None, U_guess=None) -> None:
        """Forget the warm start, the plan and the counters; optionally give an initial guess
        ``X_guess`` (N+1, n_x), ``U_guess`` (N, n_u)."""
        N, nx, nu = self.spec.horizon_intervals, self.plant.n_x, self.plant.n_u
        self._Xbar = None if X_guess is None else self._arr(X_guess, (N + 1, nx), "X_guess")
        self._Ubar = None if U_guess is None else self._arr(U_guess, (N, nu), "U_guess")
        self._Sbar = np.zeros((N, self.formulation.n_s))
        self._t_next = None
        self._data = None
        self._prep_time = 0.0
        self._plan = None  # (t, X, U, S)
        self._consecutive = 0
        reset = getattr(self._engine or self._nlp, "reset_warm_start", None)
        if reset is not None:
            reset()
        self.n_steps = self.n_fallbacks = self.n_shifted = self.n_safe = self.n_failures = 0

    def step(self, t_s, x) -> NMPCStep:
        """One control step at time ``t_s`` (s) from the full plant state ``x``
        (``plant.x_layout`` order, SI). For the RTI: :meth:`feedback` then :meth:`prepare`."""
        res = self.feedback(t_s, x)
        self.prepare()
        return res

    def prepare(self) -> None:
        """RTI preparation for the next step (time of the last feedback + dt): linearise and
        condense at the shifted iterate. No-op for the converged solvers, or before the first
        feedback."""
        if not self._is_rti or self._t_next is None or self._Xbar is None:
            return
        t0 = time.perf_counter()
        self._data = None
        P = self._params(self._t_next)
        try:
            self._data = (self._t_next, P, self._engine.prepare(self._Xbar, self._Ubar, P))
            self._data_error = ""
        except NonFiniteError as err:
            self._data_error = str(err)
        self._prep_time = time.perf_counter() - t0

    def feedback(self, t_s, x) -> NMPCStep:
        """The input for state ``x`` at time ``t_s`` (s) (module docstring for failures)."""
        x = self._check_state(x)
        t_s = self._check_time(t_s)
        self.n_steps += 1
        if self._Xbar is None:
            self._init_guess(t_s, x)
        if self._is_rti:
            return self._rti(t_s, x)
        if self._is_gn:
            return self._gn_sqp(t_s, x)
        return self._nlp_step(t_s, x)

    # ------------------------------------------------------------------ solvers
    def _rti(self, t_s, x):
        prep_time = self._prep_time
        data = self._data
        if data is None or abs(data[0] - t_s) > 1e-9 * max(1.0, abs(t_s)):
            if data is not None and self._plan is not None:
                self._shift_to(t_s)
            self._t_next = t_s
            self.prepare()
            prep_time = self._prep_time
            data = self._data
        t0 = time.perf_counter()
        if data is None:
            return self._fail(t_s, x, StepStatus.NONFINITE, self._data_error, 1, np.inf,
                              prep_time, t0)
        x = self._align(x)
        qp = self._engine.feedback(data[2], x - self._Xbar[0])
        if not qp.ok:
            return self._fail(t_s, x, StepStatus.QP_FAILED, qp.detail, 1, qp.kkt, prep_time, t0)
        X, U = self._Xbar + qp.dX, self._Ubar + qp.dU
        if not (_finite(X) and _finite(U)):
            return self._fail(t_s, x, StepStatus.NONFINITE, "non-finite QP step", 1, qp.kkt,
                              prep_time, t0)
        return self._accept(t_s, X, U, qp.s, StepStatus.SOLVED, qp.detail, 1, qp.kkt,
                            prep_time, time.perf_counter() - t0)

    def _gn_sqp(self, t_s, x):
        spec = self.spec
        t0 = time.perf_counter()
        x = self._align(x)
        P = self._params(t_s)
        X, U = self._Xbar.copy(), self._Ubar.copy()
        kkt, detail = np.inf, ""
        for it in range(1, spec.max_iterations + 1):
            try:
                data = self._engine.prepare(X, U, P)
            except NonFiniteError as err:
                return self._fail(t_s, x, StepStatus.NONFINITE, str(err), it, kkt, 0.0, t0)
            qp = self._engine.feedback(data, x - X[0])
            if not qp.ok:
                return self._fail(t_s, x, StepStatus.QP_FAILED, qp.detail, it, qp.kkt, 0.0, t0)
            kkt, detail = qp.kkt, qp.detail
            X, U, S = X + qp.dX, U + qp.dU, qp.s
            if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
                return self._fail(t_s, x, StepStatus.NONFINITE, "non-finite SQP step", it, kkt,
                                  0.0, t0)
            step = max(float(np.max(np.abs(qp.dU), initial=0.0)),
                       float(np.max(np.abs(qp.dX), initial=0.0)))
            if kkt <= spec.tolerance or step <= spec.tolerance:
                return self._accept(t_s, X, U, S, StepStatus.SOLVED,
                                    f"converged ({detail})", it, kkt, 0.0,
                                    time.perf_counter() - t0)
        return self._fail(t_s, x, StepStatus.MAX_ITERATIONS,
                          f"{spec.max_iterations} iterations, KKT {kkt:.3g}", spec.max_iterations,
                          kkt, 0.0, t0)

    def _nlp_step(self, t_s, x):
        t0 = time.perf_counter()
        x = self._align(x)
        P = self._params(t_s)
        X, U, S, ok, status, it, kkt = self._nlp.solve(x, P, self._Xbar, self._Ubar, self._Sbar)
        if X is None or not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            return self._fail(t_s, x, StepStatus.NONFINITE if X is not None else
                              StepStatus.SOLVER_FAILED, status, it, kkt, 0.0, t0)
        if not ok and kkt <= 10 * self.spec.tolerance:  # e.g. sqpmethod's "search direction
            ok, status = True, f"{status} (KKT {kkt:.2g})"  # becomes too small" at the optimum
        if not ok:
            st = StepStatus.MAX_ITERATIONS if "max" in status.lower() else StepStatus.SOLVER_FAILED
            return self._fail(t_s, x, st, status, it, kkt, 0.0, t0)
        return self._accept(t_s, X, U, S, StepStatus.SOLVED, status, it, kkt, 0.0,
                            time.perf_counter() - t0)

    # ------------------------------------------------------------------ helpers
    def _accept(self, t_s, X, U, S, status, detail, it, kkt, tp, tf):
        u = np.minimum(np.maximum(U[0], self._u_lo), self._u_up)  # np.clip, minus its wrapper
        u.setflags(write=False)  # fresh arrays, now owned by the result and the plan
        X.setflags(write=False)
        U.setflags(write=False)
        self._plan = (t_s, X, U, S)
        self._consecutive = 0
        self._set_shifted(X, U, S, t_s)
        return NMPCStep(t_s, u, X, U, status, detail, Fallback.NONE, it, float(kkt), tp, tf,
                        float(S.max(initial=0.0)) if S.size else 0.0)

    def _set_shifted(self, X, U, S, t_s):
        shift = self._shift_ws
        if shift is not None:
            shift()
        self._Xbar = X.take(self._next_x, 0)  # = concatenate((X[1:], X[-1:])), one fresh copy
        self._Ubar = U.take(self._next_u, 0)
        self._Sbar = S.take(self._next_u, 0) if S.size else S
        self._t_next = t_s + self._dt
        self._data = None

    def _shift_to(self, t_s):
        """Shift the stored plan to the node nearest ``t_s`` (feedback at an unexpected time)."""
        tp, X, U, S = self._plan
        j = int(np.clip(round((t_s - tp) / self.spec.dt_s), 0, self.spec.horizon_intervals))
        N = self.spec.horizon_intervals
        self._Xbar = np.vstack([X[j:], np.repeat(X[-1:], j, 0)])
        self._Ubar = np.vstack([U[j:], np.repeat(U[-1:], j, 0)])[:N]

    def _fail(self, t_s, x, status, detail, it, kkt, tp, t0):
        self.n_failures += 1
        self.n_fallbacks += 1
        N, dt = self.spec.horizon_intervals, self.spec.dt_s
        plan = self._plan
        j = None
        if plan is not None and self._consecutive < self.spec.fallback.max_shifted_steps:
            j = int(round((t_s - plan[0]) / dt))
            if not (0 <= j < N):
                j = None
        if j is not None:
            _, X, U, S = plan
            u = np.clip(U[j], self.formulation.u_lo, self.formulation.u_up)
            Xp = np.vstack([X[j:], np.repeat(X[-1:], j, 0)])
            Up = np.vstack([U[j:], np.repeat(U[-1:], j, 0)])
            fb = Fallback.SHIFTED_PLAN
            self.n_shifted += 1
            self._consecutive += 1
            self._Xbar = np.vstack([Xp[1:], Xp[-1:]])
            self._Ubar = np.vstack([Up[1:], Up[-1:]])
        else:
            u = self._safe(x, t_s)
            Xp = np.repeat(x[None], N + 1, 0)
            Up = np.repeat(u[None], N, 0)
            fb = Fallback.SAFE_LAW
            self.n_safe += 1
            self._consecutive += 1
            self._Xbar = Xp.copy()
            self._Ubar = Up.copy()
        self._Sbar = np.zeros((N, self.formulation.n_s))
        self._t_next = t_s + dt
        self._data = None
        if self._nlp is not None:
            self._nlp.reset_warm_start()
        return NMPCStep(t_s, u, Xp, Up, status, detail, fb, int(it), float(kkt), tp,
                        time.perf_counter() - t0, 0.0)

    def _init_guess(self, t_s, x):
        N = self.spec.horizon_intervals
        _, Ur = self.reference.sample(t_s + self.spec.dt_s * np.arange(N), self.plant)
        self._Xbar = np.repeat(x[None], N + 1, 0)
        self._Ubar = np.clip(Ur, self.formulation.u_lo, self.formulation.u_up)

    def _params(self, t0):
        """Node parameters (N+1, n_p): ``[t_k, x_ref(t_k), u_ref(t_k)]``, ``t_k = t0 + k dt``."""
        if self._const_params is not None:
            P = self._const_params.copy()
            np.add(self._tk, t0, out=P[:, 0])
            return P
        N = self.spec.horizon_intervals
        tk = t0 + self.spec.dt_s * np.arange(N + 1)
        X, U = self.reference.sample(tk, self.plant)
        return np.hstack([tk[:, None], X, U])

    def _align(self, x):
        """Quaternion sign of ``x`` matched to the linearisation's node 0."""
        iq = self._iq
        if self._Xbar is not None and x[iq] @ self._Xbar[0, iq] < 0:
            x = x.copy()
            x[iq] = -x[iq]
        return x

    def _check_state(self, x):
        if type(x) is np.ndarray and x.dtype == _F8 and x.ndim == 1:
            x = x.copy()  # the common case: a float vector (own copy, normalised below)
        else:
            try:
                x = np.array(x, dtype=float).ravel()
            except (TypeError, ValueError):
                raise DimensionError(f"state x must be numeric, got {type(x).__name__}",
                                     field="x") from None
        if x.shape != (self._nx,):
            raise DimensionError(f"state x must have {self._nx} components "
                                 f"({', '.join(self.plant.x_layout.names)}), got {x.size}",
                                 field="x")
        if not _finite(x):
            bad = [n for n, v in self.plant.x_layout.split(x).items() if not np.all(np.isfinite(v))]
            raise NonFiniteError(f"state x has non-finite components in {', '.join(bad)}")
        iq = self._iq
        q = x[iq]
        n = math.sqrt(q @ q)  # correctly rounded, as np.sqrt
        if abs(n - 1) > self._qtol:
            raise SpecError(f"x[q_BN] has norm {n:.6g}, more than "
                            f"{self.spec.quaternion_tolerance:g} from 1", field="x.q_BN")
        x[iq] /= n
        return x

    @staticmethod
    def _check_time(t_s):
        if type(t_s) is float and math.isfinite(t_s):  # fast path; the rest checked below
            return t_s
        if isinstance(t_s, bool) or not np.isscalar(t_s) or not np.isfinite(float(t_s)):
            raise SpecError(f"t_s must be a finite number (s), got {t_s!r}", field="t_s")
        return float(t_s)

    @staticmethod
    def _arr(a, shape, name):
        a = np.array(a, dtype=float)
        if a.shape != shape:
            raise DimensionError(f"{name} must have shape {shape}, got {a.shape}", field=name)
        if not np.all(np.isfinite(a)):
            raise NonFiniteError(f"{name} is not finite")
        return a

"""QP engines of the RTI and Gauss-Newton SQP: who solves the QP of :mod:`attopt.mpc.nmpc.rti`.

An engine has ``prepare(Xbar, Ubar, P) -> data`` (no measured state needed) and
``feedback(data, dx0) -> QPStep`` (the QP once ``dx0 = x0 - xbar_0`` is known).

* :class:`DenseEngine` -- the condensed QP (:class:`~attopt.mpc.nmpc.rti.Condenser`) solved by
  DAQP, or through ``qpsolvers.solve_problem(..., 'daqp')``. With DAQP, the preparation first
  solves the QP in closed form on a guessed working set -- the previous step's, shifted by one
  stage like the iterate (cold: no input bound active, every slack at 0): the reduced KKT
  system (Cholesky when only bounds are active, LU with active rows) with ``nx + 1``
  right-hand sides gives the solution and the multipliers as affine functions of ``dx0``. The
  feedback evaluates them (one matrix-vector product) and accepts the solution only if it
  satisfies the full QP's KKT conditions -- every bound and row within 1e-12, every active
  multiplier of the right sign -- in which case it *is* the QP's unique solution (strictly
  convex QP). Otherwise DAQP solves it (``daqp.Model``, warm-started from the guessed working
  set; its set-up -- Hessian factorisation -- is done in the RTI preparation when the previous
  guess failed, else on demand; two-sided rows far from both bounds are screened out of the
  set-up and checked after the solve, re-solving with them when violated, so the result is
  the full QP's). On B2 the guess (with its working-set changes) settles 115 of the 120 QPs
  of the closed loop (``benchmarks/bench_nmpc.py`` prints the count, ``n_solver_calls``):
  all but steps where several inputs enter or leave saturation at once.
* :class:`SparseEngine` -- the uncondensed multiple-shooting QP in HPIPM's OCP ordering
  (variables ``[dx_0, du_0, s_1, dx_1, du_1, s_2, ..., dx_N]``, constraints ``[gap_0,
  lincon_0, gap_1, ...]``, the soft rows of node k+1 written in stage k through the linearised
  dynamics) solved by a CasADi ``conic`` (plugin ``hpipm`` or ``osqp``). Same QP, same
  solution up to the solver tolerance.

:func:`register_backend` adds another engine; the generated C (``QPBackend.C``, the default
where a compiler is found, :func:`resolve_backend`) is one, registered by
:mod:`attopt.codegen.nmpc_backend` when first asked for.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt.errors import NonFiniteError, SpecError
from attopt.mpc.nmpc.rti import Condenser
from attopt.mpc.nmpc.spec import NMPCSolver, QPBackend

__all__ = ["QPStep", "DenseEngine", "SparseEngine", "make_engine", "resolve_backend",
           "register_backend", "BACKENDS"]

_dposv = None  # scipy.linalg.lapack.dposv, imported with the first DenseEngine
_PRIMAL_TOL = 1e-12
"""Primal tolerance of the working-set check (bounds and rows, absolute)."""
_DUAL_TOL = 1e-12
"""Multipliers of the guessed working set must have the right sign to this tolerance."""

_EMPTY = np.zeros(0, dtype=np.intp)
MAX_FIXES = 4
"""Working-set changes tried in the feedback when the guess is refused, before DAQP (none when
the guess violates more than this many bounds and rows at once)."""

SCREEN = 0.25
"""Two-sided QP rows farther than this fraction of their range from both bounds at the
linearisation point are left out of the DAQP set-up and checked after the solve (re-solved with
them when violated): the solution is that of the full QP."""

BACKENDS: dict = {}
"""name -> factory ``(formulation, spec) -> engine`` for engines beyond :class:`QPBackend`."""


def register_backend(name: str, factory) -> None:
    """Register an engine factory under ``name`` (selected by ``NMPC(..., backend=name)``)."""
    BACKENDS[str(name)] = factory


@dataclass
class QPStep:
    """QP outcome: ``dX`` (N+1, n_x), ``dU`` (N, n_u), slacks ``s`` (N, n_s), success flag,
    solver ``detail``, ``kkt`` residual (:mod:`attopt.mpc.nmpc.rti`) and QP ``iterations``."""

    dX: np.ndarray
    dU: np.ndarray
    s: np.ndarray
    ok: bool
    detail: str
    kkt: float
    iterations: int = 0


class DenseEngine:
    """Condensed QP + dense active-set solver (``backend``: DAQP or QPSOLVERS).

    ``n_qps`` / ``n_solver_calls``: QPs of the feedback since the last reset, and how many of
    them the solver had to solve (the rest were settled by the working-set guess)."""

    def __init__(self, form, spec, backend: QPBackend = QPBackend.DAQP):
        self.form = form
        self.condenser = Condenser(form, spec.compiled)
        self.backend = backend
        self.iter_limit = int(spec.qp_max_iterations)
        if backend is QPBackend.DAQP:
            import daqp
            self._daqp = daqp.solve
        elif backend is QPBackend.QPSOLVERS:
            import qpsolvers
            self._qps = qpsolvers
        else:
            raise SpecError(f"DenseEngine takes DAQP or QPSOLVERS, not {backend}",
                            field="qp_backend")
        c = self.condenser
        m = int(c.keep.sum())
        self._cold = np.zeros(c.n_v + m, dtype=np.int32)
        self._sense = None  # warm start: DAQP working set (1 upper active, 3 lower active)
        self._model = None
        self._need_daqp = True  # the last QP was not solved by the working-set guess
        self._eager = spec.solver is NMPCSolver.RTI  # converged SQP: set DAQP up on a miss only
        self.n_qps = self.n_solver_calls = 0  # QPs fed back, and how many reached the solver
        global _dposv
        if _dposv is None:
            from scipy.linalg.lapack import dposv as _dposv
        N, nu, ns = form.N, form.n_u, form.n_s
        keep = c.keep
        nh, ncn = N * form.n_h, N * form.n_c
        # blocks of the sense vector that shift by one stage: (start, length, per-stage size)
        kh, kc, ks = (int(keep[:nh].sum()), int(keep[nh:nh + ncn].sum()),
                      int(keep[nh + ncn:].sum()))
        o = c.n_v
        self._zero_sense = self._cold.copy()
        self._zero_sense.setflags(write=False)  # shift_warm_start copies
        self._cold_guess = self._cold.copy()
        self._cold_guess[N * nu:c.n_v] = 3  # every slack at its lower bound 0
        self._z = np.zeros(form.n_x + 1)
        self._z[0] = 1.0
        self._blocks = [(0, N * nu, nu), (N * nu, N * ns, ns), (o, kh, kh // N),
                        (o + kh, kc, kc // N), (o + kh + kc, ks, ks // N)]

    def shift_warm_start(self) -> None:
        """Shift the stored working set by one stage (the RTI shift of the iterate)."""
        s = self._sense
        if s is None:
            return
        s = s.copy()
        for start, n, per in self._blocks:
            if n and per:
                blk = s[start:start + n].copy()
                s[start:start + n - per] = blk[per:]
        self._sense = s

    def reset_warm_start(self) -> None:
        """Forget the working set (cold start next) and zero the counters."""
        self._sense = None
        self.n_qps = self.n_solver_calls = 0

    def _guess_unconstrained(self, data, s):
        """:meth:`_guess` for an empty working set: ``v = -H^-1 (g0 + Gx dx0)``."""
        rhs = np.empty((data.H.shape[0], self.form.n_x + 1), order="F")
        np.negative(data.g0, out=rhs[:, 0])
        np.negative(data.Gx, out=rhs[:, 1:])
        _, V, info = _dposv(data.H, rhs, lower=1, overwrite_a=0, overwrite_b=1)
        if info != 0:
            return None
        R = data.L @ V
        R[:, 1:] += data.E
        T = np.concatenate([V, R], axis=0)
        if not np.isfinite(T).all():
            return None
        lo = np.concatenate((data.lbv, data.lb0))
        lo -= _PRIMAL_TOL
        up = np.concatenate((data.ubv, data.ub0))
        up += _PRIMAL_TOL
        return T, lo, up, self._zero_sense, _EMPTY, _EMPTY

    def prepare(self, Xbar, Ubar, P):
        data = self.condenser.condense(Xbar, Ubar, P)  # NonFiniteError on NaN/Inf linearisations
        if not (np.isfinite(data.H).all() and np.isfinite(data.g0).all()):  # overflow
            raise NonFiniteError("the condensed QP is not finite")
        if self.backend is QPBackend.DAQP:
            data.fast = self._guess(data)
            if data.fast is None or (self._need_daqp and self._eager):  # DAQP set-up in the
                # RTI preparation (off the latency path) when the guess is unlikely to hold
                self._load(data, self._screen(data))
        return data

    # -- working-set guess: the QP solved in closed form on the shifted working set ----------
    def _guess(self, data, s=None):
        """The QP's solution on the guessed working set (that of the previous step, shifted by
        one stage; cold: every slack at 0) as an affine function of ``z = [1, dx0]``, with
        the KKT conditions of the full QP as bounds on affine functions of ``z``:
        ``T z = [v; nu_A; lam_W; L v + E dx0]`` must lie in ``[lo, up]`` (primal
        feasibility of every bound and row, signs of the multipliers of the active bounds
        ``nu_A`` and rows ``lam_W``). When it does, ``v`` satisfies the full QP's KKT
        conditions: it is the QP's (unique) solution. None when the reduced KKT system is
        singular or ill-conditioned."""
        n_v, nx = self.condenser.n_v, self.form.n_x
        if s is None:
            s = self._cold_guess if self._sense is None else self._sense
        act, low = (s & 1).astype(bool), (s & 2).astype(bool)
        ub_b = act[:n_v] & ~low[:n_v] & np.isfinite(data.ubv)
        lb_b = act[:n_v] & low[:n_v] & np.isfinite(data.lbv)
        ub_r = act[n_v:] & ~low[n_v:] & np.isfinite(data.ub0)
        lb_r = act[n_v:] & low[n_v:] & np.isfinite(data.lb0) & ~ub_r
        bnd = ub_b | lb_b
        if not (bnd.any() or ub_r.any() or lb_r.any()):  # empty working set
            return self._guess_unconstrained(data, s)
        iF, iA, iW = np.flatnonzero(~bnd), np.flatnonzero(bnd), np.flatnonzero(ub_r | lb_r)
        nF, nW, nz = iF.size, iW.size, nx + 1
        H = data.H
        vA = np.where(ub_b, data.ubv, data.lbv)[iA]
        Gz = np.empty((n_v, nz))
        Gz[:, 0], Gz[:, 1:] = data.g0, data.Gx
        HF = H[iF]
        rhs = np.empty((nF + nW, nz))
        np.negative(Gz[iF], out=rhs[:nF])
        rhs[:nF, 0] -= HF[:, iA] @ vA
        if nF + nW == 0:
            sol = lam = rhs
        elif nW == 0:
            c, sol, info = _dposv(HF[:, iF], rhs, lower=1, overwrite_a=1, overwrite_b=0)
            if info != 0:
                return None
            lam = sol[nF:]
        else:
            LW = data.L[iW]
            K = np.zeros((nF + nW, nF + nW))
            K[:nF, :nF] = HF[:, iF]
            K[nF:, :nF] = LW[:, iF]
            K[:nF, nF:] = K[nF:, :nF].T
            rhs[nF:, 0] = np.where(ub_r, data.ub0, data.lb0)[iW] - LW[:, iA] @ vA
            np.negative(data.E[iW], out=rhs[nF:, 1:])
            try:
                sol = np.linalg.solve(K, rhs)
            except np.linalg.LinAlgError:
                return None
            if not np.abs(K @ sol - rhs).max() <= 1e-9 * (1.0 + np.abs(rhs).max()):
                return None
            lam = sol[nF:]
        V = np.zeros((n_v, nz))
        V[iF] = sol[:nF]
        V[iA, 0] = vA
        nu = H[iA] @ V
        nu += Gz[iA]
        if nW:
            nu += LW[:, iA].T @ lam
        np.negative(nu, out=nu)
        R = data.L @ V
        R[:, 1:] += data.E
        T = np.concatenate([V, nu, lam, R], axis=0)
        if not np.isfinite(T).all():
            return None
        tp, td, inf = _PRIMAL_TOL, _DUAL_TOL, np.inf
        eq_b, eq_r = (data.lbv == data.ubv)[iA], (data.lb0 == data.ub0)[iW]  # either sign
        ubA, ubW = ub_b[iA], ub_r[iW]
        lo = np.concatenate([data.lbv - tp, np.where(eq_b | ~ubA, -inf, -td),
                             np.where(eq_r | ~ubW, -inf, -td), data.lb0 - tp])
        up = np.concatenate([data.ubv + tp, np.where(eq_b | ubA, inf, td),
                             np.where(eq_r | ubW, inf, td), data.ub0 + tp])
        sense = np.zeros_like(s)
        sense[:n_v][ub_b], sense[:n_v][lb_b] = 1, 3
        sense[n_v:][ub_r], sense[n_v:][lb_r] = 1, 3
        return T, lo, up, sense, iA, iW

    def _fix(self, sense, y, lo, up, iA, iW):
        """One change of a refused working set (primal active-set step): add the most
        violated bound or row on its violated side, else (primal feasible) drop the active
        bound or row whose multiplier has the wrong sign by the most. None when nothing is
        violated or ``y`` is not finite."""
        if not np.all(np.isfinite(y)):
            return None
        n_v, nA, nW = self.condenser.n_v, iA.size, iW.size
        over, under = y - up, lo - y
        v = np.maximum(over, under)
        s = sense.copy()
        d = v[n_v:n_v + nA + nW].copy()
        v[n_v:n_v + nA + nW] = -np.inf
        j = int(np.argmax(v))
        if v[j] > 0:
            s[j if j < n_v else n_v + (j - n_v - nA - nW)] = 1 if over[j] > 0 else 3
            return s
        if d.size and d.max() > 0:
            j = int(np.argmax(d))
            s[iA[j] if j < nA else n_v + iW[j - nA]] = 0
            return s
        return None

    # -- DAQP: factorisation in the preparation, only g and the bounds in the feedback --------
    def _screen(self, data):
        """Rows of the QP set up in the preparation: soft and one-sided rows always; two-sided
        rows only when, at the linearisation point, they are within SCREEN of their range from
        a bound (the others are checked after the solve, see :meth:`feedback`)."""
        c = self.condenser
        lo, up = c.lo, c.up
        width = up - lo
        near = np.minimum(data.ub0, -data.lb0) < SCREEN * width
        return np.flatnonzero(near | ~np.isfinite(width))

    def _load(self, data, rows):
        import daqp
        n_v = self.condenser.n_v
        full = self._cold if self._sense is None else self._sense
        sense = np.concatenate([full[:n_v], full[n_v + rows]]).astype(np.int32)
        L = np.ascontiguousarray(data.L[rows])
        bu = np.concatenate([data.ubv, data.ub0[rows]])
        bl = np.concatenate([data.lbv, data.lb0[rows]])
        m = daqp.Model()
        flag = m.setup(data.H, data.g0, L, bu, bl, sense)[0]
        st = m.settings
        st["primal_tol"], st["iter_limit"] = 1e-10, self.iter_limit
        m.settings = st
        self._model = (data, rows, m, sense, flag)  # the object, not id(): ids are reused

    def _solve(self, data, g, lbA, ubA):
        if self.backend is QPBackend.DAQP:
            if self._model is None or self._model[0] is not data:
                self._load(data, self._screen(data))
            it = 0
            for attempt in range(3):
                _, rows, m, sense, flag = self._model
                if flag < 0:
                    v, flag, info = np.zeros(self.condenser.n_v), flag, {}
                else:
                    m.update(f=g, bupper=np.concatenate([data.ubv, ubA[rows]]),
                             blower=np.concatenate([data.lbv, lbA[rows]]), sense=sense)
                    v, _, flag, info = m.solve()
                    it += int(info.get("iterations", 0))
                if flag >= 1:  # screened-out rows must hold, else add them and solve again
                    Lv = data.L @ v
                    bad = np.flatnonzero((Lv > ubA + 1e-9) | (Lv < lbA - 1e-9))
                    if bad.size == 0:
                        break
                    self._load(data, np.union1d(rows, bad) if attempt == 0
                               else np.arange(data.L.shape[0]))
                elif self._sense is not None:  # retry from a cold start
                    self._sense = None
                    self._load(data, rows)
                else:
                    break
            if flag >= 1:
                lam = info["lam"]
                n_v = self.condenser.n_v
                full = np.zeros(n_v + data.L.shape[0], dtype=np.int32)
                act = np.where(lam > 0, 1, np.where(lam < 0, 3, 0)).astype(np.int32)
                full[:n_v] = act[:n_v]
                full[n_v + rows] = act[n_v:]
                self._sense = full
            else:
                self._sense = None
            return v, flag >= 1, f"daqp exitflag {flag}", it
        qps = self._qps
        fin_u, fin_l = np.isfinite(ubA), np.isfinite(lbA)
        Gm = np.concatenate([data.L[fin_u], -data.L[fin_l]])
        hv = np.concatenate([ubA[fin_u], -lbA[fin_l]])
        prob = qps.Problem(data.H, g, Gm if hv.size else None, hv if hv.size else None,
                           lb=data.lbv, ub=data.ubv)
        sol = qps.solve_problem(prob, solver="daqp", iter_limit=self.iter_limit)
        ok = bool(sol.found) and sol.x is not None
        return (sol.x if ok else np.zeros(data.H.shape[0])), ok, \
            f"qpsolvers/daqp found={sol.found}", int((sol.extras or {}).get("iterations", 0) or 0)

    def feedback(self, data, dx0) -> QPStep:
        f = self.form
        N, nu, ns = f.N, f.n_u, f.n_s
        fast = getattr(data, "fast", None) if self.backend is QPBackend.DAQP else None
        v = None
        self.n_qps += 1
        if fast is not None:  # the working-set guess, accepted when it meets the KKT conditions
            T, lo, up, sense, iA, iW = fast
            z = self._z
            z[1:] = dx0
            for fix in range(MAX_FIXES + 1):
                y = T @ z
                if (y >= lo).all() and (y <= up).all():
                    v = y[:self.condenser.n_v]
                    ok, it = True, fix
                    detail = ("working set of the shifted plan (KKT verified)" if fix == 0 else
                              f"working set of the shifted plan, {fix} change(s) (KKT verified)")
                    self._sense, self._need_daqp = sense, False
                    break
                if fix == 0:  # many primal violations: a large change, straight to DAQP
                    bad = (y < lo) | (y > up)
                    n_v, nd = self.condenser.n_v, iA.size + iW.size
                    if np.count_nonzero(bad[:n_v]) + np.count_nonzero(bad[n_v + nd:]) > \
                            MAX_FIXES:
                        break
                new = self._fix(sense, y, lo, up, iA, iW) if fix < MAX_FIXES else None
                fast = None if new is None else self._guess(data, new)
                if fast is None:
                    break
                T, lo, up, sense, iA, iW = fast
        if v is None:
            self._need_daqp = True
            self.n_solver_calls += 1
            g = data.g0 + data.Gx @ dx0
            Edx = data.E @ dx0
            v, ok, detail, it = self._solve(data, g, data.lb0 - Edx, data.ub0 - Edx)
            v = np.asarray(v, float)
        if ok and not np.all(np.isfinite(v)):
            ok, detail = False, detail + " (non-finite solution)"
        dU = v[:N * nu]
        zeta = np.concatenate([dx0, dU, [1.0]])
        dX = data.G @ zeta
        NU = N * nu  # stationarity of the step variables (the slacks are absolute, not steps)
        kkt = max(float(np.max(np.abs(data.H[:NU, :NU] @ dU), initial=0.0)), data.d_max,
                  float(np.max(np.abs(dx0), initial=0.0)), data.viol)
        return QPStep(dX, dU.reshape(N, nu), v[N * nu:].reshape(N, ns), ok, detail, kkt, it)


class SparseEngine:
    """Uncondensed QP (module docstring) through a CasADi ``conic`` (HPIPM or OSQP)."""

    def __init__(self, form, spec, backend: QPBackend = QPBackend.HPIPM):
        self.form = form
        self.backend = backend
        f = form
        N, nx, nu, ns, npar = f.N, f.n_x, f.n_u, f.n_s, f.n_p
        X, U, P = ca.SX.sym("Xbar", nx, N + 1), ca.SX.sym("Ubar", nu, N), ca.SX.sym("P", npar, N + 1)
        keep_h = np.isfinite(f.h_lo) | np.isfinite(f.h_up)
        keep_c = np.isfinite(f.c_lo) | np.isfinite(f.c_up)
        ih, ic = np.flatnonzero(keep_h).tolist(), np.flatnonzero(keep_c).tolist()
        Hb, gb, lbx, ubx, ng = [], [], [], [], []
        nw_k = nx + nu + ns
        n_w = N * nw_k + nx
        st = [f.stage(X[:, k], U[:, k], P[:, k], X[:, k + 1]) for k in range(N)]
        nd = [None] + [f.node(X[:, k], P[:, k]) for k in range(1, N + 1)]
        Aall = []
        for k in range(N):
            A, B, d, r, Rx, ru, Ru, h, Hx, Hu = st[k]
            Hxx = 2 * Rx.T @ Rx if k >= 1 else ca.SX(nx, nx)
            gx = 2 * Rx.T @ r if k >= 1 else ca.SX(nx, 1)
            Hb.append(ca.diagcat(Hxx, 2 * Ru.T @ Ru, 2 * f.eps * ca.SX.eye(ns)))
            gb += [gx, 2 * Ru.T @ ru, ca.DM.ones(ns) * f.rho]
            lbx += [ca.DM.zeros(nx) - np.inf, f.u_lo - U[:, k], ca.DM.zeros(ns)]
            ubx += [ca.DM.zeros(nx) + np.inf, f.u_up - U[:, k], ca.DM.ones(ns) * np.inf]
            # gap_k over [w_k, dx_{k+1}]
            blk = []
            gap = ca.horzcat(A, B, ca.SX(nx, ns), -ca.SX.eye(nx))
            blk.append((gap, -d, -d))
            lin, llo, lup = [], [], []
            if ih:
                lin.append(ca.horzcat(Hx[ih, :], Hu[ih, :], ca.SX(len(ih), ns)))
                llo.append(f.h_lo[ih] - h[ih]), lup.append(f.h_up[ih] - h[ih])
            if k >= 1 and ic:
                _, _, c, Cx, _, _ = nd[k]
                lin.append(ca.horzcat(Cx[ic, :], ca.SX(len(ic), nu + ns)))
                llo.append(f.c_lo[ic] - c[ic]), lup.append(f.c_up[ic] - c[ic])
            if ns:
                _, _, _, _, cs, CSx = nd[k + 1]
                lin.append(ca.horzcat(CSx @ A, CSx @ B, -ca.SX.eye(ns)))
                llo.append(ca.DM.zeros(ns) - np.inf), lup.append(f.cs_up - cs - CSx @ d)
            nlin = sum(int(m.size1()) for m in lin)
            ng.append(nlin)
            Aall.append((k, gap, lin, llo, lup))
        re, Rex, c, Cx, _, _ = nd[N]
        Hb.append(2 * Rex.T @ Rex)
        gb.append(2 * Rex.T @ re)
        lbx.append(ca.DM.zeros(nx) - np.inf)
        ubx.append(ca.DM.zeros(nx) + np.inf)
        ng.append(len(ic))
        # assemble A row by row block
        rowsA, lbA, ubA = [], [], []
        for k, gap, lin, llo, lup in Aall:
            o = k * nw_k
            row = ca.horzcat(ca.SX(nx, o), gap, ca.SX(nx, n_w - o - nw_k - nx))
            rowsA.append(row)
            lbA.append(-st[k][2]), ubA.append(-st[k][2])
            for m, lo_, up_ in zip(lin, llo, lup):
                rowsA.append(ca.horzcat(ca.SX(m.size1(), o), m,
                                        ca.SX(m.size1(), n_w - o - nw_k)))
                lbA.append(lo_), ubA.append(up_)
        if ic:
            rowsA.append(ca.horzcat(ca.SX(len(ic), N * nw_k), Cx[ic, :]))
            lbA.append(f.c_lo[ic] - c[ic]), ubA.append(f.c_up[ic] - c[ic])
        Hs = ca.diagcat(*Hb)
        Asx = ca.vertcat(*rowsA)
        self._qpdata = ca.Function(
            "sparse_qp", [X, U, P],
            [Hs, ca.vertcat(*gb), Asx, ca.vertcat(*lbA), ca.vertcat(*ubA), ca.vertcat(*lbx),
             ca.vertcat(*ubx)], ["Xbar", "Ubar", "P"], ["H", "g", "A", "lba", "uba", "lbx", "ubx"])
        self.n_w, self.nw_k = n_w, nw_k
        if backend is QPBackend.HPIPM:
            opts = {"N": N, "nx": [nx] * (N + 1), "nu": [nu + ns] * N + [0], "ng": ng,
                    "print_problem": False, "error_on_fail": False,
                    "hpipm": {"iter_max": min(int(spec.qp_max_iterations), 200),
                              "res_g_max": 1e-8, "res_b_max": 1e-8, "res_d_max": 1e-8,
                              "res_m_max": 1e-8, "warm_start": 0, "mode": "balance"}}
            plugin = "hpipm"
        elif backend is QPBackend.OSQP:
            opts = {"error_on_fail": False, "warm_start_primal": True,
                    "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7,
                             "max_iter": int(spec.qp_max_iterations) * 20, "polish": True}}
            plugin = "osqp"
        else:
            raise SpecError(f"SparseEngine takes HPIPM or OSQP, not {backend}", field="qp_backend")
        self.solver = ca.conic("nmpc_qp", plugin, {"h": Hs.sparsity(), "a": Asx.sparsity()}, opts)
        self._w0 = None

    def prepare(self, Xbar, Ubar, P):
        out = self._qpdata(Xbar.T, Ubar.T, P.T)
        if not all(np.all(np.isfinite(np.asarray(o.nonzeros()))) for o in out[:3]):
            raise NonFiniteError("the model produced non-finite values in the preparation")
        lbx = np.asarray(out[5]).ravel()
        ubx = np.asarray(out[6]).ravel()
        return out[:5] + (lbx, ubx)

    def feedback(self, data, dx0) -> QPStep:
        f = self.form
        N, nx, nu, ns = f.N, f.n_x, f.n_u, f.n_s
        H, g, A, lba, uba, lbx, ubx = data
        lbx, ubx = lbx.copy(), ubx.copy()
        lbx[:nx] = ubx[:nx] = dx0
        args = dict(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        if self._w0 is not None:
            args["x0"] = self._w0
        try:
            sol = self.solver(**args)
            st = self.solver.stats()
            ok, detail = bool(st.get("success", False)), f"{self.backend.value}: " \
                f"{st.get('return_status', st.get('unified_return_status', ''))}"
        except RuntimeError as err:
            w = np.zeros(self.n_w)
            return QPStep(np.zeros((N + 1, nx)), np.zeros((N, nu)), np.zeros((N, ns)), False,
                          f"{self.backend.value}: {err}", np.inf)
        w = np.asarray(sol["x"]).ravel()
        if not np.all(np.isfinite(w)):
            ok, detail = False, detail + " (non-finite solution)"
            w = np.zeros(self.n_w)
        body = w[:N * self.nw_k].reshape(N, self.nw_k)
        dX = np.vstack([body[:, :nx], w[N * self.nw_k:][None]])
        dU = body[:, nx:nx + nu]
        s = body[:, nx + nu:]
        Hw = np.asarray(H @ ca.DM(w)).ravel()
        Hw[:nx] = 0.0
        d = np.asarray(lba).ravel()
        kkt = max(float(np.max(np.abs(Hw), initial=0.0)), float(np.max(np.abs(dx0), initial=0.0)))
        del d
        return QPStep(dX, dU, s, ok, detail, kkt, int(st.get("iter_count", 0) or 0))


_PLUGINS = {QPBackend.C: "attopt.codegen.nmpc_backend"}
"""Engines that live in a higher layer (the generated C of :mod:`attopt.codegen`), imported by
name on first use: importing the module registers its factory (:func:`register_backend`)."""


def resolve_backend(spec, backend=None) -> QPBackend | str | object:
    """The engine that ``backend`` (None: ``spec.qp_backend``) stands for: AUTO becomes C when
    ``spec.compiled`` is true and a C compiler is found, else DAQP; anything else unchanged."""
    if backend is None:
        backend = spec.qp_backend
    if isinstance(backend, str) and backend not in BACKENDS:
        try:
            backend = QPBackend(backend)
        except ValueError:
            raise SpecError(f"unknown QP backend {backend!r}: one of "
                            f"{[b.value for b in QPBackend] + sorted(BACKENDS)}",
                            field="backend") from None
    if backend is QPBackend.AUTO:
        from attopt.mpc.nmpc.compiled import have_compiler
        backend = QPBackend.C if spec.compiled and have_compiler() else QPBackend.DAQP
    return backend


def make_engine(form, spec, backend=None):
    """The engine for ``backend``: None -> ``spec.qp_backend``; a :class:`QPBackend`; a name
    registered with :func:`register_backend`; or an object with ``prepare``/``feedback``."""
    auto = (backend if backend is not None else spec.qp_backend) in (QPBackend.AUTO, "auto")
    backend = resolve_backend(spec, backend)
    if hasattr(backend, "prepare") and hasattr(backend, "feedback"):
        return backend
    if isinstance(backend, str):
        return BACKENDS[backend](form, spec)
    if backend in _PLUGINS:
        try:
            if backend.value not in BACKENDS:
                import importlib
                importlib.import_module(_PLUGINS[backend])
            return BACKENDS[backend.value](form, spec)
        except Exception as err:  # a compiler that fails to build: AUTO says so, uses DAQP
            if not auto:
                raise
            import warnings
            warnings.warn(f"qp_backend auto: the C engine could not be built ({err}); "
                          "using DAQP", RuntimeWarning, stacklevel=3)
            backend = QPBackend.DAQP
    if backend in (QPBackend.DAQP, QPBackend.QPSOLVERS):
        return DenseEngine(form, spec, backend)
    return SparseEngine(form, spec, backend)

"""Generic control allocator :class:`QPAllocator`: box-limited actuators, exact minimum effort.

Problem. Actuator commands ``u`` (n) produce ``M u`` (k = 3 body torque components, N m in B;
k = 6 with the force for thrusters). For a commanded ``T`` (k) the allocator returns

* when ``T`` is achievable: the exact minimiser of the effort
  ``1/2 u^T diag(w) u + c^T u`` subject to ``M u = T`` and ``lower <= u <= upper``
  (with no bound active and ``c = 0`` this is the weighted pseudo-inverse
  ``W^-1 M^T (M W^-1 M^T)^-1 T``);
* when it is not (:class:`Saturation`):
  ``SCALE`` (default) the direction-preserving answer ``M u = s T`` with the largest
  ``s in [0, 1]`` and, for that ``s``, the least effort; if the direction itself cannot be
  produced (``M`` rank-deficient, e.g. magnetorquers only or a singular CMG set, or an attainable
  scale of exactly 0, e.g. a zero limit on every generator that could push along ``T``) it falls
  back to ``LEAST_ERROR``. There is no other threshold: a scale of 1e-200 is kept as such.
  ``LEAST_ERROR`` the commands minimising ``|M u - T|^2`` (then, as a 1e-9 regulariser, the
  effort).

Pipeline, one module per concept:

1. :mod:`.geometry` -- the largest feasible scale along ``T`` in closed form from the facets of
   the attainable zonotope (the LP ``max s : M u = s T``, a few microseconds);
2. :mod:`.shortcuts` -- closed forms of the QP where they verifiably are its solution
   (pseudo-inverse inside the limits, KKT-verified active set, unique facet vertex);
3. :mod:`.qp` -- the QP itself (formulation written out there), solved by a backend selectable by
   name: ``"daqp"`` (default, fastest measured) or any installed ``qpsolvers`` solver
   (``"qpsolvers:osqp"``, ``"qpsolvers:daqp"``, ...).

Any finite command is handled: the target is scaled by a power of two before the geometry and
the QP (see :mod:`.qp`), and the achieved scale is reported (:attr:`AllocationResult.scale`).
Never NaN: non-finite commands are refused with :class:`NonFiniteError`; if the backend fails
the allocator returns the clipped (weighted) pseudo-inverse with status ``FALLBACK``.
"""
from __future__ import annotations

import math
import numbers
import time

import numpy as np

from attopt.errors import DimensionError, NonFiniteError, SpecError
# the unchecked versions on the hot path (arguments validated once here); the public checked
# weighted_pinv is re-exported
from attopt.mpc.allocation.geometry import _facet_normals as facet_normals
from attopt.mpc.allocation.geometry import _lp_scale as lp_scale
from attopt.mpc.allocation.geometry import _ray_scale as ray_scale
from attopt.mpc.allocation.geometry import _support as support
from attopt.mpc.allocation.geometry import _weighted_pinv
from attopt.mpc.allocation.geometry import weighted_pinv
from attopt.mpc.allocation.qp import DEFAULT_BACKEND, INF, make_backend
from attopt.mpc.allocation.result import AllocationResult, AllocationStatus, Saturation
from attopt.mpc.allocation.result import _vector_norm as vector_norm
from attopt.mpc.allocation.shortcuts import NominalShortcuts
from attopt.mpc.allocation.shortcuts import _active_set as active_set
from attopt.mpc.allocation.shortcuts import _facet_vertex as facet_vertex
from attopt.mpc.allocation.shortcuts import _refine_least_squares as refine_least_squares

__all__ = ["AllocationResult", "AllocationStatus", "QPAllocator", "Saturation", "weighted_pinv"]

_S = AllocationStatus


class QPAllocator:
    """Exact QP allocator for ``M u = T`` with box limits (module docstring).

    Parameters
    ----------
    M : k x n effectiveness matrix (nominal; may be replaced at each call, e.g. CMG Jacobian)
    lower, upper : nominal command limits (n); ``-inf``/``inf`` allowed, ``lower <= 0 <= upper``
    weights : quadratic effort weights ``w`` (n, > 0), default 1
    linear_weights : linear effort ``c`` (n, >= 0), e.g. propellant ``1/(Isp g0)``, default 0
    saturation : :class:`Saturation` policy for infeasible targets
    tolerance : relative tolerance defining ``feasible`` (times ``max(|T|, range of M u)``)
    eps : tolerance of iterative (ADMM) backends such as ``qpsolvers:osqp`` (polished, so the
        answer is active-set exact); active-set backends (DAQP) solve exactly
    max_iter : iteration cap per backend call
    shortcuts : use the closed-form solutions of the QP where they exist (:mod:`.shortcuts`)
        and the backend otherwise; False sends every command through the backend (same
        answers, for checking and timing)
    backend : QP backend name, see :func:`attopt.mpc.allocation.qp.available_backends`
        (default ``"daqp"``)
    """

    def __init__(self, M, lower, upper, *, weights=None, linear_weights=None,
                 saturation: Saturation = Saturation.SCALE, tolerance: float = 1e-6,
                 eps: float = 1e-3, max_iter: int = 400, shortcuts: bool = True,
                 backend: str = DEFAULT_BACKEND):
        M = np.asarray(M, dtype=float)
        if M.ndim != 2:
            raise DimensionError(f"effectiveness matrix must be k x n, got shape {M.shape}",
                                 field="M")
        if not np.all(np.isfinite(M)):
            raise SpecError("effectiveness matrix has non-finite entries", field="M")
        k, n = M.shape
        self.k, self.n = k, n
        lo = np.broadcast_to(np.asarray(lower, dtype=float), (n,)).copy()
        hi = np.broadcast_to(np.asarray(upper, dtype=float), (n,)).copy()
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
            raise SpecError("limits must not be NaN", field="lower/upper")
        if np.any(lo > 0) or np.any(hi < 0):
            raise SpecError("limits must contain zero (lower <= 0 <= upper)", field="lower/upper")
        w = np.ones(n) if weights is None else np.broadcast_to(
            np.asarray(weights, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise SpecError(f"effort weights must be positive, got {w.tolist()}", field="weights")
        c = np.zeros(n) if linear_weights is None else np.broadcast_to(
            np.asarray(linear_weights, dtype=float), (n,)).copy()
        if not np.all(np.isfinite(c)) or np.any(c < 0):
            raise SpecError("linear effort weights must be finite and >= 0",
                            field="linear_weights")
        if not isinstance(saturation, Saturation):
            raise SpecError(f"saturation must be a Saturation member, got {saturation!r}",
                            field="saturation")
        self.saturation = saturation
        for name, v in (("tolerance", tolerance), ("eps", eps)):
            if not (isinstance(v, numbers.Real) and math.isfinite(v) and v > 0):
                raise SpecError(f"{name} must be a positive number, got {v!r}", field=name)
        if not (isinstance(max_iter, numbers.Integral) and max_iter >= 1):
            raise SpecError(f"max_iter must be a positive integer, got {max_iter!r}",
                            field="max_iter")
        self.backend = make_backend(backend, eps=eps, max_iter=max_iter)
        self.tolerance = float(tolerance)
        d = np.maximum(np.abs(lo), np.abs(hi))
        d[~np.isfinite(d) | (d == 0)] = 1.0
        self.d = d
        self.weights, self.linear = w, c
        self.lower, self.upper = lo, hi
        self.M = M.copy()
        self._Md = np.ascontiguousarray(M * d)
        self._range = float(np.linalg.norm(np.abs(M) @ d)) or 1.0
        P_diag = w * d**2
        lin = c * d
        cs = 1.0 / max(float(np.max(P_diag + lin)), 1e-300)  # objective normalised to O(1)
        self._P_diag = P_diag * cs
        self._H = np.diag(self._P_diag)
        self._f = lin * cs
        self._znom = self._norm_bounds(lo, hi)
        self._pairs = np.triu_indices(n, 1) if k == 3 else None
        self._has_linear = bool(np.any(c > 0))
        self.shortcuts = bool(shortcuts)
        self._reset_caches()

    # ------------------------------------------------------------------ state
    def _reset_caches(self):
        """Caches that depend on M (all rebuilt lazily after :meth:`_set_matrix`)."""
        self._facets = None    # (normals C, support h) of the nominal limits
        self._nominal = None   # NominalShortcuts, or False when the facets are not enumerable
        self._pinv = None
        self._rank = None
        self._fixings = {}     # facet -> (zl, zu, fixed mask) with the facet's limits fixed

    def _check_matrix(self, M):
        M = np.asarray(M, dtype=float)
        if M.shape != (self.k, self.n):
            raise DimensionError(f"M must be {self.k} x {self.n}, got {M.shape}", field="M")
        if not np.all(np.isfinite(M)):
            raise NonFiniteError("effectiveness matrix is not finite")
        return M

    def _check_target(self, target):
        """``(T, T.tolist())``: the commanded target as an own float array of shape (k,), else
        a named error (plain Python on the list: the hot path of :meth:`allocate`)."""
        try:
            T = np.array(target, dtype=float)
        except (TypeError, ValueError):
            raise DimensionError(f"target must be {self.k} numbers, got {target!r:.80}",
                                 field="target") from None
        if T.shape != (self.k,):
            raise DimensionError(f"target must have {self.k} components, got shape {T.shape}",
                                 field="target")
        Tl = T.tolist()
        if not all(map(math.isfinite, Tl)):
            raise NonFiniteError(f"commanded target is not finite: {str(Tl)[:120]}")
        return T, Tl

    def _set_matrix(self, M):
        M = self._check_matrix(M)
        self.M = M.copy()
        self._Md = np.ascontiguousarray(M * self.d)
        self._reset_caches()

    def _norm_bounds(self, lo, hi):
        return np.maximum(lo / self.d, -INF), np.minimum(hi / self.d, INF)

    def _check_bounds(self, lower, upper):
        lo = self.lower if lower is None else np.asarray(lower, dtype=float)
        hi = self.upper if upper is None else np.asarray(upper, dtype=float)
        if lo.shape != (self.n,) or hi.shape != (self.n,):
            raise DimensionError(f"limits must have {self.n} entries", field="lower/upper")
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
            raise NonFiniteError("command limits contain NaN")
        return np.minimum(lo, 0.0), np.maximum(hi, 0.0)

    def _nominal_facets(self):
        if self._facets is None:
            C = facet_normals(self.M, self._pairs)
            if C is not None:
                self._facets = (C, support(C, self.M, self.lower, self.upper))
        return self._facets

    def _nominal_shortcuts(self):
        if self._nominal is None:
            f = self._nominal_facets()
            self._nominal = False if f is None else NominalShortcuts(
                self.M, self.weights, self.linear, self.lower, self.upper, *f)
        return self._nominal or None

    def _full_rank(self) -> bool:
        if self._rank is None:
            self._rank = int(np.linalg.matrix_rank(self._Md, tol=1e-9 * self._range))
        return self._rank >= self.k

    # ------------------------------------------------------------------ public helpers
    def max_scale(self, target, M=None, lower=None, upper=None) -> float:
        """Largest ``s in [0, 1]`` with ``M u = s T`` for some admissible ``u`` (stage 1);
        any finite ``T`` (an exact tiny value for a huge command)."""
        T = self._check_target(target)[0]
        Tn, tsc = _normalise(T)
        if tsc == 0.0:
            return 1.0
        nominal = M is None and lower is None and upper is None
        M = self.M if M is None else self._check_matrix(M)
        lo, hi = self._check_bounds(lower, upper)
        f = self._nominal_facets() if nominal else None
        if f is None:
            C = facet_normals(M, self._pairs)
            if C is None:
                return lp_scale(Tn, M, lo, hi, cap=min(tsc, 1e15)) / tsc
            f = (C, support(C, M, lo, hi))
        if f[0].shape[0] == 0:
            return 0.0
        g, _ = ray_scale(f[0], f[1], Tn)
        return min(g, tsc) / tsc

    def pinv_clipped(self, target, M=None, lower=None, upper=None) -> np.ndarray:
        """Weighted pseudo-inverse solution clipped to the limits (the classic baseline):
        commands (n, actuator units) for ``target`` (k, units of ``M u``), with optional
        ``M`` (k x n) and limits (n) as in :meth:`allocate`."""
        T = self._check_target(target)[0]
        M = self.M if M is None else self._check_matrix(M)
        lo, hi = self._check_bounds(lower, upper)
        Tn, tsc = _normalise(T)
        P = self._pinv if M is self.M and self._pinv is not None else _weighted_pinv(
            M, self.weights)
        return np.clip((P @ Tn) * tsc, lo, hi)

    # ------------------------------------------------------------------ main entry
    def allocate(self, target, *, M=None, lower=None, upper=None) -> AllocationResult:
        """Allocate the commanded ``target`` (k,), any finite magnitude.

        Parameters
        ----------
        target : commanded ``T`` (k,), units of ``M u``
        M : optional new effectiveness matrix (k x n) for this and later calls
        lower, upper : optional command limits for this call (n), e.g. speed-dependent torque
            limits; clamped to contain 0 (zero command is always allowed)

        Returns
        -------
        AllocationResult
        """
        t0 = time.perf_counter()
        T, Tl = self._check_target(target)
        tmax = max(map(abs, Tl))
        if M is not None:
            self._set_matrix(M)
        custom = lower is not None or upper is not None
        lo, hi = self._check_bounds(lower, upper) if custom else (self.lower, self.upper)
        if tmax == 0.0:
            return self._result(np.zeros(self.n), T, T, 1.0, 1.0, _S.ZERO_COMMAND,
                                "zero command", 0, t0)
        if 1e-150 < tmax < 1e150:
            Tn, tsc = T, 1.0
        else:
            Tn, tsc = _normalise(T)
        nominal = M is None and not custom
        g, facet = None, -1
        if nominal and self.shortcuts:
            ns = self._nominal_shortcuts()
            if ns is not None:
                g, facet = ns.ray(Tn)
                found = None
                if g >= tsc:
                    g, Te = tsc, T
                    found = ns.feasible(T)
                elif self.saturation is Saturation.SCALE and facet >= 0 and g > 0.0:
                    Te = Tn * g
                    found = ns.saturated(Te, facet)
                if found is not None:
                    r = self._accept(found, T, Tn, tsc, g, Te, 0, t0)
                    if r is not None:
                        return r
        # stage 1: largest feasible scale along T (exact, closed form)
        C = None
        if g is None:
            f = self._nominal_facets() if nominal else None
            if f is not None:
                C, h = f
            else:
                C = facet_normals(self.M, self._pairs)
                h = None if C is None else support(C, self.M, lo, hi)
            if C is None:
                g = lp_scale(Tn, self.M, lo, hi, cap=min(tsc, 1e15))
            elif C.shape[0] == 0:
                g = 0.0
            else:
                g, facet = ray_scale(C, h, Tn)
        elif C is None and facet >= 0:
            C = self._facets[0]
        g = min(g, tsc)
        if g < tsc and (self.saturation is Saturation.LEAST_ERROR or not self._full_rank()
                        or g == 0.0):
            return self._least_error(T, Tn, tsc, lo, hi, t0)
        Te = T if g >= tsc else Tn * g
        if self.shortcuts:
            found = self._shortcut(Te, g >= tsc, C, facet, lo, hi)
            if found is not None:
                r = self._accept(found, T, Tn, tsc, g, Te, 0, t0)
                if r is not None:
                    return r
        return self._solve_qp(T, Tn, tsc, g, Te, C, facet, lo, hi, nominal, t0)

    # ------------------------------------------------------------------ stages
    def _shortcut(self, Te, feasible, C, facet, lo, hi):
        """Closed forms for this call's data (:mod:`.shortcuts`): ``(u, label)`` or None."""
        M, W, c = self.M, self.weights, self.linear
        if feasible:
            if not self._has_linear:
                if self._pinv is None:
                    self._pinv = _weighted_pinv(M, W)
                u = self._pinv @ Te
                if np.all(u >= lo) and np.all(u <= hi):
                    return u, "pseudo-inverse inside limits"
            u = active_set(M, W, c, Te, lo, hi, self._range)
            return None if u is None else (u, "active set, KKT verified")
        fv = "degenerate" if facet < 0 else facet_vertex(M, C[facet], Te, lo, hi)
        if fv == "degenerate":
            u = active_set(M, W, c, Te, lo, hi, self._range)
            return None if u is None else (u, "active set")
        return fv

    def _solve_qp(self, T, Tn, tsc, g, Te, C, facet, lo, hi, nominal, t0):
        """Stage 2: the main QP of :mod:`.qp` through the backend."""
        zl, zu = self._znom if lo is self.lower and hi is self.upper else \
            self._norm_bounds(lo, hi)
        fixed = None
        if g < tsc and facet >= 0:
            # on the facet hit by the ray every generator with c.m_i != 0 is at a limit: fix
            # those (zl = zu), leaving the solver a consistent problem in the free ones
            hit = self._fixings.get(facet) if nominal else None
            if hit is None:
                gm = C[facet] @ self.M
                fx = np.abs(gm) > 1e-10 * float(np.max(np.abs(gm)))
                zf = np.where(gm > 0, zu, zl)
                zl2, zu2 = zl.copy(), zu.copy()
                zl2[fx] = zf[fx]
                zu2[fx] = zf[fx]
                hit = (zl2, zu2, fx)
                if nominal:
                    self._fixings[facet] = hit
            zl_f, zu_f, fixed = hit
            out = self.backend.solve(self._H, self._f, self._Md, Te, zl_f, zu_f, fixed)
            if not out.ok:  # e.g. dependent columns left free: the plain problem, just inside
                out2 = self.backend.solve(self._H, self._f, self._Md, Te * (1.0 - 1e-12),
                                          zl, zu)
                out = out2 if out2.ok else out
        else:
            out = self.backend.solve(self._H, self._f, self._Md, Te, zl, zu)
        if not out.ok:
            return self._fallback(T, Tn, tsc, lo, hi, out.detail, out.iterations, t0)
        u = np.minimum(np.maximum(out.x * self.d, lo), hi)
        r = self._accept((u, self.backend.name), T, Tn, tsc, g, Te, out.iterations, t0)
        if r is not None:
            return r
        # the backend's answer misses the target: try the active-set step, else say so
        u2 = active_set(self.M, self.weights, self.linear, Te, lo, hi, self._range)
        if u2 is not None:
            r = self._accept((u2, f"active set after {out.detail}"), T, Tn, tsc, g, Te,
                             out.iterations, t0)
            if r is not None:
                return r
        return self._result(u, T, Tn, tsc, g, _S.INACCURATE,
                            f"inaccurate ({out.detail}: target or scale {g / tsc:.4g} not "
                            "reached within the tolerance)", out.iterations, t0)

    def _least_error(self, T, Tn, tsc, lo, hi, t0):
        """Two stages: the achievable ``M u`` closest to ``T`` (bounded least squares), then the
        minimum-effort commands giving exactly that (the main QP); formulation in :mod:`.qp`."""
        Md, R = self._Md, self._range
        zl, zu = self._znom if lo is self.lower and hi is self.upper else \
            self._norm_bounds(lo, hi)
        nTn = vector_norm(Tn)
        # rho = 1 / (R max(|T|, R)) (0 if |T| overflows); rho T = T^ / (R max(|T^|, R / tau))
        rho = 1.0 / (R * max(nTn * tsc, R))
        H = rho * (Md.T @ Md) + 1e-9 * self._H
        f = -(Md.T @ Tn) / (R * max(nTn, R / tsc))
        out = self.backend.solve(H, f, np.zeros((0, self.n)), np.zeros(0), zl, zu)
        if not out.ok:
            return self._fallback(T, Tn, tsc, lo, hi, out.detail, out.iterations, t0)
        it = out.iterations
        u = np.minimum(np.maximum(out.x * self.d, lo), hi)
        if tsc == 1.0:
            u = refine_least_squares(self.M, u, T, lo, hi)
        a = self.M @ u
        err_a = vector_norm(a - Tn * tsc) if tsc == 1.0 else tsc * vector_norm(a / tsc - Tn)
        # stage B: least effort for exactly the achievable a (active set, else the main QP)
        u2 = active_set(self.M, self.weights, self.linear, a, lo, hi, R)
        if u2 is None:
            out2 = self.backend.solve(self._H, self._f, Md, a, zl, zu)
            it += out2.iterations
            if out2.ok:
                u2 = np.minimum(np.maximum(out2.x * self.d, lo), hi)
        if u2 is not None:
            a2 = self.M @ u2
            e2 = vector_norm(a2 - T) if tsc == 1.0 else tsc * vector_norm(a2 / tsc - Tn)
            if e2 <= err_a * (1 + 1e-12) + 1e-15:
                u, a = u2, a2
        s = float(np.clip((a @ Tn) / (Tn @ Tn) / tsc, 0.0, 1.0))
        return self._result(u, T, Tn, tsc, s * tsc, _S.LEAST_ERROR,
                            "saturated: least torque error", it, t0)

    def _fallback(self, T, Tn, tsc, lo, hi, why, it, t0):
        u = self.pinv_clipped(T, lower=lo, upper=hi)
        u = np.where(np.isfinite(u), u, 0.0)
        a = self.M @ u
        s = float(np.clip((a @ Tn) / (Tn @ Tn) / tsc, 0.0, 1.0))  # achieved, along T
        return self._result(u, T, Tn, tsc, s * tsc, _S.FALLBACK,
                            f"fallback: clipped pseudo-inverse ({why})", it, t0, a)

    # ------------------------------------------------------------------ results
    def _accept(self, found, T, Tn, tsc, g, Te, it, t0):
        """Result for ``(u, label)`` if ``M u`` reproduces the effective target ``Te = g T^``
        (``= T`` when feasible) within the tolerance, else None. Plain Python on the short
        vectors: numpy's per-call overhead dominates at k = 3."""
        u, label = found
        a = self.M @ u
        al = a.tolist()
        el = Te.tolist()
        err = math.sqrt(sum([(x - y) * (x - y) for x, y in zip(al, el)]))
        ne = math.sqrt(sum([y * y for y in el]))  # |Te| <= max(|T|, range): no overflow
        R = self._range
        if not err <= self.tolerance * (ne if ne > R else R):
            return None
        if g >= tsc:
            if tsc == 1.0:  # Te is T: the error just computed is the result's
                return self._make(u, a, T, 1.0, err, True, _S.SOLVED, f"solved ({label})",
                                  it, t0)
            return self._result(u, T, Tn, tsc, g, _S.SOLVED, f"solved ({label})", it, t0, a)
        return self._result(u, T, Tn, tsc, g, _S.SCALED, f"saturated: direction kept, scaled "
                            f"by {g / tsc:.4g} ({label})", it, t0, a)

    def _result(self, u, T, Tn, tsc, g, status, detail, it, t0, a=None):
        if a is None:
            a = self.M @ u
        if tsc == 1.0:
            tl = T.tolist()
            err = math.sqrt(sum([(x - y) * (x - y) for x, y in zip(a.tolist(), tl)]))
            nT = math.sqrt(sum([y * y for y in tl]))
            feasible = err <= self.tolerance * (nT if nT > self._range else self._range)
        else:  # huge or tiny target: compare in the normalised units
            err_n = vector_norm(a / tsc - Tn)
            feasible = err_n <= self.tolerance * max(vector_norm(Tn), self._range / tsc)
            err = err_n * tsc
        s = g / tsc
        if feasible:
            s = 1.0
            if status.saturated:  # saturated by less than the tolerance
                status, detail = _S.SOLVED, "solved (at the limits, within tolerance)"
        elif status is _S.SOLVED:
            status = _S.INACCURATE
            detail = f"inaccurate ({detail})"
        return self._make(u, a, T, s, err, feasible, status, detail, it, t0)

    @staticmethod
    def _make(u, a, T, s, err, feasible, status, detail, it, t0):
        u.setflags(write=False)
        a.setflags(write=False)
        T.setflags(write=False)
        return AllocationResult(u, a, T, float(s), float(err), feasible, status,
                                time.perf_counter() - t0, int(it), detail)


def _normalise(T):
    """``(T / tau, tau)`` with ``tau`` the power of two just below ``max |T_j|`` (exact);
    ``(T, 0.0)`` for a zero vector."""
    m = float(np.max(np.abs(T))) if T.size else 0.0
    if m == 0.0:
        return T, 0.0
    tau = math.ldexp(1.0, math.frexp(m)[1] - 1)  # max |T / tau| in [1, 2)
    return T / tau, tau

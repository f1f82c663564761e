"""Closed-form and active-set solutions of the allocation QP, used where they verifiably are the
QP's solution (see :mod:`.qp` for the formulation).

* **pseudo-inverse**: with no bound active and no linear effort, the minimiser of
  ``1/2 u^T W u`` subject to ``M u = T`` is ``W^-1 M^T (M W^-1 M^T)^-1 T``; it is the QP's
  answer iff it is inside the limits.
* **primal active set** (:func:`active_set`): with a set of bounds fixed, the free part is
  ``u_F = W_F^-1 (M_F^T lambda - c_F)``; it is optimal iff it is within its limits and the bound
  multipliers ``g = M^T lambda - W u - c`` have the right signs (``g >= 0`` at upper, ``<= 0`` at
  lower bounds). Returned only when these KKT conditions are verified.
* **facet vertex**: a saturated command ``s T`` lies on the facet with normal ``c`` the ray
  leaves by; every generator with ``c.m_i != 0`` is then at the limit of the sign of ``c.m_i``,
  and if exactly ``k - 1`` remain free with independent columns they are determined by
  ``M u = s T`` (unique answer).

:class:`NominalShortcuts` precomputes, for the nominal ``M`` and limits, the facets, the
pseudo-inverse and per-facet data, and caches the affine maps of active-set patterns (plain
Python on lists: for n = 4 that is faster than numpy's call overhead). All units are those of
the allocator (``u`` in actuator units, ``T`` in N m).
"""
from __future__ import annotations

import numpy as np

from attopt.errors import SpecError
from attopt.mpc.allocation.geometry import _weighted_pinv
from attopt.validate import checked

__all__ = ["active_set", "facet_vertex", "refine_least_squares", "NominalShortcuts"]

#: cached active-set patterns per allocator (3^n possible; n = 4: 81)
MAX_PATTERNS = 4096


def _solve_or_none(G, rhs):
    """``G^-1 rhs`` or None when ``G`` is singular."""
    try:
        return np.linalg.solve(G, rhs)
    except np.linalg.LinAlgError:
        return None


def _box(lo, hi, contain_zero=True):
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if np.any(lo > hi):
        raise SpecError("lower limits must not exceed the upper ones", field="lo")
    if contain_zero and (np.any(lo > 0) or np.any(hi < 0)):
        raise SpecError("limits must contain zero (lo <= 0 <= hi)", field="lo")


_SHAPES = {"M": "k n", "W": "n", "c": "n", "T": "k", "target": "k", "c_facet": "k", "u": "n",
           "lo": "n", "hi": "n"}


@checked(positive=("W", "range_", "max_iter"), nonneg=("c",), allow_inf=("lo", "hi"),
         shapes=_SHAPES)
def active_set(M, W, c, T, lo, hi, range_, max_iter=None):
    """Checked :func:`_active_set`: ``M`` (k, n), effort weights ``W > 0`` and ``c >= 0`` (n),
    target ``T`` (k, units of ``M u``, frame of ``M u``), limits ``lo <= 0 <= hi`` (n,
    actuator units, infinite allowed), ``range_ > 0`` (units of ``T``), ``max_iter`` a positive
    integer or None. Returns ``u`` (n) or None."""
    _box(lo, hi)
    if max_iter is not None and int(max_iter) != max_iter:
        raise SpecError(f"active_set: max_iter must be an integer, got {max_iter}",
                        field="max_iter")
    a = [np.asarray(x, dtype=float) for x in (M, W, c, T, lo, hi)]
    return _active_set(*a, float(range_), None if max_iter is None else int(max_iter))


def _active_set(M, W, c, T, lo, hi, range_, max_iter=None):
    """Exact minimum-effort solution of ``M u = T`` within ``[lo, hi]`` (effort
    ``1/2 u^T diag(W) u + c^T u``) by a small primal active-set iteration; the answer when the
    KKT conditions are verified, else None. ``range_``: size of the attainable set (units of T),
    for the final residual check."""
    k, n = M.shape
    scale = np.maximum(np.abs(lo), np.abs(hi))
    scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
    tol = 1e-10 * scale
    up = np.zeros(n, bool)
    dn = np.zeros(n, bool)
    for _ in range(max_iter or 3 * n + 3):
        F = ~(up | dn)
        if int(F.sum()) < k:
            return None
        MF = M[:, F]
        MWi = MF / W[F]
        u = np.where(up, hi, np.where(dn, lo, 0.0))
        lam = _solve_or_none(MWi @ MF.T, T - M[:, ~F] @ u[~F] + MWi @ c[F])
        if lam is None or not np.all(np.isfinite(lam)):
            return None
        u[F] = (MF.T @ lam - c[F]) / W[F]
        over = F & (u > hi + tol)
        under = F & (u < lo - tol)
        if over.any() or under.any():
            viol = np.where(over, u - hi, 0.0) + np.where(under, lo - u, 0.0)
            i = int(np.argmax(viol / scale))
            up[i], dn[i] = bool(over[i]), bool(under[i])
            continue
        g = M.T @ lam - W * u - c
        gs = g * scale
        wrong = np.where(up, -gs, 0.0) + np.where(dn, gs, 0.0)
        if np.any(wrong > 1e-10 * max(1.0, float(np.max(np.abs(gs))))):
            i = int(np.argmax(wrong))
            up[i] = dn[i] = False
            continue
        u = np.minimum(np.maximum(u, lo), hi)
        if np.linalg.norm(M @ u - T) > 1e-9 * max(float(np.linalg.norm(T)), range_):
            return None
        return u
    return None


@checked(allow_inf=("lo", "hi"), shapes=_SHAPES)
def facet_vertex(M, c_facet, target, lo, hi):
    """Checked :func:`_facet_vertex`: ``M`` (k, n), facet normal ``c_facet`` (k, non-zero, frame
    of ``M u``), ``target`` (k, units of ``M u``), limits ``lo <= 0 <= hi`` (n, actuator units,
    infinite allowed)."""
    _box(lo, hi)
    if not np.any(np.asarray(c_facet, dtype=float) @ np.asarray(M, dtype=float)):
        raise SpecError("facet_vertex: c_facet is orthogonal to every column of M (no facet)",
                        field="c_facet")
    return _facet_vertex(*(np.asarray(x, dtype=float) for x in (M, c_facet, target, lo, hi)))


def _facet_vertex(M, c_facet, target, lo, hi):
    """The unique minimum-effort ``u`` with ``M u = target`` on the facet with normal
    ``c_facet`` (every generator with ``c.m_i != 0`` at its limit, the ``k - 1`` others solved
    for). Returns ``(u, "facet vertex")``; ``"degenerate"`` when the facet does not determine
    ``u`` (more or fewer free generators, infinite limits, dependent columns; use the active
    set); ``None`` when the solution leaves the limits (use the QP)."""
    k = M.shape[0]
    g = c_facet @ M
    gmax = float(np.max(np.abs(g)))
    free = np.abs(g) <= 1e-10 * gmax
    if int(free.sum()) != k - 1:
        return "degenerate"
    u = np.where(g > 0, hi, lo)
    if not np.all(np.isfinite(u[~free])):
        return "degenerate"
    MF = M[:, free]
    rhs = target - M[:, ~free] @ u[~free]
    # consistent overdetermined system: normal equations of the k - 1 free columns
    uf = _solve_or_none(MF.T @ MF, MF.T @ rhs)
    if uf is None:
        return "degenerate"
    span = np.maximum(hi[free] - lo[free], 1e-300)
    if np.any(uf < lo[free] - 1e-9 * span) or np.any(uf > hi[free] + 1e-9 * span):
        return None
    u[free] = np.minimum(np.maximum(uf, lo[free]), hi[free])
    return u, "facet vertex"


@checked(allow_inf=("lo", "hi"), shapes=_SHAPES)
def refine_least_squares(M, u, T, lo, hi):
    """Checked :func:`_refine_least_squares`: ``M`` (k, n), a bounded answer ``u`` within
    ``lo <= hi`` (n, actuator units, infinite limits allowed), target ``T`` (k, units of
    ``M u``). Returns the polished ``u`` (n)."""
    _box(lo, hi, contain_zero=False)
    a = [np.asarray(x, dtype=float) for x in (M, u, T, lo, hi)]
    if np.any(a[1] < a[3]) or np.any(a[1] > a[4]):
        raise SpecError("refine_least_squares: u must be within [lo, hi]", field="u")
    return _refine_least_squares(*a)


def _refine_least_squares(M, u, T, lo, hi):
    """Polish a bounded least-squares answer ``u`` of ``min |M u - T|``: with the limits it
    touches held fixed, solve the free part exactly and keep it if the optimality conditions
    hold and it is no worse (else return ``u``)."""
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    at_hi = u >= hi - 1e-4 * span  # a guess; the optimality check below decides
    at_lo = (u <= lo + 1e-4 * span) & ~at_hi
    F = ~(at_hi | at_lo)
    v = np.where(at_hi, hi, np.where(at_lo, lo, u))
    if F.any():
        sol, *_ = np.linalg.lstsq(M[:, F], T - M[:, ~F] @ v[~F], rcond=None)
        v[F] = sol
    if np.any(v < lo - 1e-12 * span) or np.any(v > hi + 1e-12 * span):
        return u
    g = M.T @ (T - M @ v)  # -gradient of 1/2 |M u - T|^2
    gs = np.abs(g).max() * 1e-9 + 1e-300
    if np.any(g[at_hi] < -gs) or np.any(g[at_lo] > gs):
        return u
    if np.linalg.norm(M @ v - T) > np.linalg.norm(M @ u - T):
        return u
    return np.minimum(np.maximum(v, lo), hi)


class NominalShortcuts:
    """Closed forms for the nominal ``M`` and limits, precomputed once (plain-Python hot path).

    Parameters
    ----------
    M, weights, linear, lower, upper : the allocator's nominal data
    C, h : facet normals and support values of the nominal attainable set (:mod:`.geometry`)
    """

    def __init__(self, M, weights, linear, lower, upper, C, h):
        self.M, self.W, self.c = M, weights, linear
        self.n = M.shape[1]
        self.k = M.shape[0]
        self.lower, self.upper = lower, upper
        self.C, self.h = C, h.tolist()
        self.pinv = _weighted_pinv(M, weights)
        self.has_linear = bool(np.any(linear > 0))
        k = self.k
        per_facet = []
        for cf in C:
            g = cf @ M
            free = np.abs(g) <= 1e-10 * float(np.max(np.abs(g)))
            fixed_u = np.where(g > 0, upper, lower)[~free]
            MF = M[:, free]
            if (int(free.sum()) != k - 1 or not np.all(np.isfinite(fixed_u))
                    or np.linalg.matrix_rank(MF) < k - 1):
                per_facet.append(None)
                continue
            b = M[:, ~free] @ fixed_u
            per_facet.append((np.flatnonzero(free).tolist(), np.flatnonzero(~free).tolist(),
                              fixed_u.tolist(), b.tolist(), np.linalg.pinv(MF).tolist(),
                              lower[free].tolist(), upper[free].tolist()))
        self.facets = per_facet
        sc = np.maximum(np.abs(lower), np.abs(upper))
        self.scale = np.where(np.isfinite(sc) & (sc > 0), sc, 1.0).tolist()
        self.lo, self.hi = lower.tolist(), upper.tolist()
        self._patterns = {}

    def ray(self, Tn):
        """``(g, facet)`` of :func:`.geometry.ray_scale` for the nominal set."""
        best, fb = float("inf"), -1
        for f, (ct, hv) in enumerate(zip((self.C @ Tn).tolist(), self.h)):
            if ct > 0.0 and hv < best * ct:
                best, fb = hv / ct, f
        return max(best, 0.0), fb

    def feasible(self, T):
        """``(u, label)`` for a target inside the attainable set, or None."""
        if not self.has_linear:
            ul = (self.pinv @ T).tolist()
            for v, a, b in zip(ul, self.lo, self.hi):
                if v < a or v > b:
                    break
            else:
                return np.array(ul), "pseudo-inverse inside limits"
        ul = self.active_set(T)
        return None if ul is None else (np.array(ul), "active set, KKT verified")

    def saturated(self, target, facet):
        """``(u, label)`` for ``target = g T^`` on the boundary, on facet ``facet``, or None."""
        data = self.facets[facet]
        if data is None:  # degenerate facet: least effort on the face, by active set
            ul = self.active_set(target)
            return None if ul is None else (np.array(ul), "active set")
        free, fixed, fixed_u, b, Q, flo, fhi = data
        rhs = [t - bi for t, bi in zip(target.tolist(), b)]
        ul = [0.0] * self.n
        for i, row, a, bb in zip(free, Q, flo, fhi):
            v = sum([qi * ri for qi, ri in zip(row, rhs)])
            span = (bb - a) * 1e-9
            if v < a - span or v > bb + span:
                return None
            ul[i] = a if v < a else (bb if v > bb else v)
        for i, v in zip(fixed, fixed_u):
            ul[i] = v
        return np.array(ul), "facet vertex"

    def _pattern_maps(self, key):
        """Affine maps ``u = K T + b``, ``g = L T + e`` for an active-set pattern, cached:
        ``key = (upper-active bits, lower-active bits)``; None if the pattern is unusable."""
        hit = self._patterns.get(key)
        if hit is not None or key in self._patterns:
            return hit
        M, W, c, n, k = self.M, self.W, self.c, self.n, self.k
        up = np.array([(key[0] >> i) & 1 for i in range(n)], bool)
        dn = np.array([(key[1] >> i) & 1 for i in range(n)], bool)
        F = ~(up | dn)
        out = None
        if int(F.sum()) >= k:
            MF = M[:, F]
            MWi = MF / W[F]
            G = MWi @ MF.T
            uA = np.where(up, self.upper, self.lower)[~F]
            if np.linalg.cond(G) < 1e12 and np.all(np.isfinite(uA)):
                Gi = np.linalg.inv(G)
                lam0 = Gi @ (-M[:, ~F] @ uA + MWi @ c[F])
                K = np.zeros((n, k))
                K[F] = (MF.T @ Gi) / W[F][:, None]
                b = np.zeros(n)
                b[F] = (MF.T @ lam0 - c[F]) / W[F]
                b[~F] = uA
                L = M.T @ Gi - W[:, None] * K
                e = M.T @ lam0 - W * b - c
                out = (np.vstack([K, L]), np.r_[b, e].tolist(), up.tolist(), dn.tolist())
        if len(self._patterns) < MAX_PATTERNS:
            self._patterns[key] = out
        return out

    def active_set(self, T):
        """:func:`active_set` for the nominal data with cached pattern maps (list or None)."""
        n = self.n
        lo, hi, sc = self.lo, self.hi, self.scale
        up_bits = dn_bits = 0
        for _ in range(3 * n + 3):
            maps = self._pattern_maps((up_bits, dn_bits))
            if maps is None:
                return None
            KL, be, up, dn = maps
            v = (KL @ T).tolist()
            u = [v[i] + be[i] for i in range(n)]
            worst, wi, wkind = 1e-10, -1, 0
            for i in range(n):
                if up[i] or dn[i]:
                    continue
                if u[i] > hi[i] and (u[i] - hi[i]) / sc[i] > worst:
                    worst, wi, wkind = (u[i] - hi[i]) / sc[i], i, 1
                elif u[i] < lo[i] and (lo[i] - u[i]) / sc[i] > worst:
                    worst, wi, wkind = (lo[i] - u[i]) / sc[i], i, 2
            if wi >= 0:
                if wkind == 1:
                    up_bits |= 1 << wi
                else:
                    dn_bits |= 1 << wi
                continue
            g = [v[n + i] + be[n + i] for i in range(n)]
            gmax = max(1.0, max(abs(gi * si) for gi, si in zip(g, sc)))
            worst, wi = 1e-10 * gmax, -1
            for i in range(n):
                bad = -g[i] * sc[i] if up[i] else (g[i] * sc[i] if dn[i] else 0.0)
                if bad > worst:
                    worst, wi = bad, i
            if wi >= 0:
                up_bits &= ~(1 << wi)
                dn_bits &= ~(1 << wi)
                continue
            return [a if x < a else (b if x > b else x) for x, a, b in zip(u, lo, hi)]
        return None

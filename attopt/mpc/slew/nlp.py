"""Transcription of a slew problem into an IPOPT NLP (multiple shooting or collocation).

The NLP is built once per (problem, grid) from SX expressions and reused across initial
guesses (multi-start). Decision variables are scaled: ``X = sx * Xs``, ``U = su * Us``,
``T = sT * Ts``, so that IPOPT sees O(1) numbers whatever the spacecraft size.

Boundary conditions enter as parameters, the final attitude through the error quaternion
``q_err = q_f^-1 (x) q(t_f)``: its vector part is constrained to zero and its scalar part to be
non-negative, which selects the target representative ``+q_f``. The caller flips ``q_f`` so that
``q_0 . q_f >= 0`` (the short way round), so the solver is never pushed the long way.
"""
from __future__ import annotations

import logging
from collections import OrderedDict
from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt.dynamics.integrators import rk4_states
from attopt.dynamics.symbolic import quat_error_expr, quat_to_dcm_expr
from attopt.problem.spec import ConeKind, Method, ObjectiveKind

__all__ = ["SlewNLP", "build_nlp"]

# per-(problem, plant, margins, scaling) interval functions and their derivative blocks: the
# expensive symbolic part of a build, shared by every grid of one solve (the entry holds the
# problem and plant, so their ids cannot be reused while it lives)
_BLOCK_CACHE: OrderedDict = OrderedDict()


@dataclass
class SlewNLP:
    """A built NLP with helpers to pack a guess and unpack a solution (all in SI units)."""

    solver: ca.Function
    N: int
    free_time: bool
    nx: int
    nu: int
    degree: int  # 0 for shooting
    sx: np.ndarray
    su: np.ndarray
    sT: float
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    n_w: int
    build_time_s: float = 0.0
    fractions: np.ndarray = None  # interval lengths as fractions of t_f (sum 1)
    n_def: int = 0  # defect rows per interval
    n_path: int = 0  # path-constraint rows per interval

    def map_multipliers(self, old: "SlewNLP", lam_x, lam_g):
        """Multipliers of ``old`` (another grid of the same problem, e.g. a coarser or nested
        one) carried over to this grid, as a warm start ``(lam_x0, lam_g0)``.

        Continuity/collocation multipliers are costates: interpolated linearly in time at each
        new interval's end. Input-bound, collocation-state-bound and path multipliers are
        measures over their interval: scaled by the new interval's share of the old one.
        Node-state bound multipliers are interpolated per unit time and scaled by the new
        nodes' share of time; the two end nodes (fixed states) and the end conditions are
        copied.
        """
        lam_x, lam_g = np.asarray(lam_x).ravel(), np.asarray(lam_g).ravel()
        so = np.concatenate([[0.0], np.cumsum(old.fractions)])
        sn = np.concatenate([[0.0], np.cumsum(self.fractions)])
        No, Nn, nx, nu = old.N, self.N, self.nx, self.nu
        mid = 0.5 * (sn[:-1] + sn[1:])
        k = np.clip(np.searchsorted(so, mid, side="right") - 1, 0, No - 1)  # old interval
        r = self.fractions / old.fractions[k]  # share of the old interval
        oT, oX, oU, oC = old._offsets()
        nT, nX, nU, nC = self._offsets()
        lx = np.zeros(self.n_w)
        if self.free_time and old.free_time:
            lx[nT] = lam_x[oT]
        Xo = lam_x[oX:oU].reshape(No + 1, nx)
        w_o = np.diff(so)
        dens_o = np.empty(No + 1)  # time share of each old node
        dens_o[1:-1] = 0.5 * (w_o[:-1] + w_o[1:])
        dens_o[[0, -1]] = 1.0
        w_n = np.diff(sn)
        dens_n = np.empty(Nn + 1)
        dens_n[1:-1] = 0.5 * (w_n[:-1] + w_n[1:])
        dens_n[[0, -1]] = 1.0
        Xn = np.stack([np.interp(sn, so, Xo[:, i] / dens_o) for i in range(nx)], 1) * \
            dens_n[:, None]
        Xn[0], Xn[-1] = Xo[0], Xo[-1]
        lx[nX:nU] = Xn.ravel()
        lx[nU:nC] = (lam_x[oU:oC].reshape(No, nu)[k] * r[:, None]).ravel()
        if self.degree and old.degree == self.degree:
            nc = nx * self.degree
            lx[nC:] = (lam_x[oC:].reshape(No, nc)[k] * r[:, None]).ravel()
        lg = np.zeros(len(self.lbg))
        D = lam_g[:old.n_def * No].reshape(No, old.n_def)
        # costate at each old node j >= 1 is the multiplier of the defect ending there
        lam_nodes = np.vstack([D[:1], D])  # node 0 gets interval 0's
        Dn = np.stack([np.interp(sn[1:], so, lam_nodes[:, i]) for i in range(old.n_def)], 1)
        lg[:self.n_def * Nn] = Dn.ravel()
        o_po, o_pn = old.n_def * No, self.n_def * Nn
        if self.n_path:
            P = lam_g[o_po:o_po + old.n_path * No].reshape(No, old.n_path)
            lg[o_pn:o_pn + self.n_path * Nn] = (P[k] * r[:, None]).ravel()
        tail_o = lam_g[o_po + old.n_path * No:]
        lg[o_pn + self.n_path * Nn:] = tail_o
        return lx, lg

    def node_times(self, T) -> np.ndarray:
        """Node times (s) for final time ``T``."""
        return T * np.concatenate([[0.0], np.cumsum(self.fractions)])

    # layout of w: [Ts] + Xs(:, 0..N) + Us(:, 0..N-1) + Xc(:, N*d)
    def _offsets(self):
        o_T = 0
        o_X = 1 if self.free_time else 0
        o_U = o_X + self.nx * (self.N + 1)
        o_C = o_U + self.nu * self.N
        return o_T, o_X, o_U, o_C

    def pack(self, T, X, U, Xc=None):
        """Decision vector from SI trajectories ``X`` (N+1, nx), ``U`` (N, nu), ``T`` (s)."""
        o_T, o_X, o_U, o_C = self._offsets()
        w = np.zeros(self.n_w)
        if self.free_time:
            w[o_T] = T / self.sT
        w[o_X:o_U] = (np.asarray(X) / self.sx).ravel()
        w[o_U:o_C] = (np.asarray(U) / self.su).ravel()
        if self.degree:
            if Xc is None:  # interpolate node states linearly inside each interval
                tau = np.asarray(ca.collocation_points(self.degree, "legendre"))
                X = np.asarray(X)
                Xc = np.concatenate([X[k] + np.outer(tau, X[k + 1] - X[k])
                                     for k in range(self.N)])
            w[o_C:] = (np.asarray(Xc) / self.sx).ravel()  # (N*d, nx) rows in interval order
        return np.clip(w, self.lbx, self.ubx)

    def bounds_with_initial_state(self, x0, final=None):
        """``(lbx, ubx)`` with the node-0 state fixed to ``x0`` (SI) and, where ``final``
        (a vector with NaN for free entries) is given, final-node states fixed too."""
        o_T, o_X, o_U, o_C = self._offsets()
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        lbx[o_X:o_X + self.nx] = ubx[o_X:o_X + self.nx] = np.asarray(x0) / self.sx
        if final is not None:
            final = np.asarray(final, dtype=float)
            i0 = o_X + self.nx * self.N
            fix = np.isfinite(final)
            lbx[i0:i0 + self.nx][fix] = ubx[i0:i0 + self.nx][fix] = final[fix] / self.sx[fix]
        return lbx, ubx

    def unpack(self, w, T_fixed=None):
        """``(T [s], X (N+1, nx), U (N, nu), Xc or None)`` in SI units from a decision vector;
        ``T_fixed`` is returned as ``T`` for fixed-time problems."""
        o_T, o_X, o_U, o_C = self._offsets()
        w = np.asarray(w).ravel()
        T = w[o_T] * self.sT if self.free_time else T_fixed
        X = w[o_X:o_U].reshape(self.N + 1, self.nx) * self.sx
        U = w[o_U:o_C].reshape(self.N, self.nu) * self.su
        Xc = w[o_C:].reshape(self.N * self.degree, self.nx) * self.sx if self.degree else None
        return T, X, U, Xc


def _cone_exprs(problem, q, margins):
    out = []
    for c in problem.cones:
        margin = margins.get(f"{c.kind.value}:{c.name}", 0.0)
        b_N = quat_to_dcm_expr(q).T @ ca.DM(c.boresight_B)
        cosang = ca.dot(b_N, ca.DM(c.direction_N))
        if c.kind is ConeKind.KEEP_OUT:
            out.append((cosang, -np.inf, np.cos(min(c.half_angle_rad + margin, np.pi))))
        else:
            out.append((cosang, np.cos(max(c.half_angle_rad - margin, 0.0)), np.inf))
    return out


def _rate_exprs(problem, w):
    out = []
    rl = problem.rate_limit
    if rl is not None and rl.max_norm_rad_s is not None:
        out.append((ca.dot(w, w), -np.inf, rl.max_norm_rad_s**2))
    return out


def _interval_function(problem, plant, d, M, margins, sx, su):
    """SX function of one interval (scaled variables in, scaled defects out).

    Inputs ``(Xk, Xc, Uk, tk, h)`` with ``Xc`` the ``d`` collocation states (empty for
    shooting); outputs ``(defect, path)`` where ``defect`` stacks the collocation equations (if
    any) and the continuity defect against ``X_{k+1}`` (given as 6th input), and ``path`` the
    path-constraint values at the interior points of the interval and at the left node.
    Returns ``(Function, path_lower, path_upper)``.
    """
    nx, nu = plant.n_x, plant.n_u
    DX, DU = ca.DM(sx), ca.DM(su)
    Xk_s, Xn_s = ca.SX.sym("Xk", nx), ca.SX.sym("Xn", nx)
    Xc_s = ca.SX.sym("Xc", nx * d)
    Uk_s, tk, h = ca.SX.sym("Uk", nu), ca.SX.sym("tk"), ca.SX.sym("h")
    Xk, Xn, Uk = DX * Xk_s, DX * Xn_s, DU * Uk_s
    rl = problem.rate_limit
    wmax = rl.max_rad_s if (rl is not None and rl.max_rad_s is not None) else None
    path, plo, pup = [], [], []

    def add_path(expr, lo, hi):
        expr = ca.vec(expr)
        path.append(expr)
        plo.append(np.broadcast_to(lo, (expr.numel(),)))
        pup.append(np.broadcast_to(hi, (expr.numel(),)))

    iq, iw = plant.x_layout["q_BN"], plant.x_layout["omega_B"]

    def path_state(x, t, rates=True):
        q, w = x[iq], x[iw]
        for e, lo, hi in _cone_exprs(problem, q, margins) + _rate_exprs(problem, w):
            add_path(e, lo, hi)
        if rates and wmax is not None:
            wm = wmax - margins.get("rate_limit", 0.0)
            add_path(w / DX[iw], -wm / sx[iw], wm / sx[iw])
        for c in plant.constraints:
            if not c.needs_inputs:
                m = margins.get(c.name, 0.0)
                add_path(c.fn(x, ca.DM.zeros(nu), t), np.array(c.lower) + m,
                         np.array(c.upper) - m)

    defects = []
    if d:
        tau = [0.0] + list(ca.collocation_points(d, "legendre"))
        C = np.zeros((d + 1, d + 1))
        D = np.zeros(d + 1)
        for j in range(d + 1):
            pj = np.poly1d([1.0])
            for r in range(d + 1):
                if r != j:
                    pj *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
            D[j] = pj(1.0)
            dp = np.polyder(pj)
            for r in range(d + 1):
                C[j, r] = dp(tau[r])
        xs = [Xk] + [DX * Xc_s[i * nx:(i + 1) * nx] for i in range(d)]
        for j in range(1, d + 1):
            xp = sum(C[r, j] * xs[r] for r in range(d + 1))
            defects.append((h * plant.ode(xs[j], Uk, tk + tau[j] * h) - xp) / DX)
            path_state(xs[j], tk + tau[j] * h)
        xend = sum(D[r] * xs[r] for r in range(d + 1))
    else:
        xs = rk4_states(plant.ode, Xk, Uk, tk, h, M)
        for m, x in enumerate(xs[:-1]):
            path_state(x, tk + (m + 1) * h / M)
        xend = xs[-1]
    defects.append((Xn - xend) / DX)
    for c in plant.constraints:   # input-dependent ones: state-only ones come with path_state
        if c.needs_inputs:
            add_path(c.fn(Xk, Uk, tk), np.array(c.lower), np.array(c.upper))
    path_state(Xk, tk, rates=False)  # left node (node rates are box bounds)
    energy = h * plant.effort(Xk, Uk)
    F = ca.Function("interval", [Xk_s, Xc_s, Uk_s, tk, h, Xn_s],
                    [ca.vertcat(*defects), ca.vertcat(*path) if path else ca.SX(0, 1), energy],
                    ["Xk", "Xc", "Uk", "tk", "h", "Xn"], ["defect", "path", "energy"])
    lo = np.concatenate(plo) if plo else np.zeros(0)
    up = np.concatenate(pup) if pup else np.zeros(0)
    return F, lo, up


def _tail_function(problem, plant, margins, sx):
    """SX function ``(X_N scaled, p) -> end conditions``: the error quaternion's vector part
    (= 0) and scalar part (>= 0, the ``+q_f`` representative), the final rate (= omega_f,
    scaled) and the cones at the final node. Returns ``(Function, lower, upper)``."""
    nx = plant.n_x
    XNs = ca.SX.sym("XN", nx)
    P = ca.SX.sym("p", nx + 4 + 3 + 1)
    qfp, wfp = P[nx:nx + 4], P[nx + 4:nx + 7]
    XN = XNs * ca.DM(sx)
    iq, iw = plant.x_layout["q_BN"], plant.x_layout["omega_B"]
    qerr = quat_error_expr(qfp, XN[iq])
    out = [qerr[0:3], qerr[3], (XN[iw] - wfp) / ca.DM(sx[iw])]
    lo = [np.zeros(3), [0.0], np.zeros(3)]
    up = [np.zeros(3), [np.inf], np.zeros(3)]
    for e, elo, ehi in _cone_exprs(problem, XN[iq], margins):  # cones hold at t_f too
        out.append(e)
        lo.append([elo])
        up.append([ehi])
    F = ca.Function("tail", [XNs, P], [ca.vertcat(*out)], ["XN", "p"], ["g"])
    return F, np.concatenate([np.ravel(a) for a in lo]), np.concatenate([np.ravel(a) for a in up])


def _block_functions(F, Ftail, *, nx, nu, d, free_time, sT, energy_weight, n_p):
    """The per-interval SX Jacobian and Lagrangian-Hessian functions of
    :func:`_structured_derivatives` (independent of the grid, so built once per problem and
    margins) and their sparsity patterns."""
    n_def, n_path = F.size1_out(0), F.size1_out(1)
    n_r = n_def + n_path
    nT = 1 if free_time else 0
    Xk, Xn = ca.SX.sym("Xk", nx), ca.SX.sym("Xn", nx)
    Xc, Uk = ca.SX.sym("Xc", nx * d), ca.SX.sym("Uk", nu)
    Ts, Tp = ca.SX.sym("Ts", nT), ca.SX.sym("Tp")
    sk, fk = ca.SX.sym("sk"), ca.SX.sym("fk")
    T = Ts[0] * sT if free_time else Tp
    defect, path, energy = F(Xk, Xc, Uk, T * sk, T * fk, Xn)
    rows = ca.vertcat(defect, path)
    v = ca.vertcat(Xk, Xc, Uk, Ts, Xn)
    Jb = ca.jacobian(rows, v)
    lam_r, sigma = ca.SX.sym("lam", n_r), ca.SX.sym("sigma")
    L = ca.dot(lam_r, rows) + sigma * energy_weight * energy
    Hb = ca.triu(ca.hessian(L, v)[0])
    args = [Xk, Xc, Uk, Ts, Xn, sk, fk, Tp]
    FJ = ca.Function("interval_jac", args, [ca.vertcat(*Jb.nonzeros())])
    FH = ca.Function("interval_hess", args + [lam_r, sigma],
                     [ca.vertcat(*Hb.nonzeros()) if Hb.nnz() else ca.SX(0, 1)])
    XNs, Pt = ca.SX.sym("XN", nx), ca.SX.sym("p", n_p)
    gt = Ftail(XNs, Pt)
    lam_t = ca.SX.sym("lam_t", gt.numel())
    Jt = ca.jacobian(gt, XNs)
    Ht = ca.triu(ca.hessian(ca.dot(lam_t, gt), XNs)[0])
    FJt = ca.Function("tail_jac", [XNs, Pt], [ca.vertcat(*Jt.nonzeros())])
    FHt = ca.Function("tail_hess", [XNs, Pt, lam_t],
                      [ca.vertcat(*Ht.nonzeros()) if Ht.nnz() else ca.SX(0, 1)])
    return {"FJ": FJ, "FH": FH, "FJt": FJt, "FHt": FHt, "n_def": n_def, "n_path": n_path,
            "J": Jb.sparsity().get_triplet(), "H": Hb.sparsity().get_triplet(),
            "Jt": Jt.sparsity().get_triplet(), "Ht": Ht.sparsity().get_triplet()}


def _structured_derivatives(blocks, *, N, nx, nu, d, free_time, frac, w, P, g, n_g):
    """``jac_g`` and ``hess_lag`` Functions for IPOPT assembled interval by interval.

    The constraint Jacobian and the Hessian of the Lagrangian of a multiple-shooting /
    collocation NLP are block-sparse: interval ``k`` couples only ``(X_k, Xc_k, U_k, X_{k+1})``
    and the final time. Their blocks are computed by small SX functions of one interval
    (symbolic Jacobian and Hessian of its constraints and Lagrangian, evaluated for all intervals
    at once through ``map``) and scattered into the global sparse matrices by a constant sparse
    matrix. This is the same exact Hessian CasADi would derive from the whole MX graph, at a
    fraction of the evaluation cost (the whole-graph Hessian needs one forward-over-reverse
    sweep of every interval per colour of the global sparsity, about 20 here).
    """
    n_def, n_path = blocks["n_def"], blocks["n_path"]
    n_r = n_def + n_path
    nT = 1 if free_time else 0
    FJ, FH, FJt, FHt = blocks["FJ"], blocks["FH"], blocks["FJt"], blocks["FHt"]

    # global indices of the block entries
    o_X = nT
    o_U = o_X + nx * (N + 1)
    o_C = o_U + nu * N
    k = np.arange(N)[:, None]

    def col_of(j):  # decision-vector index of block variable j for every interval (N,)
        if j < nx:
            return o_X + k[:, 0] * nx + j
        j -= nx
        if j < nx * d:
            return o_C + k[:, 0] * nx * d + j
        j -= nx * d
        if j < nu:
            return o_U + k[:, 0] * nu + j
        j -= nu
        if j < nT:
            return np.zeros(N, dtype=int)
        j -= nT
        return o_X + (k[:, 0] + 1) * nx + j

    def row_of(r):  # constraint index of block row r for every interval
        return r + k[:, 0] * n_def if r < n_def else n_def * N + k[:, 0] * n_path + (r - n_def)

    def scatter(n_rows, n_cols, entries, sym):
        """Sparsity of the sum of ``entries`` (lists of (row array, col array)) and the constant
        matrix that sums the stacked block nonzeros into its nonzeros (column-major)."""
        r = np.concatenate([e[0] for e in entries]).astype(np.int64)
        c = np.concatenate([e[1] for e in entries]).astype(np.int64)
        if sym:
            r, c = np.minimum(r, c), np.maximum(r, c)
        key = c * n_rows + r
        uniq, inv = np.unique(key, return_inverse=True)
        sp = ca.Sparsity.triplet(n_rows, n_cols, (uniq % n_rows).tolist(),
                                 (uniq // n_rows).tolist())
        Smat = ca.DM(ca.Sparsity.triplet(len(uniq), len(key), inv.tolist(),
                                         list(range(len(key)))), 1.0)
        return sp, Smat

    # Jacobian: block entries (interval-major: entry e of interval k is at k * nnz + e)
    jr, jc = blocks["J"]
    entries = [(np.stack([row_of(r) for r in jr], 1).ravel() if jr else np.zeros(0),
                np.stack([col_of(c) for c in jc], 1).ravel() if jc else np.zeros(0))]
    tr, tc = blocks["Jt"]
    entries.append((n_r * N + np.array(tr, dtype=int), o_X + N * nx + np.array(tc, dtype=int)))
    spJ, SJ = scatter(n_g, w.numel(), entries, False)
    hr, hc = blocks["H"]
    hentries = [(np.stack([col_of(r) for r in hr], 1).ravel() if hr else np.zeros(0),
                 np.stack([col_of(c) for c in hc], 1).ravel() if hc else np.zeros(0))]
    thr, thc = blocks["Ht"]
    hentries.append((o_X + N * nx + np.array(thr, dtype=int),
                     o_X + N * nx + np.array(thc, dtype=int)))
    spH, SH = scatter(w.numel(), w.numel(), hentries, True)

    # MX evaluation over the grid
    Xs = ca.reshape(w[o_X:o_U], nx, N + 1)
    Us = ca.reshape(w[o_U:o_C], nu, N)
    Xcs = ca.reshape(w[o_C:], nx * d, N)
    Tsm = ca.repmat(w[0:nT], 1, N)
    s_left = ca.DM(np.concatenate([[0.0], np.cumsum(frac)[:-1]])).T
    f_int = ca.DM(frac).T
    Tpm = ca.repmat(P[P.numel() - 1], 1, N)
    margs = [Xs[:, :N], Xcs, Us, Tsm, Xs[:, 1:], s_left, f_int, Tpm]
    nzJ = ca.vertcat(ca.vec(FJ.map(N)(*margs)), FJt(Xs[:, N], P))
    jac_fn = ca.Function("nlp_jac_g", [w, P], [g, ca.MX(spJ, ca.mtimes(SJ, nzJ))],
                         ["x", "p"], ["g", "jac_g_x"])
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
    lam_def = ca.reshape(lam_g[:n_def * N], n_def, N)
    lam_path = ca.reshape(lam_g[n_def * N:n_r * N], n_path, N)
    lam_rows = ca.vertcat(lam_def, lam_path)
    nzH = ca.vertcat(ca.vec(FH.map(N)(*margs, lam_rows, ca.repmat(lam_f, 1, N))),
                     FHt(Xs[:, N], P, lam_g[n_r * N:]))
    hess_fn = ca.Function("nlp_hess_l", [w, P, lam_f, lam_g],
                          [ca.MX(spH, ca.mtimes(SH, nzH))],
                          ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return jac_fn, hess_fn


def build_nlp(problem, plant, N: int, *, T_scale: float, w_scale: float,
              margins: dict | None = None, ipopt_options: dict | None = None,
              graph: str = "auto", fractions=None) -> SlewNLP:
    """Build the NLP for ``problem`` on ``N`` intervals.

    ``T_scale`` (s) and ``w_scale`` (rad/s) are typical magnitudes of the final time and body
    rate used for scaling; ``margins`` (constraint name as in
    :class:`~attopt.mpc.slew.verify.Verification` -> amount in the constraint's unit) tightens
    cones, rate limits and state-only plant constraints inside the intervals (used when the
    between-node check of a previous solve found a violation). ``graph``: ``'sx'`` inlines every interval
    (fastest iterations, slower to build), ``'mx'`` maps one interval function over the grid
    (fast to build); ``'auto'`` takes SX up to 40 intervals. ``fractions`` (N values summing
    to 1) gives a non-uniform grid, interval ``k`` lasting ``fractions[k] * t_f``; default
    uniform.
    """
    import time
    t0 = time.perf_counter()
    opts = problem.solver
    obj = problem.objective
    free_time = obj.kind is not ObjectiveKind.MINIMUM_ENERGY
    nx, nu = plant.n_x, plant.n_u
    d = opts.collocation_degree if opts.method is Method.COLLOCATION else 0
    M = opts.substeps if not d else 1
    if graph == "auto":
        graph = "structured"
    use_mx = graph in ("mx", "structured")
    S = ca.MX if use_mx else ca.SX

    # --- scaling ----------------------------------------------------------------------------
    xl, xu = plant.x_layout.lower, plant.x_layout.upper
    ul, uu = plant.u_layout.lower, plant.u_layout.upper
    sx = np.where(np.isfinite(xl) & np.isfinite(xu), np.maximum(np.abs(xl), np.abs(xu)), 1.0)
    sx[plant.x_layout["omega_B"]] = w_scale
    sx[plant.x_layout["q_BN"]] = 1.0
    su = np.where(np.isfinite(ul) & np.isfinite(uu), np.maximum(np.abs(ul), np.abs(uu)), 1.0)
    sT = T_scale if free_time else 1.0

    margins = dict(margins or {})
    ew = {ObjectiveKind.MINIMUM_TIME: 0.0, ObjectiveKind.MINIMUM_ENERGY: 1.0}.get(
        obj.kind, obj.energy_weight / sT if obj.kind is ObjectiveKind.WEIGHTED else 0.0)
    key = (id(problem), id(plant), d, M, tuple(sorted(margins.items())), sx.tobytes(),
           su.tobytes(), free_time, float(sT), float(ew))
    hit = _BLOCK_CACHE.get(key)
    if hit is not None and hit[0] is problem and hit[1] is plant:
        _BLOCK_CACHE.move_to_end(key)
        F, plo, pup, Ftail, tlo, tup, blocks = hit[2]
    else:
        F, plo, pup = _interval_function(problem, plant, d, M, margins, sx, su)
        Ftail, tlo, tup = _tail_function(problem, plant, margins, sx)
        blocks = _block_functions(F, Ftail, nx=nx, nu=nu, d=d, free_time=free_time, sT=sT,
                                  energy_weight=ew, n_p=nx + 8)
        _BLOCK_CACHE[key] = (problem, plant, (F, plo, pup, Ftail, tlo, tup, blocks))
        while len(_BLOCK_CACHE) > 16:
            _BLOCK_CACHE.popitem(last=False)
    n_def = F.size1_out(0)

    # --- variables --------------------------------------------------------------------------
    Ts = S.sym("T", 1 if free_time else 0)
    Xs = S.sym("X", nx, N + 1)
    Us = S.sym("U", nu, N)
    Xcs = S.sym("Xc", nx * d, N)
    P = S.sym("p", nx + 4 + 3 + 1)  # x0, q_f, omega_f, T_fixed
    Tfix = P[nx + 7]
    T = Ts[0] * sT if free_time else Tfix
    frac = np.full(N, 1.0 / N) if fractions is None else np.asarray(fractions, dtype=float)
    if frac.shape != (N,) or np.any(frac <= 0) or abs(frac.sum() - 1) > 1e-12:
        raise ValueError("fractions must be N positive values summing to 1")
    hk = T * ca.DM(frac).T  # 1 x N interval lengths
    tk = T * ca.DM(np.concatenate([[0.0], np.cumsum(frac)[:-1]])).T
    if use_mx:
        Fm = F.map(N)
        defect, path, energy = Fm(Xs[:, :N], Xcs, Us, tk, hk, Xs[:, 1:])
        energy = ca.sum2(energy)
    else:
        outs = [F(Xs[:, k], Xcs[:, k], Us[:, k], tk[k], hk[k], Xs[:, k + 1]) for k in range(N)]
        defect = ca.horzcat(*[o[0] for o in outs])
        path = ca.horzcat(*[o[1] for o in outs])
        energy = sum(o[2] for o in outs)
    g = [ca.vec(defect)]
    lbg = [np.zeros(n_def * N)]
    ubg = [np.zeros(n_def * N)]
    if plo.size:
        g.append(ca.vec(path))
        lbg.append(np.tile(plo, N))
        ubg.append(np.tile(pup, N))
    g.append(Ftail(Xs[:, N], P))
    lbg.append(tlo)
    ubg.append(tup)

    if obj.kind is ObjectiveKind.MINIMUM_TIME:
        J = Ts[0]
    elif obj.kind is ObjectiveKind.MINIMUM_ENERGY:
        J = energy
    else:
        J = (obj.time_weight * T + obj.energy_weight * energy) / sT

    w = ca.vertcat(Ts, ca.vec(Xs), ca.vec(Us), ca.vec(Xcs))
    n_w = w.numel()
    rl = problem.rate_limit
    wmax = rl.max_rad_s if (rl is not None and rl.max_rad_s is not None) else None
    lbT = [1e-3 / sT] if free_time else []
    ubT = [(obj.max_final_time_s / sT) if obj.max_final_time_s else 1e3] if free_time else []
    xl_s, xu_s = xl / sx, xu / sx
    if wmax is not None:
        # a tightening margin narrows the node bounds too: with one RK4 step per interval the
        # nodes are the only points where the rate is constrained, and the rate overshoots
        # between them on a rate-limited arc (piecewise-constant torque)
        iw = plant.x_layout["omega_B"]
        wm = np.maximum(wmax - margins.get("rate_limit", 0.0), 0.0)
        xl_s[iw] = -wm / sx[iw]
        xu_s[iw] = wm / sx[iw]
    lbx = np.concatenate([lbT, np.tile(xl_s, N + 1), np.tile(ul / su, N),
                          np.tile(xl_s, N * d) if d else np.zeros(0)])
    ubx = np.concatenate([ubT, np.tile(xu_s, N + 1), np.tile(uu / su, N),
                          np.tile(xu_s, N * d) if d else np.zeros(0)])

    nlp = {"x": w, "p": P, "f": J, "g": ca.vertcat(*g)}
    ipopt = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
             "ipopt.max_iter": opts.max_iterations, "ipopt.tol": opts.tolerance,
             "ipopt.acceptable_tol": 1e3 * opts.tolerance, "ipopt.mu_strategy": "adaptive",
             "ipopt.linear_solver": "mumps"}
    if logging.getLogger("attopt.ipopt").isEnabledFor(logging.DEBUG):  # attopt -vv
        ipopt.update({"ipopt.print_level": 5, "print_time": True})
    ipopt.update(ipopt_options or {})
    if graph == "structured":
        jac_fn, hess_fn = _structured_derivatives(
            blocks, N=N, nx=nx, nu=nu, d=d, free_time=free_time, frac=frac, w=w, P=P,
            g=nlp["g"], n_g=nlp["g"].numel())
        ipopt.update({"jac_g": jac_fn, "hess_lag": hess_fn})
    solver = ca.nlpsol("slew", "ipopt", nlp, ipopt)
    return SlewNLP(solver, N, free_time, nx, nu, d, sx, su, sT, lbx, ubx,
                   np.concatenate([np.ravel(a) for a in lbg]),
                   np.concatenate([np.ravel(a) for a in ubg]), n_w,
                   time.perf_counter() - t0, frac, n_def, int(plo.size))

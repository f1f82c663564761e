r"""Real-time iteration (RTI): one Gauss-Newton SQP iteration per control step.

This docstring is the exact specification of the RTI (a C implementation reproduces it).
Notation of :mod:`attopt.mpc.nmpc.formulation`: ``F``, residuals ``r_s, r_e, r_u``, stage
constraints ``h``, node constraints ``c``, soft constraints ``cs``, sizes ``n_x, n_u, n_r, n_h,
n_c, n_s``, horizon ``N``. Arrays are row-major numpy; ``k`` indexes nodes/intervals.

**Linearisation point.** ``z = (xbar_0..xbar_N, ubar_0..ubar_{N-1})`` and the parameters
``p_k = [t0 + k dt, x_ref(t0 + k dt), u_ref(t0 + k dt)]``, k = 0..N, sampled from the reference
by the controller at the node times of the step that will use them.

**Preparation** (does not need the measured state):

1. For k = 0..N-1 evaluate ``stage(xbar_k, ubar_k, p_k, xbar_{k+1})`` giving ``A_k = dF/dx``,
   ``B_k = dF/du``, the defect ``d_k = F(xbar_k, ubar_k, p_k) - xbar_{k+1}``, ``r_k = r_s``,
   ``Rx_k``, ``ru_k = r_u``, ``Ru_k``, ``h_k``, ``Hx_k``, ``Hu_k``; for k = 1..N
   ``node(xbar_k, p_k)`` giving ``re_k = r_e``, ``Rex_k``, ``c_k``, ``Cx_k``, ``cs_k``,
   ``CSx_k``. (One SX function, ``functions['prepare']``, returns all of them; steps 1-5
   together are the MX function ``functions['condensed_qp']``, equal to the numpy
   :class:`Condenser` to rounding.)
2. Condensing. With ``n_col = n_x + N n_u + 1`` define ``G_k`` (n_x x n_col) by ``G_0 = [I, 0,
   0]`` and ``G_{k+1} = A_k G_k + [0, E_k(B_k), d_k]`` where ``E_k(B_k)`` puts ``B_k`` in the
   columns ``n_x + k n_u .. n_x + (k+1) n_u``. Then, for ``zeta = [dx0; dU; 1]``
   (``dx0 = x0 - xbar_0``, ``dU = [du_0..du_{N-1}]``) the linearised shooting states are
   ``dx_k = G_k zeta`` (``x_k = xbar_k + dx_k``).
3. Cost rows ``M_k = R_k G_k + [0, 0, rr_k]`` for k = 1..N with ``(R_k, rr_k) = (Rx_k, r_k)``
   for k < N and ``(Rex_N, re_N)`` at N; stack them as ``M`` (N n_r x n_col) and ``Q = M^T M``.
   With ``iU`` the dU columns, ``iX`` the dx0 columns and ``c`` the last column:
   ``H_U = 2 Q[iU, iU] + 2 blkdiag(Ru_k^T Ru_k)``, ``g_U = 2 Q[iU, c] + 2 [Ru_k^T ru_k]_k``,
   ``G_U = 2 Q[iU, iX]`` (gradient sensitivity to dx0).
4. QP variables ``v = [dU (N n_u); s (N n_s, node-major: s_{k,j} at (k-1) n_s + j)]``,
   ``H = blkdiag(H_U, 2 eps I)``, ``g0 = [g_U; rho 1]``, ``G_x = [G_U; 0]`` (rho, eps:
   ``spec.soft_penalty``, ``spec.soft_quadratic``).
5. Simple bounds ``u_lo - ubar_k <= du_k <= u_up - ubar_k`` and ``0 <= s``.
   General rows ``L = [L_h; L_c; L_s]``, each a row block ``K`` over ``n_col`` plus slack columns:
   ``L_h,k = Hx_k G_k + [0, E_k(Hu_k), h_k]`` (k = 0..N-1), bounds ``[h_lo, h_up]``;
   ``L_c,k = Cx_k G_k + [0, 0, c_k]`` (k = 1..N), bounds ``[c_lo, c_up]``;
   ``L_s,k = CSx_k G_k + [0, 0, cs_k]`` with ``-1`` on the slack columns of node k, bounds
   ``[-inf, cs_up]``. Write ``L = [L_X | L_U | l | L_S]``; the QP rows are ``[L_U, L_S] v`` with
   ``lb0 = lo - l``, ``ub0 = up - l`` and the sensitivity ``E = L_X`` (rows with both bounds
   infinite are dropped).

**Feedback** (after the state ``x0`` is known): align the quaternion sign,
``x0[q] <- -x0[q]`` if ``x0[q] . xbar_0[q] < 0`` (the model is invariant under ``q -> -q``);
``dx0 = x0 - xbar_0``; solve

    min_v 1/2 v^T H v + (g0 + G_x dx0)^T v
    s.t.  lbU <= dU <= ubU,  0 <= s,  lb0 - E dx0 <= [L_U, L_S] v <= ub0 - E dx0.

Apply ``u = clip(ubar_0 + du_0, u_lo, u_up)``. The full step updates the iterate:
``x_k <- xbar_k + G_k zeta``, ``u_k <- ubar_k + du_k`` (this is ``x_pred``/``u_pred``).

**Shift / warm start** for the next step: ``xbar'_k = x_{k+1}`` (k = 0..N-1), ``xbar'_N =
x_N``; ``ubar'_k = u_{k+1}`` (k = 0..N-2), ``ubar'_{N-1} = u_{N-1}``; parameters re-sampled at
``t0 + dt``. First step (and after ``reset``): ``xbar_k = x0`` (k = 0..N), ``ubar_k =
clip(u_ref(t0 + k dt), u_lo, u_up)``. After a fallback step (:mod:`.controller`): with the
shifted plan, ``xbar``/``ubar`` are that plan shifted once more; with the safe law ``u_s``,
``xbar_k = x0`` and ``ubar_k = u_s``. If the feedback time differs from the prepared time, the
plan is shifted to the nearest node and the preparation redone before the QP.

**KKT residual** reported: ``max(|H_U dU|_inf, max_k |d_k|_inf, |dx0|_inf, hard violation at
z)`` (at the linearisation point, with the QP's multipliers the stationarity residual of the
step variables equals ``-H_U dU``; the slacks ``s`` are absolute variables, not steps); it
vanishes at a KKT point of the NLP. The Gauss-Newton SQP repeats preparation + feedback with
the same ``x0`` (no shift, full steps) until it, or the step ``max(|dU|_inf, |dX|_inf)``, is
below ``spec.tolerance`` (at most ``spec.max_iterations`` iterations).

The sparse backends (HPIPM, OSQP) solve the same QP without condensing,
:mod:`attopt.mpc.nmpc.qp`.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt.mpc.nmpc.compiled import FastCall, compiled

__all__ = ["RTIData", "prepare_function", "condensed_qp_function", "Condenser"]

_VECTORS = frozenset({"d", "r", "ru", "h", "re", "c", "cs"})


def prepare_function(form) -> ca.Function:
    """One SX ``Function('prepare', [Xbar (n_x, N+1), Ubar (n_u, N), P (n_p, N+1)], [...])``
    with the stage and node linearisations of the whole horizon stacked horizontally:
    ``A (n_x, N n_x), B (n_x, N n_u), d (n_x, N), r (n_r, N), Rx (n_r, N n_x), ru (n_u, N),
    Ru (n_u, N n_u), h (n_h, N), Hx (n_h, N n_x), Hu (n_h, N n_u)`` for k = 0..N-1 and
    ``re, Rex, c, Cx, cs, CSx`` for nodes k = 1..N (same shapes pattern)."""
    N, nx, nu, npar = form.N, form.n_x, form.n_u, form.n_p
    X, U, P = ca.SX.sym("Xbar", nx, N + 1), ca.SX.sym("Ubar", nu, N), ca.SX.sym("P", npar, N + 1)
    st = [form.stage(X[:, k], U[:, k], P[:, k], X[:, k + 1]) for k in range(N)]
    nd = [form.node(X[:, k], P[:, k]) for k in range(1, N + 1)]
    outs = [ca.horzcat(*[s[i] for s in st]) for i in range(10)]
    outs += [ca.horzcat(*[s[i] for s in nd]) for i in range(6)]
    names = ["A", "B", "d", "r", "Rx", "ru", "Ru", "h", "Hx", "Hu",
             "re", "Rex", "c", "Cx", "cs", "CSx"]
    return ca.Function("prepare", [X, U, P], outs, ["Xbar", "Ubar", "P"], names)


def condensed_qp_function(form, prepare: ca.Function | None = None) -> ca.Function:
    """Preparation steps 1-5 as one MX ``Function('condensed_qp', [Xbar, Ubar, P], [H, g0, Gx,
    L, lb0, ub0, E, lbv, ubv, G])`` (shapes as :class:`RTIData`, ``G`` stacked as
    ((N+1) n_x, n_col)); the same maths as :class:`Condenser` (numpy), for code generation."""
    f = form
    N, nx, nu, ns, npar = f.N, f.n_x, f.n_u, f.n_s, f.n_p
    prepare = prepare or prepare_function(form)
    X, U, P = ca.MX.sym("Xbar", nx, N + 1), ca.MX.sym("Ubar", nu, N), ca.MX.sym("P", npar, N + 1)
    o = dict(zip(prepare.name_out(), prepare(X, U, P)))
    nc = nx + N * nu + 1

    def blk(name, k, m):
        return o[name][:, k * m:(k + 1) * m]

    G = [ca.horzcat(ca.MX.eye(nx), ca.MX(nx, N * nu + 1))]
    for k in range(N):
        ins = ca.horzcat(ca.MX(nx, nx + k * nu), blk("B", k, nu), ca.MX(nx, (N - k - 1) * nu),
                         o["d"][:, k])
        G.append(blk("A", k, nx) @ G[k] + ins)
    e_c = ca.horzcat(ca.MX(1, nc - 1), ca.MX.ones(1, 1))
    M = []
    for k in range(1, N + 1):
        R, rr = (blk("Rx", k, nx), o["r"][:, k]) if k < N else (blk("Rex", N - 1, nx),
                                                               o["re"][:, N - 1])
        M.append(R @ G[k] + rr @ e_c)
    M = ca.vertcat(*M)
    Q = M.T @ M
    iX, iU = list(range(nx)), list(range(nx, nx + N * nu))
    RtR = ca.diagcat(*[blk("Ru", k, nu).T @ blk("Ru", k, nu) for k in range(N)])
    Rtr = ca.vertcat(*[blk("Ru", k, nu).T @ o["ru"][:, k] for k in range(N)])
    HU = 2 * Q[iU, iU] + 2 * RtR
    gU = 2 * Q[iU, nc - 1] + 2 * Rtr
    H = ca.diagcat(HU, 2 * f.eps * ca.MX.eye(N * ns)) if ns else HU
    g0 = ca.vertcat(gU, f.rho * ca.MX.ones(N * ns, 1))
    Gx = ca.vertcat(2 * Q[iU, iX], ca.MX(N * ns, nx))
    rows = []
    for k in range(N):
        if f.n_h:
            Hu = ca.horzcat(ca.MX(f.n_h, nx + k * nu), blk("Hu", k, nu),
                            ca.MX(f.n_h, (N - k - 1) * nu), o["h"][:, k])
            rows.append((blk("Hx", k, nx) @ G[k] + Hu, None))
    for k in range(1, N + 1):
        if f.n_c:
            rows.append((blk("Cx", k - 1, nx) @ G[k] + o["c"][:, k - 1] @ e_c, None))
    for k in range(1, N + 1):
        if ns:
            rows.append((blk("CSx", k - 1, nx) @ G[k] + o["cs"][:, k - 1] @ e_c, k))
    Lfull, Ls = [], []
    for r, k in rows:
        Lfull.append(r)
        S = ca.DM(r.size1(), N * ns)
        if k is not None:
            for j in range(ns):
                S[j, (k - 1) * ns + j] = -1.0
        Ls.append(S)
    keep = Condenser.keep_mask(form)
    idx = [int(i) for i in np.flatnonzero(keep)]
    Lf = ca.vertcat(*Lfull)[idx, :] if Lfull else ca.MX(0, nc)
    LS = ca.vertcat(*Ls)[idx, :] if Ls else ca.DM(0, N * ns)
    lo, up = Condenser.row_bounds(form)
    l = Lf[:, nc - 1]
    L = ca.horzcat(Lf[:, iU], LS)
    lbv = ca.vertcat(ca.vec(ca.repmat(ca.DM(f.u_lo), 1, N) - U), ca.DM.zeros(N * ns))
    ubv = ca.vertcat(ca.vec(ca.repmat(ca.DM(f.u_up), 1, N) - U), ca.DM.inf(N * ns))
    return ca.Function("condensed_qp", [X, U, P],
                       [H, g0, Gx, L, ca.DM(lo[keep]) - l, ca.DM(up[keep]) - l, Lf[:, iX], lbv,
                        ubv, ca.vertcat(*G)],
                       ["Xbar", "Ubar", "P"],
                       ["H", "g0", "Gx", "L", "lb0", "ub0", "E", "lbv", "ubv", "G"])


@dataclass
class RTIData:
    """The condensed QP of one preparation (see module docstring for every symbol)."""

    H: np.ndarray
    g0: np.ndarray
    Gx: np.ndarray
    L: np.ndarray
    lb0: np.ndarray
    ub0: np.ndarray
    E: np.ndarray
    lbv: np.ndarray
    ubv: np.ndarray
    G: np.ndarray  # (N+1, n_x, n_col)
    d_max: float
    viol: float
    fast: object = None  # engine-specific data of the preparation (qp.DenseEngine)


class Condenser:
    """Numpy condensing of the horizon linearisation (module docstring, steps 2-5).

    One compiled call (:func:`prepare_function`'s stage and node functions mapped over the
    horizon) returns, already in the layout of the products below, per stage ``[A_k, B_k,
    d_k]``, the cost rows ``[R_k, 0, rr_k]`` of node k+1, the constraint rows ``[Hx_k, Hu_k,
    h_k]`` and ``[Cx, 0, c; CSx, 0, cs]`` of node k+1 and ``2 Ru_k^T Ru_k``, ``2 Ru_k^T ru_k``
    (the same quantities as ``prepare``, rearranged). With the augmented ``Gh_k = [G_k; S_k;
    e_c]`` (``S_k`` selects the ``du_k`` columns, ``e_c`` the constant column) every product
    is a batched matmul: ``G_{k+1} = [A_k, B_k, d_k] Gh_k`` (the one sequential loop, N
    small products), ``M = [R, 0, rr] Gh``, ``L = [Cx, 0, c] Gh``; then one BLAS product
    ``2 M[:, iU]^T M`` gives ``H_U - 2 blkdiag(Ru^T Ru)``, ``g_U - 2 Ru^T ru`` and ``G_U``."""

    def __init__(self, form, compile: bool = True):
        self.form = form
        f = prepare_function(form)
        self.prepare = f
        N, nx, nu, nr = form.N, form.n_x, form.n_u, form.n_r
        nh, nc_, ns = form.n_h, form.n_c, form.n_s
        self._na = na = nx + nu + 1
        # the stage/node pieces rearranged into the layouts used below (same SX expressions)
        x, u, p, xn = (ca.SX.sym(n, *form.stage.size_in(i))
                       for i, n in enumerate(form.stage.name_in()))
        A, B, d, r, Rx, ru, Ru, h, Hx, Hu = form.stage(x, u, p, xn)
        pn = ca.SX.sym("p_next", form.n_p)  # node k+1: x_next with p_{k+1}
        re_, Rex, c, Cx, cs, CSx = form.node(xn, pn)
        z_u = ca.SX(nr, nu)
        rs_n, Rxs_n = form.stage(xn, u, pn, xn)[3:5]  # stage cost rows of node k+1 (no u)
        rows_c = ca.vertcat(ca.horzcat(Cx, ca.SX(nc_, nu), c), ca.horzcat(CSx, ca.SX(ns, nu), cs))
        per_stage = ca.Function("condense_stage", [x, u, p, xn, pn], [
            ca.horzcat(A, B, d).T,                     # (na, nx)  -> row-major [A B d]
            ca.horzcat(Rxs_n, z_u, rs_n).T,            # (na, nr)  cost rows of node k+1 < N
            ca.horzcat(Rex, z_u, re_).T,               # (na, nr)  terminal rows of node k+1
            ca.horzcat(Hx, Hu, h).T,                   # (na, nh)
            rows_c.T,                                  # (na, nc + ns)
            2 * Ru.T @ Ru, 2 * Ru.T @ ru])
        X, U, P = (ca.MX.sym(n, *f.size_in(i)) for i, n in enumerate(f.name_in()))
        fn = compiled(per_stage) if compile else per_stage
        outs = fn.map(N, "serial")(X[:, :N], U, P[:, :N], X[:, 1:], P[:, 1:])
        outs = list(outs)  # cost rows: the stage rows of nodes 1..N-1, the terminal ones at N
        outs[1] = ca.horzcat(outs[1][:, :(N - 1) * nr], outs[2][:, (N - 1) * nr:])
        outs[2] = ca.MX(na, 0)
        outs = [ca.vec(ca.densify(o)) for o in outs]
        self._packed = FastCall(ca.Function("prepare_packed", [X, U, P], [ca.vertcat(*outs)]))
        sizes = [na * nx, na * nr, 0, na * nh, na * (nc_ + ns), nu * nu, nu]
        offs = np.cumsum([0] + [N * s for s in sizes])
        self._sl = [slice(int(offs[i]), int(offs[i + 1])) for i in range(len(sizes))]
        self.n_col = ncol = nx + N * nu + 1
        self.n_v = n_v = N * nu + N * ns
        lo, up = self.row_bounds(form)
        self.keep = keep = self.keep_mask(form)
        self.lo, self.up = lo[keep], up[keep]
        self.iX = slice(0, nx)
        self.iU = slice(nx, nx + N * nu)
        # docstring row order [h (k=0..N-1); c (k=1..N); cs (k=1..N)] -> rows of the batched
        # products: Lh (N*nh) then the node rows Lcs (N*(nc+ns), node-major [c; cs] per node)
        order = list(range(N * nh))
        order += [N * nh + k * (nc_ + ns) + j for k in range(N) for j in range(nc_)]
        order += [N * nh + k * (nc_ + ns) + nc_ + j for k in range(N) for j in range(ns)]
        self._rows = np.asarray(order, dtype=np.intp)[keep]
        self._rows_identity = bool(np.array_equal(self._rows, np.arange(len(order))))
        m = self._rows.size
        # augmented recursion buffer: Gh[k] = [G_k; S_k; e_c]
        self._Gh0 = np.zeros((N + 1, na, ncol))
        self._Gh0[0, :nx, :nx] = np.eye(nx)
        for k in range(N + 1):
            if k < N:
                self._Gh0[k, nx:nx + nu, nx + k * nu:nx + (k + 1) * nu] = np.eye(nu)
            self._Gh0[k, -1, -1] = 1.0
        self._Hs = 2 * form.eps * np.eye(N * ns)
        self._gs = np.full(N * ns, form.rho)
        self._n_hc = N * (nh + nc_)
        kh = keep[:self._n_hc]
        self._n_hc_kept = int(kh.sum())
        lo_hc, up_hc = lo[:self._n_hc][kh], up[:self._n_hc][kh]
        self._lo_hc_kept, self._up_hc_kept = lo_hc, up_hc
        full = np.zeros((N * (nh + nc_) + N * ns, N * ns))
        full[N * (nh + nc_):] = -np.eye(N * ns)
        self._slack_rows_kept = full[keep]
        self._u_lo, self._u_up = np.tile(form.u_lo, N), np.tile(form.u_up, N)
        self._slack0 = np.zeros(N * ns)
        self._slack_inf = np.full(N * ns, np.inf)
        self._m = m
        # flat indices in H (C order) of the N diagonal nu x nu blocks, in the order of the
        # compiled 2 Ru^T Ru outputs (column-major per block; the blocks are symmetric)
        kk, jj, ii = np.meshgrid(np.arange(N), np.arange(nu), np.arange(nu), indexing="ij")
        self._bd = ((kk * nu + ii) * n_v + kk * nu + jj).ravel()

    @staticmethod
    def row_bounds(form):
        """Bounds of all general rows (before dropping): h (k = 0..N-1), c, cs (k = 1..N)."""
        N = form.N
        lo = np.concatenate([np.tile(form.h_lo, N), np.tile(form.c_lo, N),
                             np.full(N * form.n_s, -np.inf)])
        up = np.concatenate([np.tile(form.h_up, N), np.tile(form.c_up, N),
                             np.tile(form.cs_up, N)])
        return lo, up

    @staticmethod
    def keep_mask(form):
        """Rows kept in the QP: those with at least one finite bound."""
        lo, up = Condenser.row_bounds(form)
        return np.isfinite(lo) | np.isfinite(up)

    def evaluate(self, Xbar, Ubar, P):
        """Stacked linearisations of :func:`prepare_function` as a dict of (N, rows, cols)
        arrays (names of ``prepare``; vectors as (N, rows)). For inspection: :meth:`condense`
        uses the compiled rearranged call directly."""
        o = dict(zip(self.prepare.name_out(), self.prepare(Xbar.T, Ubar.T, P.T)))
        N = self.form.N
        out = {}
        for nm, v in o.items():
            a = np.asarray(v)
            if nm in _VECTORS:
                out[nm] = a.T.copy()
            else:
                m = a.shape[1] // N
                out[nm] = a.reshape(a.shape[0], N, m).transpose(1, 0, 2).copy()
        return out

    def condense(self, Xbar, Ubar, P) -> RTIData:
        """Preparation steps 1-5 of the module docstring at the linearisation point."""
        f = self.form
        N, nx, ns, nr = f.N, f.n_x, f.n_s, f.n_r
        na, n_v, ncol, NU = self._na, self.n_v, self.n_col, N * f.n_u
        flat = self._packed(Xbar.T, Ubar.T, P.T)[0]
        if not np.isfinite(flat).all():
            from attopt.errors import NonFiniteError
            raise NonFiniteError("the model produced non-finite values in the preparation")
        sl = self._sl
        At = flat[sl[0]].reshape(N, nx, na)        # [A_k, B_k, d_k]
        Gh = np.empty_like(self._Gh0)  # [G_k; S_k; e_c]: G_0 and the selector rows constant
        Gh[0, :nx] = self._Gh0[0, :nx]
        Gh[:, nx:] = self._Gh0[:, nx:]
        G = Gh[:, :nx]
        for k in range(N):  # G_{k+1} = A_k G_k + [0, E_k(B_k), d_k]
            np.dot(At[k], Gh[k], out=G[k + 1])  # G[k + 1] is C-contiguous
        M = np.matmul(flat[sl[1]].reshape(N, nr, na), Gh[1:]).reshape(N * nr, ncol)
        MU = M[:, nx:nx + NU]
        QU = MU.T @ M  # (NU, ncol): [G_U/2 | H_U/2 - RtR | . | g_U/2 - Rtr]
        QU *= 2.0
        if ns:
            H = np.zeros((n_v, n_v))
            H[:NU, :NU] = QU[:, nx:nx + NU]
        else:
            H = QU[:, nx:nx + NU].copy()
        Hf = H.reshape(-1)
        Hf[self._bd] += flat[sl[5]]
        g0 = np.empty(n_v)
        np.add(QU[:, -1], flat[sl[6]], out=g0[:NU])
        if ns:
            Gx = np.zeros((n_v, nx))
            Gx[:NU] = QU[:, :nx]
        else:
            Gx = QU[:, :nx]
        if ns:
            H[NU:, NU:] = self._Hs
            g0[NU:] = self._gs
        # general rows
        parts = []
        if f.n_h:
            parts.append(np.matmul(flat[sl[3]].reshape(N, f.n_h, na), Gh[:N]).reshape(-1, ncol))
        if f.n_c or ns:
            parts.append(np.matmul(flat[sl[4]].reshape(N, f.n_c + ns, na),
                                   Gh[1:]).reshape(-1, ncol))
        if parts:
            Lall = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=0)
            Lfull = Lall if self._rows_identity else Lall[self._rows]
        else:
            Lfull = np.zeros((0, ncol))
        if ns:
            Lv = np.empty((self._m, n_v))
            Lv[:, :NU] = Lfull[:, nx:nx + NU]
            Lv[:, NU:] = self._slack_rows_kept
        else:
            Lv = Lfull[:, nx:nx + NU]
        lval = Lfull[:, -1]
        # hard violation at the linearisation point (each row's constant = its value at z)
        hv = lval[:self._n_hc_kept]
        ub = Ubar.ravel()
        lb_u = self._u_lo - ub
        ub_u = self._u_up - ub
        viol = max(0.0, float((self._lo_hc_kept - hv).max(initial=0.0)),
                   float((hv - self._up_hc_kept).max(initial=0.0)),
                   float((-ub_u).max(initial=0.0)), float(lb_u.max(initial=0.0)))
        d_max = float(np.abs(At[:, :, -1]).max(initial=0.0))
        if ns:
            lbv, ubv = np.concatenate([lb_u, self._slack0]), np.concatenate([ub_u,
                                                                            self._slack_inf])
        else:
            lbv, ubv = lb_u, ub_u
        return RTIData(H=H, g0=g0, Gx=Gx, L=Lv, lb0=self.lo - lval, ub0=self.up - lval,
                       E=Lfull[:, :nx], lbv=lbv, ubv=ubv, G=G,
                       d_max=d_max, viol=viol)

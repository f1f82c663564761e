"""The NMPC's open-loop OCP as one NLP for the fully converged solvers (IPOPT, ``sqpmethod``
with the exact or the Gauss-Newton Hessian).

Same formulation as the RTI (:mod:`attopt.mpc.nmpc.formulation`): decision variables
``w = [x_1..x_N, u_0..u_{N-1}, s_1..s_N]`` (``x_0`` is the parameter ``x0``), objective ``J``,
dynamics ``x_{k+1} = F(x_k, u_k, p_k)``, stage, node and soft constraints, input box and
``s >= 0``. Parameters ``[x0, P]`` with ``P`` the (n_p, N+1) node parameters (column-major).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from attopt.mpc.nmpc.spec import NMPCSolver

__all__ = ["OCPNLP"]

_DEBUG = False
_QPSOL = "qrqp"
_QPSOL_OPTIONS = {"qpoases": {"printLevel": "none", "error_on_fail": False, "sparse": False},
                  "daqp": {"error_on_fail": False},
                  "qrqp": {"print_iter": False, "print_header": False, "print_info": False,
                           "error_on_fail": False}}


class OCPNLP:
    """The NLP and its solver (``ipopt``; ``sqpmethod`` with the exact Hessian, or with the
    Gauss-Newton Hessian ``2 J_R^T J_R`` of the least-squares residuals ``R`` through the
    ``hess_lag`` option)."""

    def __init__(self, form, spec):
        f = form
        N, nx, nu, ns, npar = f.N, f.n_x, f.n_u, f.n_s, f.n_p
        X = ca.SX.sym("X", nx, N)
        U = ca.SX.sym("U", nu, N)
        S = ca.SX.sym("S", ns, N)
        x0 = ca.SX.sym("x0", nx)
        P = ca.SX.sym("P", npar, N + 1)
        Xa = ca.horzcat(x0, X)
        J = 0
        R = []  # least-squares residuals: J = |R|^2 + rho sum(S) (the Gauss-Newton Hessian)
        g, lbg, ubg = [], [], []
        for k in range(N):
            xk, uk, pk = Xa[:, k], U[:, k], P[:, k]
            r_s, _, r_u = f.residual(xk, uk, pk)
            if k >= 1:
                J += ca.sumsqr(r_s)
                R.append(r_s)
            J += ca.sumsqr(r_u)
            R.append(r_u)
            g.append(f.F(xk, uk, pk) - Xa[:, k + 1])
            lbg.append(np.zeros(nx)), ubg.append(np.zeros(nx))
            if f.n_h:
                g.append(f.stage_constraints(xk, uk, pk)), lbg.append(f.h_lo), ubg.append(f.h_up)
        for k in range(1, N + 1):
            xk, pk = Xa[:, k], P[:, k]
            if f.n_c:
                g.append(f.node_constraints(xk, pk)), lbg.append(f.c_lo), ubg.append(f.c_up)
            if ns:
                g.append(f.soft_constraints(xk, pk) - S[:, k - 1])
                lbg.append(np.full(ns, -np.inf)), ubg.append(f.cs_up)
        _, r_e, _ = f.residual(Xa[:, N], ca.DM.zeros(nu), P[:, N])
        J += ca.sumsqr(r_e) + f.rho * ca.sum1(ca.vec(S)) + f.eps * ca.sumsqr(S)
        R += [r_e, np.sqrt(f.eps) * ca.vec(S)]
        w = ca.vertcat(ca.vec(X), ca.vec(U), ca.vec(S))
        self.n_w = w.numel()
        pp = ca.vertcat(x0, ca.vec(P))
        G = ca.vertcat(*g)
        nlp = {"x": w, "p": pp, "f": J, "g": G}
        lam_g, lam_x = ca.SX.sym("lam_g", G.numel()), ca.SX.sym("lam_x", w.numel())
        grad_L = ca.gradient(J, w) + ca.jtimes(G, w, lam_g, True) + lam_x
        self._kkt = ca.Function("kkt", [w, pp, lam_g, lam_x], [grad_L, G],
                                ["w", "p", "lam_g", "lam_x"], ["grad_L", "g"])
        self.lbg = np.concatenate([np.ravel(a) for a in lbg])
        self.ubg = np.concatenate([np.ravel(a) for a in ubg])
        self.lbw = np.concatenate([np.full(nx * N, -np.inf), np.tile(f.u_lo, N), np.zeros(ns * N)])
        self.ubw = np.concatenate([np.full(nx * N, np.inf), np.tile(f.u_up, N),
                                   np.full(ns * N, np.inf)])
        self.form = f

        def stage_shift(n_blocks, m):  # block k <- block k+1, the last block kept
            idx = np.arange(n_blocks * m).reshape(n_blocks, m)
            return np.concatenate([idx[1:], idx[-1:]]).ravel()

        self._shift_x = np.concatenate([stage_shift(N, nx), N * nx + stage_shift(N, nu),
                                        N * (nx + nu) + stage_shift(N, ns)]).astype(np.intp)
        n1 = N * (nx + f.n_h)
        self._shift_g = np.concatenate([stage_shift(N, nx + f.n_h),
                                        n1 + stage_shift(N, f.n_c + ns)]).astype(np.intp)
        self._lam = self._solution_lam = None  # warm start (lam_x, lam_g): last solution's
        if spec.solver is NMPCSolver.IPOPT:
            opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                    "ipopt.tol": spec.tolerance, "ipopt.max_iter": spec.max_iterations,
                    "ipopt.linear_solver": "mumps", "error_on_fail": False}
            self.solver = ca.nlpsol("nmpc_ipopt", "ipopt", nlp, opts)
            # with multipliers to start from: IPOPT's warm-start initialisation
            warm = dict(opts, **{"ipopt.warm_start_init_point": "yes",
                                 "ipopt.warm_start_bound_push": 1e-6,
                                 "ipopt.warm_start_slack_bound_push": 1e-6,
                                 "ipopt.warm_start_mult_bound_push": 1e-6})
            self._warm_solver = ca.nlpsol("nmpc_ipopt_warm", "ipopt", nlp, warm)
        else:
            opts = {"qpsol": _QPSOL, "print_time": False, "print_header": False,
                    "print_iteration": _DEBUG, "print_status": False,
                    "qpsol_options": _QPSOL_OPTIONS[_QPSOL],
                    "max_iter": spec.max_iterations, "tol_pr": spec.tolerance,
                    "tol_du": spec.tolerance, "error_on_fail": False,
                    "hessian_approximation": "exact"}
            if spec.solver is NMPCSolver.SQPMETHOD_GAUSS_NEWTON:
                # sqpmethod's Hessian of the Lagrangian replaced by the Gauss-Newton one,
                # lam_f * 2 J_R^T J_R (no constraint curvature): CasADi takes a user Hessian
                # through the nlpsol option hess_lag (symmetric, full)
                Rv = ca.vertcat(*R)
                JR = ca.jacobian(Rv, w)
                lam_f, lam_gs = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", G.numel())
                H = lam_f * 2 * (JR.T @ JR)
                opts["hess_lag"] = ca.Function(
                    "nlp_hess_l", [w, pp, lam_f, lam_gs], [H],
                    ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
            self.solver = ca.nlpsol("nmpc_sqp", "sqpmethod", nlp, opts)
            self._warm_solver = self.solver
        self.kind = spec.solver

    def shift_warm_start(self) -> None:
        """Warm-start the next solve's multipliers with the last solution's, shifted by one
        stage like the primal plan (called when that solution is accepted)."""
        lam = getattr(self, "_solution_lam", None)
        if lam is not None and np.all(np.isfinite(lam[0])) and np.all(np.isfinite(lam[1])):
            self._lam = (lam[0][self._shift_x], lam[1][self._shift_g])

    def reset_warm_start(self) -> None:
        """Next solve from zero multipliers (after a reset or a fallback)."""
        self._lam = self._solution_lam = None

    def solve(self, x0, P, X_guess, U_guess, S_guess=None):
        """Solve for ``x0`` (n_x) and node parameters ``P`` (N+1, n_p) from a guess ``X_guess``
        (N+1, n_x; row 0 ignored), ``U_guess`` (N, n_u). Returns ``(X (N+1, n_x), U (N, n_u),
        S (N, n_s), success, status, iterations, kkt)`` with ``kkt`` the max of the
        Lagrangian gradient and the constraint violation at the solution (inf-norms)."""
        f = self.form
        N, nx, nu, ns = f.N, f.n_x, f.n_u, f.n_s
        S_guess = np.zeros((N, ns)) if S_guess is None else S_guess
        w0 = np.concatenate([np.asarray(X_guess)[1:].ravel(), np.asarray(U_guess).ravel(),
                             np.asarray(S_guess).ravel()])
        args = dict(x0=w0, p=np.concatenate([x0, np.asarray(P).ravel()]), lbx=self.lbw,
                    ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        solver = self.solver
        if self._lam is not None:
            args["lam_x0"], args["lam_g0"] = self._lam
            solver = self._warm_solver
        self._lam = self._solution_lam = None
        try:
            sol = solver(**args)
        except RuntimeError as err:
            return None, None, None, False, str(err), 0, np.inf
        st = solver.stats()
        w = np.asarray(sol["x"]).ravel()
        X = np.vstack([x0, w[:nx * N].reshape(N, nx)])
        U = w[nx * N:nx * N + nu * N].reshape(N, nu)
        S = w[nx * N + nu * N:].reshape(N, ns)
        gl, gv = (np.asarray(v).ravel() for v in self._kkt(sol["x"], args["p"], sol["lam_g"],
                                                            sol["lam_x"]))
        viol = np.maximum(np.maximum(self.lbg - gv, gv - self.ubg), 0.0)
        kkt = float(max(np.max(np.abs(gl), initial=0.0), np.max(viol, initial=0.0)))
        ok = bool(st.get("success", False))
        self._solution_lam = (np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        return X, U, S, ok, str(st.get("return_status", "")), int(st.get("iter_count", 0)), kkt

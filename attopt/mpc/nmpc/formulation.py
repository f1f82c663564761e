"""Symbolic NMPC formulation over a :class:`~attopt.dynamics.plant.Plant` (nothing re-modelled).

Multiple shooting on ``N`` intervals of ``dt``; stage dynamics ``F(x, u, p)``: ``rk4_substeps``
classical RK4 steps of ``plant.ode`` with ``u`` held (zero-order hold). The per-node parameter
``p = [t (s), x_ref (n_x), u_ref (n_u)]`` (``n_p = 1 + n_x + n_u``) carries the node time and the
reference (:mod:`attopt.mpc.nmpc.reference`).

Objective (no factor 1/2)::

    J = sum_{k=1}^{N-1} |r_s(x_k, p_k)|^2 + |r_e(x_N, p_N)|^2 + sum_{k=0}^{N-1} |r_u(u_k, p_k)|^2
        + rho sum s + eps sum s^2

with ``e(x, p) = [qe_v, omega_B - omega_ref, x_blk - x_ref_blk ...]``, ``qe = q_ref^-1 (x) q``
(:func:`attopt.dynamics.symbolic.quat_error_expr`), ``r_s = sqrt(W_s) e``, ``r_e = sqrt(W_e) e``
(stage / terminal weights of :class:`~attopt.mpc.nmpc.spec.NMPCWeights`) and
``r_u = sqrt(w_u) (u - u_ref)``. ``|qe_v|^2 = sin^2(theta/2)`` is a function of the rotation
angle only, so the cost and its Gauss-Newton model are sign invariant (no unwinding). The node-0
state term is a constant (``x_0`` is measured) and is left out.

Constraints:

* input box ``u_lo <= u_k <= u_up`` (``plant.u_layout`` bounds), k = 0..N-1;
* stage constraints ``h_lo <= h(x_k, u_k, p_k) <= h_up`` (plant path constraints that need the
  inputs, e.g. a wheel torque-speed line), k = 0..N-1;
* node constraints ``c_lo <= c(x_k, p_k) <= c_up`` at k = 1..N: finite actuator-state bounds
  (e.g. ``|h_w| <= h_max``), the body-rate limit, state-only plant constraints and the CMG
  singularity measure ``det(B^ B^T) >= m_min``;
* soft keep-out cones ``cs(x_k, p_k) - s_k <= cs_up``, ``s_k >= 0`` at k = 1..N with
  ``cs = (A_BN^T b_B) . d_N`` and ``cs_up = cos(half_angle + margin)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from attopt.dynamics.integrators import rk4_states
from attopt.dynamics.symbolic import quat_error_expr, quat_to_dcm_expr
from attopt.errors import SpecError

__all__ = ["Formulation", "build_formulation", "cmg_parts"]


@dataclass(frozen=True)
class Formulation:
    """Symbolic pieces of the NMPC (all SX ``casadi.Function`` objects, named inputs/outputs).

    Attributes
    ----------
    N, dt, n_x, n_u, n_p, n_r, n_h, n_c, n_s : sizes (n_r residuals e, n_h stage, n_c node,
        n_s soft constraints per node)
    F : ``F(x, u, p) -> x_next``
    residual : ``residual(x, u, p) -> (r_s, r_e, r_u)``
    stage_constraints : ``h(x, u, p) -> h``; ``h_lo``, ``h_up`` its bounds
    node_constraints : ``c(x, p) -> c``; ``c_lo``, ``c_up``
    soft_constraints : ``cs(x, p) -> cs``; ``cs_up``
    stage : ``stage(x, u, p, x_next) -> (A, B, d, r, Rx, ru, Ru, h, Hx, Hu)`` linearisation of
        one interval for the RTI (``d = F(x, u, p) - x_next``; ``r``/``Rx`` of the stage weights)
    node : ``node(x, p) -> (re, Rex, c, Cx, cs, CSx)`` (``re`` with the terminal weights)
    u_lo, u_up : input box
    names : labels of the node and soft constraints
    """

    N: int
    dt: float
    n_x: int
    n_u: int
    n_p: int
    n_r: int
    n_h: int
    n_c: int
    n_s: int
    F: ca.Function
    residual: ca.Function
    stage_constraints: ca.Function
    node_constraints: ca.Function
    soft_constraints: ca.Function
    stage: ca.Function
    node: ca.Function
    h_lo: np.ndarray
    h_up: np.ndarray
    c_lo: np.ndarray
    c_up: np.ndarray
    cs_up: np.ndarray
    u_lo: np.ndarray
    u_up: np.ndarray
    names: dict
    rho: float
    eps: float


def cmg_parts(plant):
    """``[(part, x slice of its gimbal angles)]`` for parts with a ``delta`` state block and a
    ``delta_dot`` input block (CMG arrays)."""
    out = []
    for p in plant.parts:
        if [b.name for b in p.states] == ["delta"] and [b.name for b in p.inputs] == ["delta_dot"]:
            out.append(p)
    return out


def _cmg_measure(plant, part, x):
    """``det(B^ B^T)``, ``B^ = (d h_B / d delta) / h_ref`` with ``h_ref`` the mean rotor momentum
    (the column norms of ``d h_B / d delta``), from the part's own ``h_B`` output."""
    sl = plant.x_layout["delta"] if len(cmg_parts(plant)) == 1 else None
    if sl is None:
        raise SpecError("more than one CMG set; give the singularity bound in the plant instead",
                        field="cmg_min_singularity")
    n = sl.stop - sl.start
    d = ca.SX.sym("d", n)
    hB = part.dynamics(ca.DM([0, 0, 0, 1]), ca.DM.zeros(3), d, ca.DM.zeros(n), 0)[1]
    Bj = ca.Function("B", [d], [ca.jacobian(hB, d)])
    B0 = np.asarray(Bj(np.zeros(n)))
    h_ref = float(np.mean(np.linalg.norm(B0, axis=0)))
    Bh = Bj(x[sl]) / h_ref
    return ca.det(Bh @ Bh.T)


def build_formulation(plant, spec) -> Formulation:
    """Build the :class:`Formulation` of ``spec`` (:class:`~attopt.mpc.nmpc.spec.NMPCSpec`) on
    ``plant``. Raises :class:`~attopt.errors.SpecError` naming the field when the spec asks for
    something the plant does not have (a weighted state block, a CMG bound without CMGs)."""
    nx, nu = plant.n_x, plant.n_u
    xl = plant.x_layout
    N, dt, M = spec.horizon_intervals, spec.dt_s, spec.rk4_substeps
    n_p = 1 + nx + nu
    x, u, p, xn = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", n_p), ca.SX.sym("x_next", nx)
    t, xr, ur = p[0], p[1:1 + nx], p[1 + nx:]
    q, w = x[xl["q_BN"]], x[xl["omega_B"]]
    W = spec.weights

    # --- dynamics -----------------------------------------------------------------------------
    xf = rk4_states(plant.ode, x, u, t, dt, M)[-1]
    F = ca.Function("F", [x, u, p], [xf], ["x", "u", "p"], ["x_next"])

    # --- residuals ----------------------------------------------------------------------------
    qe = quat_error_expr(xr[xl["q_BN"]], q)
    e = [qe[0:3], w - xr[xl["omega_B"]]]
    ws = [np.full(3, W.attitude), np.full(3, W.rate)]
    we = [np.full(3, W.terminal_attitude), np.full(3, W.terminal_rate)]
    stage_blk, term_blk = dict(W.states), dict(W.terminal_states)
    for name in dict.fromkeys(list(stage_blk) + list(term_blk)):
        if name not in xl:
            raise SpecError(f"no state block '{name}' in the plant ({', '.join(xl.names)})",
                            field=f"weights.states.{name}")
        sl = xl[name]
        n = sl.stop - sl.start
        for src, dst in ((stage_blk, ws), (term_blk, we)):
            v = np.asarray(src.get(name, (0.0,)), float)
            if v.size not in (1, n):
                raise SpecError(f"block '{name}' has {n} components, got {v.size} weights",
                                field=f"weights.states.{name}")
            dst.append(np.broadcast_to(v, (n,)).copy())
        e.append(x[sl] - xr[sl])
    e = ca.vertcat(*e)
    ws, we = np.concatenate(ws), np.concatenate(we)
    r_s = ca.DM(np.sqrt(ws)) * e
    r_e = ca.DM(np.sqrt(we)) * e
    r_u = np.sqrt(W.input) * (u - ur)
    residual = ca.Function("residual", [x, u, p], [r_s, r_e, r_u], ["x", "u", "p"],
                           ["r_s", "r_e", "r_u"])

    # --- constraints --------------------------------------------------------------------------
    h, h_lo, h_up = [], [], []
    c, c_lo, c_up, c_names = [], [], [], []
    for pc in plant.constraints:
        g = ca.vec(pc.fn(x, u, t))
        lo, up = np.broadcast_to(pc.lower, (g.numel(),)), np.broadcast_to(pc.upper, (g.numel(),))
        if pc.needs_inputs:
            h.append(g), h_lo.append(lo), h_up.append(up)
        else:
            c.append(pc.fn(x, ca.DM.zeros(nu), t)), c_lo.append(lo), c_up.append(up)
            c_names += [pc.name] * g.numel()
    lo_x, up_x = xl.lower, xl.upper
    for b in xl.blocks[2:]:
        sl = xl[b.name]
        for i in range(sl.start, sl.stop):
            if np.isfinite(lo_x[i]) or np.isfinite(up_x[i]):
                c.append(x[i]), c_lo.append([lo_x[i]]), c_up.append([up_x[i]])
                c_names.append(f"{b.name}[{i - sl.start}]")
    if spec.max_rate_rad_s is not None:
        c.append(w), c_lo.append(-np.array(spec.max_rate_rad_s)), c_up.append(spec.max_rate_rad_s)
        c_names += [f"omega_B[{i}]" for i in range(3)]
    if spec.cmg_min_singularity is not None:
        parts = cmg_parts(plant)
        if not parts:
            raise SpecError("the plant has no CMG set", field="cmg_min_singularity")
        c.append(_cmg_measure(plant, parts[0], x))
        c_lo.append([spec.cmg_min_singularity]), c_up.append([np.inf])
        c_names.append("cmg_singularity")
    cs, cs_up, s_names = [], [], []
    for i, cone in enumerate(spec.keep_out):
        b_N = quat_to_dcm_expr(q).T @ ca.DM(cone.boresight_B)
        cs.append(ca.dot(b_N, ca.DM(cone.direction_N)))
        cs_up.append(np.cos(cone.half_angle_rad + cone.margin_rad))
        s_names.append(cone.name if cone.name != "keep_out" else f"keep_out[{i}]")

    def cat(parts, n=None):
        return ca.vertcat(*parts) if parts else ca.SX(0, 1)

    def cnum(parts):
        return np.concatenate([np.ravel(a) for a in parts]).astype(float) if parts else np.zeros(0)

    h_e, c_e, cs_e = cat(h), cat(c), cat(cs)
    hF = ca.Function("stage_constraints", [x, u, p], [h_e], ["x", "u", "p"], ["h"])
    cF = ca.Function("node_constraints", [x, p], [c_e], ["x", "p"], ["c"])
    csF = ca.Function("soft_constraints", [x, p], [cs_e], ["x", "p"], ["cs"])

    # --- linearisations -----------------------------------------------------------------------
    stage = ca.Function(
        "stage", [x, u, p, xn],
        [ca.jacobian(xf, x), ca.jacobian(xf, u), xf - xn, r_s, ca.jacobian(r_s, x),
         r_u, ca.jacobian(r_u, u), h_e, ca.jacobian(h_e, x), ca.jacobian(h_e, u)],
        ["x", "u", "p", "x_next"], ["A", "B", "d", "r", "Rx", "ru", "Ru", "h", "Hx", "Hu"])
    node = ca.Function(
        "node", [x, p],
        [r_e, ca.jacobian(r_e, x), c_e, ca.jacobian(c_e, x), cs_e, ca.jacobian(cs_e, x)],
        ["x", "p"], ["re", "Rex", "c", "Cx", "cs", "CSx"])
    return Formulation(
        N=N, dt=dt, n_x=nx, n_u=nu, n_p=n_p, n_r=int(e.numel()), n_h=int(h_e.numel()),
        n_c=int(c_e.numel()), n_s=int(cs_e.numel()), F=F, residual=residual,
        stage_constraints=hF, node_constraints=cF, soft_constraints=csF, stage=stage, node=node,
        h_lo=cnum(h_lo), h_up=cnum(h_up), c_lo=cnum(c_lo), c_up=cnum(c_up),
        cs_up=np.asarray(cs_up, float), u_lo=plant.u_layout.lower.astype(float),
        u_up=plant.u_layout.upper.astype(float),
        names={"node": tuple(c_names), "soft": tuple(s_names)},
        rho=spec.soft_penalty, eps=spec.soft_quadratic)

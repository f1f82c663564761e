"""Fast path of :class:`~attopt.simulation.loop.ClosedLoop`: the periods whose whole loop body
has a closed form, compiled and folded over a chunk of periods (one CasADi call per chunk).

Eligible loops (checked by :func:`fast_path_for`; any other loop runs period by period in
Python, unchanged): perfect navigation, one :class:`~attopt.simulation.controllers.MRPFeedback`
at the loop rate holding an inertial target (:class:`HoldGuidance`) without integral term, a
plant whose only input block is ``tau_w`` (wheels), the wheels' hardware without delay,
quantisation or modulation, and ``"wheels"`` (QP) or ``"pinv"`` allocation. One period is then
(the same maths as the Python loop body, term by term)::

    sigma   = MRP of q_RN^-1 (x) q_BN (short way)          attitude_error
    T_B     = -(K sigma + P omega + L_known)                 mrpFeedback with omega_RN = 0, Ki = 0
    tau_cmd = -A^+ T_B                                       allocation (see below)
    tau_w   = hardware(tau_cmd)                              box, torque-speed line, momentum limit
    x_next  = RK4 fold of the plant over the period, q_BN renormalised

**The QP allocator is speculated, never approximated.** For ``"wheels"`` allocation the QP
allocator (:class:`~attopt.mpc.allocation.WheelAllocator`: minimum ``sum tau^2`` with ``-A tau =
T_B`` inside the speed-dependent and momentum-over-the-step limits) returns exactly the
pseudo-inverse ``-A^+ T_B`` whenever that lies inside its limits -- its first closed form. The
compiled period computes those limits too and flags the period *accepted* only when the
pseudo-inverse is inside them with a margin (``1e-9`` of the torque limit, so rounding cannot
decide). A chunk is accepted up to its first rejected period; that period (a saturated command,
where the QP's answer is not the pseudo-inverse) and its followers run through the Python
loop and the real allocator, and the fast path is tried again later (after 1, 2, 4, ... 64
rejected periods, a short probe chunk first). So a run is the Python loop's run to rounding
(``tests/test_simulation.py::test_fast_path_equals_python_loop``).

**Failures and reconfigurations** split a run into segments of one configuration: a segment is
compiled for the wheels failed by its start (their hardware output is zero) and the allocator's
current wheel set (:attr:`TorqueAllocation.active`; the pseudo-inverse of the remaining axes,
zero on the others), and ends before the next failure or reconfiguration; the periods where one
takes effect run in Python, then the next segment is compiled (``counters['fast_path']
['segments']``).

Per-period bookkeeping is kept: hardware saturation counts, the quaternion norm defect, the
controller's state (time of its last call), records at the record rate; the controller's
per-call wall time of a compiled period is the chunk's wall time divided by its periods (the
whole loop period, an upper bound of the controller's share), counted in
``counters['fast_path']``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from attopt.dynamics.integrators import rk4_states
from attopt.dynamics.symbolic import mrp_error_expr as _mrp_error_expr

__all__ = ["FastPDPath", "fast_path_for", "mrp_error_expr", "wheel_torque_bounds_expr"]

#: periods per compiled call after an accepted chunk, and of the probe after a rejection
CHUNK, PROBE = 256, 8


def mrp_error_expr(q_ref_BN, q):
    """Symbolic MRP ``sigma_BR`` of ``q_ref^-1 (x) q`` the short way (|sigma| <= 1) for a
    numeric reference (normalised here): :func:`attopt.dynamics.symbolic.mrp_error_expr`."""
    qr = np.asarray(q_ref_BN, dtype=float)
    return _mrp_error_expr(ca.DM(qr / np.linalg.norm(qr)), q)


def wheel_torque_bounds_expr(spec, h, w):
    """Symbolic twin of :meth:`WheelArraySpec.torque_bounds` at momenta ``h`` (N m s) and
    body rate ``w`` (rad/s): ``(lo, hi)`` motor torques (N m)."""
    tmax = ca.DM(spec.max_torque_Nm)
    lo, hi = -tmax, tmax
    if spec.saturation_speed_rad_s is not None:
        Om = h / ca.DM(spec.spin_inertia_kg_m2) - ca.DM(np.asarray(spec.axes_B)).T @ w
        k = ca.DM(spec.max_torque_Nm / (spec.saturation_speed_rad_s - spec.knee_speed_rad_s))
        sat = ca.DM(spec.saturation_speed_rad_s)
        hi = ca.fmin(hi, ca.fmax(k * (sat - Om), 0))
        lo = ca.fmax(lo, ca.fmin(-k * (sat + Om), 0))
    return lo, hi


def fast_path_for(loop, t_s: float = 0.0):
    """The :class:`FastPDPath` of ``loop`` (a :class:`~attopt.simulation.loop.ClosedLoop`) in
    its configuration at ``t_s`` (s): the wheels failed by then and the allocator's current
    wheel set; or ``(None, reason)`` when the loop is not eligible (module docstring). Returns
    ``(path, "")`` when it is."""
    from attopt.simulation.controllers import HoldGuidance, MRPFeedback
    pl = loop.plant
    if getattr(loop.navigation, "kind", "") != "truth":
        return None, "navigation is not perfect"
    if len(loop.controllers) != 1 or type(loop.controllers[0]) is not MRPFeedback:
        return None, "not a single mrpFeedback controller"
    c = loop.controllers[0]
    if loop.every[0] != 1:
        return None, "controller slower than the loop"
    if c.Ki > 0 or not isinstance(c.guidance, HoldGuidance):
        return None, "integral term or moving reference"
    if pl.u_layout.names != ("tau_w",):
        return None, "inputs other than wheel torques"
    al = loop.allocation
    if al is None or al.kind not in ("wheels", "pinv"):
        return None, "no wheel allocation"
    items = loop.hardware.items
    if len(items) != 1:
        return None, "more than one actuator set"
    hw = items[0][2]
    if hw.delay_samples or np.any(np.asarray(hw.lsb, dtype=float) > 0) or hw.modulation != "none":
        return None, "hardware delay, quantisation or modulation"
    if hw.spec is None:
        return None, "no wheel spec"
    try:
        return FastPDPath(loop, c, al, hw, t_s), ""
    except (RuntimeError, NotImplementedError, TypeError) as err:   # e.g. a non-symbolic model
        return None, f"not compilable: {err}"


class FastPDPath:
    """The compiled period and its chunked folds (module docstring)."""

    def __init__(self, loop, ctrl, allocation, hw, t_s: float = 0.0):
        pl = loop.plant
        xl = pl.x_layout
        spec = hw.spec
        x, t0 = ca.SX.sym("x", pl.n_x), ca.SX.sym("t0")
        q, w, h = x[xl["q_BN"]], x[xl["omega_B"]], x[xl["h_w"]]
        sigma = mrp_error_expr(ctrl.guidance.q_RN, q)
        T = -(ctrl.K * sigma + ctrl.P * w + ca.DM(ctrl.L))
        # the allocator's model of the wheels it still uses (TorqueAllocation.active, its
        # axes and limits) and the hardware's (truth), with the wheels failed by t_s
        aspec = allocation.current
        active = [int(i) for i in allocation.active]
        A = np.asarray(aspec.axes_B, dtype=float)
        ua = -ca.DM(np.linalg.pinv(A)) @ T
        S = np.zeros((spec.n, len(active)))
        S[active, np.arange(len(active))] = 1.0
        u = ca.DM(S) @ ua                       # zero on the wheels taken out of the set
        ha = h[active]
        lo, hi = wheel_torque_bounds_expr(spec, h, w)
        hmax = ca.DM(spec.max_momentum_Nms)
        if allocation.kind == "wheels":
            # the QP allocator's limits (WheelAllocator.limits): torque-speed line and the
            # momentum limit over its step; accepted when the pseudo-inverse is inside them
            alo, ahi = wheel_torque_bounds_expr(aspec, ha, w)
            if allocation.alloc.dt_s is not None:
                dta = allocation.alloc.dt_s
                ahm = ca.DM(aspec.max_momentum_Nms)
                ahi = ca.fmin(ahi, ca.fmax((ahm - ha) / dta, 0))
                alo = ca.fmax(alo, ca.fmin((-ahm - ha) / dta, 0))
            m = 1e-9 * ca.DM(aspec.max_torque_Nm)
            ok = ca.mmin(ca.vertcat(ua - alo - m, ahi - m - ua)) > 0
            ok = ca.logic_or(ok, ca.norm_inf(T) == 0)
        else:
            ok = ca.DM(1)
        # the hardware (ActuatorHardware.apply): failed wheels give nothing, then the input
        # box, torque-speed line, momentum limit
        u = ca.DM(1.0 - hw.failed_mask(t_s).astype(float)) * u
        raw = u
        u = ca.fmin(ca.fmax(u, ca.DM(hw.lower)), ca.DM(hw.upper))
        u = ca.fmin(ca.fmax(u, lo), hi)
        u = ca.if_else((h >= hmax) * (u > 0) + (h <= -hmax) * (u < 0), 0, u)
        satd = ca.mmax(ca.fabs(u - raw) - 1e-12 * (1 + ca.fabs(raw))) > 0
        xn = rk4_states(pl.ode, x, u, t0, loop.dt_s, loop.truth.substeps)[-1]
        qn = xn[xl["q_BN"]]
        nq = ca.norm_2(qn)
        xn = ca.vertcat(qn / nq, xn[xl["q_BN"].stop:])
        F = ca.Function("loop_period", [x, t0], [xn, u, T, ok, satd, ca.fabs(nq - 1)],
                        ["x", "t0"], ["x_next", "tau_w", "torque_B", "accepted", "saturated",
                                      "norm_defect"])
        self.period = F
        self._folds = {n: F.mapaccum(f"loop_fold_{n}", n) for n in (PROBE, CHUNK)}
        self.dt_s = loop.dt_s
        self.hw = hw
        self.ctrl = ctrl

    def run(self, x, k0: int, n: int, probe: bool):
        """Fly at most ``n`` periods from state ``x`` at period ``k0``: ``(m, n_tried, X, U, T,
        saturated, norm_defect)`` with ``m`` the accepted periods and their rows (``X`` the
        states after each period, ``U`` the wheel torques, ``T`` the commanded body torque)."""
        size = PROBE if probe or n <= PROBE else CHUNK
        n = min(n, size)
        ts = (k0 + np.arange(size)) * self.dt_s
        X, U, T, ok, sat, dfc = (np.asarray(a).T for a in self._folds[size](x, ts[None, :]))
        bad = np.flatnonzero(~(ok.ravel()[:n] > 0.5))
        m = n if len(bad) == 0 else int(bad[0])
        return m, n, X[:m], U[:m], T[:m], sat.ravel()[:m] > 0.5, dfc.ravel()[:m]

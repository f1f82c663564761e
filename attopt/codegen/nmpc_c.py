"""The NMPC's real-time iteration as C: CasADi-generated linearisations + ``csrc/nmpc.c``.

:func:`nmpc_sources` turns a :class:`~attopt.mpc.nmpc.formulation.Formulation` (and, for the
full controller step, the NMPC's spec, safe law and constant reference) into

* ``nmpc_model.c`` -- CasADi C of the NMPC's own symbolic pieces, each output made dense
  (``stage``: ``A, B, d, r, Rx, ru, Ru, h, Hx, Hu`` of one interval; ``node``: ``re, Rex, c, Cx,
  cs, CSx`` of one node; ``safe_law_model``: ``f0, B_w``; optionally the plant's RK4 step for
  the test driver), wrapped in ``nmpc_eval_*`` functions with static work arrays;
* ``nmpc_problem.h`` -- sizes as macros (``NMPC_N``, ``NMPC_NX`` ...), the constants (bounds,
  kept-row map, weights, fallback gains) and the prototypes.

The condensing, QP, shift, fallback and validation are the hand-written ``csrc/nmpc.c``
(the maths of :mod:`attopt.mpc.nmpc.rti`). :func:`nmpc_component` packages it for
:func:`attopt.codegen.emit.emit`.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from attopt.errors import SpecError

__all__ = ["nmpc_sources", "nmpc_component", "dense_function"]

BIG = 1e30


def dense_function(fn: ca.Function, name: str) -> ca.Function:
    """``fn`` with every output densified (CasADi writes all entries, column-major)."""
    ins = fn.sx_in() if fn.is_a("SXFunction") else [ca.SX.sym(fn.name_in(i), fn.sparsity_in(i))
                                                      for i in range(fn.n_in())]
    outs = fn.call(ins)
    return ca.Function(name, ins, [ca.densify(o) for o in outs], fn.name_in(), fn.name_out())


def _codegen(functions) -> str:
    """C source (text) of the CasADi functions, in double/float through ``at_real``."""
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("nmpc_model.c", {"with_header": False, "with_mem": False,
                                                "verbose": False, "mex": False})
        for f in functions:
            gen.add(f)
        gen.generate(tmp + os.sep)
        text = (Path(tmp) / "nmpc_model.c").read_text()
    return ('/* nmpc_model.c -- CasADi-generated model functions of the NMPC; do not edit. */\n'
            '#include "at_real.h"\n#define casadi_real at_real\n'
            '/* CasADi\'s generated signatures carry parameters some functions do not use */\n'
            '#if defined(__GNUC__)\n#pragma GCC diagnostic ignored "-Wunused-parameter"\n'
            '#endif\n' + text)


def _arr(values, ctype="at_real") -> str:
    vals = np.ravel(np.asarray(values, dtype=float))
    if vals.size == 0:
        return "{0}"
    if ctype == "int":
        return "{" + ", ".join(str(int(v)) for v in vals) + "}"
    return "{" + ", ".join(repr(float(np.clip(v, -BIG, BIG))) for v in vals) + "}"


def _wrapper(fn: ca.Function, cname: str, args: list, ret_names: list) -> str:
    """C wrapper calling a generated function with static work arrays."""
    na, nr, niw, nw = fn.sz_arg(), fn.sz_res(), fn.sz_iw(), fn.sz_w()
    pre = cname
    lines = [f"static const casadi_real *{pre}_arg[{max(na, 1)}];",
             f"static casadi_real *{pre}_res[{max(nr, 1)}];",
             f"static casadi_int {pre}_iw[{max(niw, 1)}];",
             f"static casadi_real {pre}_w[{max(nw, 1)}];"]
    scalars = ("t", "dt")
    sig = ", ".join([f"at_real {a}" if a in scalars else f"const at_real *{a}" for a in args] +
                    [f"at_real *{r}" for r in ret_names])
    body = []
    for a in args:
        if a in scalars:
            body.append(f"    static casadi_real {pre}_{a};")
            body.append(f"    {pre}_{a} = {a};")
    for i, a in enumerate(args):
        body.append(f"    {pre}_arg[{i}] = {'&' + pre + '_' + a if a in scalars else a};")
    for i in range(len(args), na):
        body.append(f"    {pre}_arg[{i}] = 0;")
    for i, r in enumerate(ret_names):
        body.append(f"    {pre}_res[{i}] = {r};")
    for i in range(len(ret_names), nr):
        body.append(f"    {pre}_res[{i}] = 0;")
    body.append(f"    return {fn.name()}({pre}_arg, {pre}_res, {pre}_iw, {pre}_w, 0);")
    return "\n".join(lines) + f"\nint {cname}({sig})\n{{\n" + "\n".join(body) + "\n}\n"


def _structure(form) -> dict:
    """Structural sparsity of the stage Jacobians A, B (CSC and CSR index arrays) and the rows
    of G_k the constraint rows need: the columns of Hx, Cx, CSx, closed under A's rows."""
    sa = form.stage.sparsity_out(form.stage.index_out("A"))
    sb = form.stage.sparsity_out(form.stage.index_out("B"))
    nx = form.n_x
    if sa.nnz() == 0:        # C arrays may not be empty: one explicit zero entry of A
        sa = ca.Sparsity.triplet(nx, nx, [0], [0])
    if sb.nnz() == 0:
        sb = ca.Sparsity.triplet(nx, form.n_u, [0], [0])
    sat = sa.T
    need = set()
    for fn, name in ((form.stage, "Hx"), (form.node, "Cx"), (form.node, "CSx")):
        need.update(int(c) for c in fn.sparsity_out(fn.index_out(name)).get_col())
    rows_of = {i: [int(c) for c in sat.row()[sat.colind()[i]:sat.colind()[i + 1]]]
               for i in range(nx)}
    grow = True
    while grow:
        extra = {c for i in need for c in rows_of[i]} - need
        need |= extra
        grow = bool(extra)
    gs = sorted(need)
    pos = np.full(nx, -1)
    pos[gs] = np.arange(len(gs))
    return {"nnz_a": sa.nnz(), "nnz_b": sb.nnz(), "ngs": len(gs),
            "a_colptr": sa.colind(), "a_row": sa.row(),
            "a_rowptr": sat.colind(), "a_col": sat.row(),
            "b_colptr": sb.colind(), "b_row": sb.row(),
            "gs_row": gs if gs else [0], "gs_pos": pos}


def nmpc_sources(form, *, spec=None, safe_law=None, x_ref=None, u_ref=None, plant_step=None,
                 driver_steps: int = 120, x0=None) -> dict:
    """``{file name: text}`` of the generated NMPC files (module docstring).

    Parameters
    ----------
    form : the NMPC :class:`~attopt.mpc.nmpc.formulation.Formulation`
    spec : its :class:`~attopt.mpc.nmpc.spec.NMPCSpec` (QP cap, quaternion tolerance, fallback)
    safe_law : ``casadi.Function`` ``safe_law_model(x, t) -> (f0, B_w)`` of the fallback
    x_ref, u_ref : the constant reference of the full C step (plant layouts, SI)
    plant_step : optional ``Function(x, u, t, dt) -> x_next`` (the truth plant of the driver)
    driver_steps, x0 : closed-loop steps and initial state of the test driver
    """
    if spec is None:
        raise SpecError("the NMPC spec is needed for the C step", field="spec")
    N, nx, nu, npar = form.N, form.n_x, form.n_u, form.n_p
    nr, nh, nc, ns = form.n_r, form.n_h, form.n_c, form.n_s
    stage = dense_function(form.stage, "attopt_nmpc_stage")
    node = dense_function(form.node, "attopt_nmpc_node")
    fns = [stage, node]
    if safe_law is not None:
        safe = dense_function(safe_law, "attopt_nmpc_safe")
        fns.append(safe)
    if plant_step is not None:
        pstep = dense_function(plant_step, "attopt_plant_step")
        fns.append(pstep)
    from attopt.mpc.nmpc.rti import Condenser
    lo, up = Condenser.row_bounds(form)   # the Python QP's rows, in its order
    keep = Condenser.keep_mask(form)
    index = np.where(keep, np.cumsum(keep) - 1, -1)
    nrow = int(keep.sum())
    iq, iw = 0, 4   # q_BN and omega_B blocks lead every plant layout (attopt.dynamics.plant)
    sp = _structure(form)
    model = _codegen(fns)
    model += "\n/* ---- wrappers with static work arrays (one call at a time) ---- */\n"
    model += _wrapper(stage, "nmpc_eval_stage", ["x", "u", "p", "xn"],
                      ["A", "B", "d", "r", "Rx", "ru", "Ru", "h", "Hx", "Hu"])
    model += _wrapper(node, "nmpc_eval_node", ["x", "p"], ["re", "Rex", "c", "Cx", "cs", "CSx"])
    if safe_law is not None:
        model += _wrapper(safe, "nmpc_eval_safe", ["x", "t"], ["f0", "Bw"])
    if plant_step is not None:
        model += _wrapper(pstep, "nmpc_eval_plant", ["x", "u", "t", "dt"], ["xn"])
    xr = np.zeros(nx) if x_ref is None else np.asarray(x_ref, float)
    ur = np.zeros(nu) if u_ref is None else np.asarray(u_ref, float)
    one = lambda n: max(int(n), 1)  # noqa: E731  (C arrays may not be empty)
    hdr = f"""/* nmpc_problem.h -- sizes and constants of the generated NMPC; do not edit.
 * Horizon N = {N} intervals of dt = {form.dt!r} s; state {nx}, input {nu}, node parameter {npar}
 * = [t, x_ref ({nx}), u_ref ({nu})]; residuals {nr}; stage rows {nh}, node rows {nc}, soft rows
 * {ns} per node; QP variables v = [dU ({N * nu}); s ({N * ns})], {nrow} general rows kept. */
#ifndef NMPC_PROBLEM_H
#define NMPC_PROBLEM_H

#include "at_real.h"

#define NMPC_N {N}
#define NMPC_NX {nx}
#define NMPC_NU {nu}
#define NMPC_NP {npar}
#define NMPC_NR {nr}
#define NMPC_NH {nh}
#define NMPC_NC {nc}
#define NMPC_NS {ns}
#define NMPC_NR1 {one(nr)}
#define NMPC_NH1 {one(nh)}
#define NMPC_NC1 {one(nc)}
#define NMPC_NS1 {one(ns)}
#define NMPC_NV {N * nu + N * ns}
#define NMPC_NROW {nrow}
#define NMPC_NROW1 {one(nrow)}
#define NMPC_IQ {iq}
#define NMPC_IW {iw}
#define NMPC_DT AT_LIT({float(form.dt)!r})
#define NMPC_RHO AT_LIT({float(form.rho)!r})
#define NMPC_EPS AT_LIT({float(form.eps)!r})
#define NMPC_QP_MAX_ITER {int(spec.qp_max_iterations)}
#define NMPC_QUAT_TOL AT_LIT({float(spec.quaternion_tolerance)!r})
#define NMPC_FB_GAIN AT_LIT({float(spec.fallback.rate_gain_1_s)!r})
#define NMPC_FB_MAX_SHIFTED {int(spec.fallback.max_shifted_steps)}
/* structural sparsity of the stage Jacobians (CasADi's, before densifying), used by the
 * condensing: A (NX x NX) and B (NX x NU) by columns (CSC) and A by rows (CSR); the state rows
 * NMPC_NGS of the prediction matrix G_k that the constraint rows (Hx, Cx, CSx) read, closed
 * under A (their next values depend only on themselves), with their positions */
#define NMPC_NNZ_A {sp['nnz_a']}
#define NMPC_NNZ_B {sp['nnz_b']}
#define NMPC_NGS {sp['ngs']}
#define NMPC_NGS1 {one(sp['ngs'])}

extern const int nmpc_a_colptr[NMPC_NX + 1], nmpc_a_row[NMPC_NNZ_A];
extern const int nmpc_a_rowptr[NMPC_NX + 1], nmpc_a_col[NMPC_NNZ_A];
extern const int nmpc_b_colptr[NMPC_NU + 1], nmpc_b_row[NMPC_NNZ_B];
extern const int nmpc_gs_row[NMPC_NGS1], nmpc_gs_pos[NMPC_NX];

extern const at_real nmpc_u_lo[NMPC_NU], nmpc_u_up[NMPC_NU];
extern const at_real nmpc_row_lo[{one(lo.size)}], nmpc_row_up[{one(lo.size)}];
extern const int nmpc_row_index[{one(lo.size)}];
extern const at_real nmpc_x_ref[NMPC_NX], nmpc_u_ref[NMPC_NU];

/* CasADi-generated pieces (matrices column-major) */
int nmpc_eval_stage(const at_real *x, const at_real *u, const at_real *p, const at_real *xn,
                    at_real *A, at_real *B, at_real *d, at_real *r, at_real *Rx, at_real *ru,
                    at_real *Ru, at_real *h, at_real *Hx, at_real *Hu);
int nmpc_eval_node(const at_real *x, const at_real *p, at_real *re, at_real *Rex, at_real *c,
                   at_real *Cx, at_real *cs, at_real *CSx);
int nmpc_eval_safe(const at_real *x, at_real t, at_real *f0, at_real *Bw);
int nmpc_eval_plant(const at_real *x, const at_real *u, at_real t, at_real dt, at_real *xn);

#endif
"""
    data = f"""
const at_real nmpc_u_lo[NMPC_NU] = {_arr(form.u_lo)};
const at_real nmpc_u_up[NMPC_NU] = {_arr(form.u_up)};
const at_real nmpc_row_lo[{one(lo.size)}] = {_arr(lo)};
const at_real nmpc_row_up[{one(lo.size)}] = {_arr(up)};
const int nmpc_row_index[{one(lo.size)}] = {_arr(index, "int")};
const at_real nmpc_x_ref[NMPC_NX] = {_arr(xr)};
const int nmpc_a_colptr[NMPC_NX + 1] = {_arr(sp['a_colptr'], "int")};
const int nmpc_a_row[NMPC_NNZ_A] = {_arr(sp['a_row'], "int")};
const int nmpc_a_rowptr[NMPC_NX + 1] = {_arr(sp['a_rowptr'], "int")};
const int nmpc_a_col[NMPC_NNZ_A] = {_arr(sp['a_col'], "int")};
const int nmpc_b_colptr[NMPC_NU + 1] = {_arr(sp['b_colptr'], "int")};
const int nmpc_b_row[NMPC_NNZ_B] = {_arr(sp['b_row'], "int")};
const int nmpc_gs_row[NMPC_NGS1] = {_arr(sp['gs_row'], "int")};
const int nmpc_gs_pos[NMPC_NX] = {_arr(sp['gs_pos'], "int")};
const at_real nmpc_u_ref[NMPC_NU] = {_arr(ur)};
"""
    if safe_law is None:
        data += """
int nmpc_eval_safe(const at_real *x, at_real t, at_real *f0, at_real *Bw)
{
    (void)x; (void)t; (void)f0; (void)Bw;
    return 1;   /* no safe law generated: the C fallback applies the zero command */
}
"""
    if plant_step is None:
        data += """
int nmpc_eval_plant(const at_real *x, const at_real *u, at_real t, at_real dt, at_real *xn)
{
    (void)x; (void)u; (void)t; (void)dt; (void)xn;
    return 1;
}
"""
    x0v = np.zeros(nx) if x0 is None else np.asarray(x0, float)
    if x0 is None:
        x0v[3] = 1.0
    driver = f"""
/* test driver: initial state and truth plant of the closed loop */
void attopt_nmpc_initial_state(at_real *x)
{{
    static const at_real x0[NMPC_NX] = {_arr(x0v)};
    int i;
    for (i = 0; i < NMPC_NX; ++i) x[i] = x0[i];
}}

void attopt_nmpc_plant(const at_real *x, const at_real *u, at_real *xn)
{{
    (void)nmpc_eval_plant(x, u, AT_LIT(0.0), NMPC_DT, xn);
}}
"""
    return {"nmpc_model.c": model, "nmpc_problem.h": hdr, "data": data + driver,
            "driver_steps": int(driver_steps)}


def nmpc_component(nmpc, *, plant_substeps: int = 10, driver_steps: int = 120, x0=None):
    """The NMPC component of :func:`attopt.codegen.emit.emit` for an :class:`NMPC` (RTI)."""
    from attopt.codegen.emit import Component
    from attopt.dynamics.integrators import rk4_step_function
    from attopt.mpc.nmpc import AttitudeReference, NMPCSolver
    if nmpc.spec.solver is not NMPCSolver.RTI:
        raise SpecError("the C step implements the real-time iteration (solver: rti)",
                        field="solver")
    if not isinstance(nmpc.reference, AttitudeReference):
        raise SpecError("the full C step regulates to a constant AttitudeReference; for other "
                        "references call nmpc_prepare/nmpc_feedback with your own parameters",
                        field="reference")
    plant = nmpc.plant
    Xr, Ur = nmpc.reference.sample(np.zeros(1), plant)
    step = rk4_step_function(plant.ode, substeps=int(plant_substeps), name="plant_rk4")
    src = nmpc_sources(nmpc.formulation, spec=nmpc.spec,
                       safe_law=nmpc.functions["safe_law_model"], x_ref=Xr[0], u_ref=Ur[0],
                       plant_step=step, driver_steps=driver_steps, x0=x0)
    f = nmpc.formulation
    header = f"""
/* ---- NMPC real-time iteration step, see nmpc.h ------------------------------------------
 * state x ({f.n_x}) in plant.x_layout order {tuple(plant.x_layout.names)} (q_BN scalar last,
 * omega_B rad/s body, SI); input u ({f.n_u}) in plant.u_layout order
 * {tuple(plant.u_layout.names)} (SI), clipped to [{f.u_lo.tolist()}, {f.u_up.tolist()}];
 * horizon {f.N} x {f.dt} s.  nmpc_step(t, x, u, &out) once per control period.
 */
#define ATTOPT_HAS_NMPC 1
#include "nmpc.h"
#ifndef ATTOPT_NMPC_DRIVER_STEPS
#define ATTOPT_NMPC_DRIVER_STEPS {src['driver_steps']}
#endif
void attopt_nmpc_initial_state(at_real *x);
void attopt_nmpc_plant(const at_real *x, const at_real *u, at_real *xn);
"""
    return Component("nmpc", "ATTOPT_HAS_NMPC", ("nmpc.h", "nmpc.c"), header, src["data"],
                     {"nmpc_model.c": src["nmpc_model.c"], "nmpc_problem.h": src["nmpc_problem.h"]})

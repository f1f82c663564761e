"""``backend="c"`` of the Python NMPC: the generated C preparation (CasADi linearisation +
condensing) and feedback (dense QP) of :mod:`attopt.codegen.nmpc_c`, through :mod:`ctypes`.

Importing this module registers the engine with
:func:`attopt.mpc.nmpc.register_backend` under the name ``"c"``::

    import attopt.codegen.nmpc_backend  # noqa: F401  (registers "c")
    ctrl = NMPC(plant, spec, reference, backend="c")

:class:`CEngine` has the engine interface of :mod:`attopt.mpc.nmpc.qp`
(``prepare(Xbar, Ubar, P) -> data``, ``feedback(data, dx0) -> QPStep``); the controller logic
(shift, fallback, validation) stays the Python controller's. :class:`CController` drives the
full C step (``nmpc_step``: the controller logic in C too) for tests and benchmarks.
"""
from __future__ import annotations

import ctypes
import shutil
import tempfile
import uuid
from pathlib import Path

import numpy as np

from attopt.codegen.build import CSRC, compile_library
from attopt.codegen.nmpc_c import nmpc_sources
from attopt.errors import NonFiniteError

__all__ = ["CEngine", "CController", "build_nmpc_library", "load_nmpc_library", "StepStatusC"]

_STATUS = {0: "solved", 1: "qp_failed", 2: "nonfinite", 3: "bad_state"}
_FALLBACK = {0: "none", 1: "shifted_plan", 2: "safe_law"}
StepStatusC = _STATUS


def _write_sources(src: dict, out: Path) -> list:
    out.mkdir(parents=True, exist_ok=True)
    (out / "nmpc_model.c").write_text(src["nmpc_model.c"])
    (out / "nmpc_problem.h").write_text(src["nmpc_problem.h"])
    (out / "nmpc_data.c").write_text('#include "nmpc.h"\n' + src["data"])
    return [out / "nmpc_model.c", out / "nmpc_data.c", CSRC / "nmpc.c", CSRC / "aqp.c"]


def build_nmpc_library(form, spec, *, safe_law=None, x_ref=None, u_ref=None,
                       float32: bool = False, out_dir=None) -> Path:
    """Compile the generated NMPC (``nmpc_prepare``, ``nmpc_feedback``, ``nmpc_step``) into a
    shared library; returns a private copy (own static state per caller)."""
    src = nmpc_sources(form, spec=spec, safe_law=safe_law, x_ref=x_ref, u_ref=u_ref)
    tmp = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="attopt_nmpc_"))
    files = _write_sources(src, tmp / "src")
    so = compile_library(files, name="attopt_nmpc_f" if float32 else "attopt_nmpc",
                         float32=float32, include_dirs=[tmp / "src"])
    private = tmp / f"lib_nmpc_{uuid.uuid4().hex[:8]}.so"
    shutil.copyfile(so, private)
    return private


def load_nmpc_library(form, spec, **kw) -> ctypes.CDLL:
    """:func:`build_nmpc_library` in a temporary folder, loaded, the folder removed (the loaded
    copy keeps its own static state; nothing is left behind per controller)."""
    with tempfile.TemporaryDirectory(prefix="attopt_nmpc_", ignore_cleanup_errors=True) as tmp:
        return ctypes.CDLL(str(build_nmpc_library(form, spec, out_dir=tmp, **kw)))


class CEngine:
    """The C preparation + feedback as an NMPC QP engine (module docstring)."""

    def __init__(self, form, spec, *, float32: bool = False):
        from attopt.mpc.nmpc.qp import QPStep
        from attopt.mpc.nmpc.spec import QPBackend
        self.backend = QPBackend.C
        self._QPStep = QPStep
        self.form = form
        self.float32 = bool(float32)
        self._dt = np.float32 if float32 else np.float64
        self._real = ctypes.c_float if float32 else ctypes.c_double
        self._lib = load_nmpc_library(form, spec, float32=float32)
        vp = ctypes.c_void_p
        self._lib.nmpc_prepare.argtypes = [vp, vp, vp]
        self._lib.nmpc_feedback.argtypes = [vp, vp, vp, vp, vp, vp]
        self._lib.nmpc_prepare.restype = ctypes.c_int
        self._lib.nmpc_feedback.restype = ctypes.c_int
        self._prepare_c = self._lib.nmpc_prepare      # bound once: no attribute look-up per call
        self._feedback_c = self._lib.nmpc_feedback
        N, nx, nu, ns = form.N, form.n_x, form.n_u, form.n_s
        self._ns = ns
        # preallocated input and output buffers; their addresses are taken once (ctypes'
        # .ctypes.data / data_as cost about a microsecond each per call).  Inputs are copied
        # in with np.copyto, which also casts (float build) and refuses a wrong shape.
        self._X = np.zeros((N + 1, nx), self._dt)
        self._U = np.zeros((N, nu), self._dt)
        self._P = np.zeros((N + 1, form.n_p), self._dt)
        self._dx0 = np.zeros(nx, self._dt)
        self._dX = np.zeros((N + 1, nx), self._dt)
        self._dU = np.zeros((N, nu), self._dt)
        self._s = np.zeros((N, max(ns, 1)), self._dt)
        self._kkt = np.zeros(1, self._dt)
        self._it = np.zeros(1, np.intc)
        self._in = (self._X.ctypes.data, self._U.ctypes.data, self._P.ctypes.data)
        self._dx0_addr = self._dx0.ctypes.data
        self._out = (self._dX.ctypes.data, self._dU.ctypes.data, self._s.ctypes.data,
                     self._kkt.ctypes.data, self._it.ctypes.data)
        self._detail = {0: "attopt C QP status 0"}
        self._token = 0

    def prepare(self, Xbar, Ubar, P):
        """Linearise and condense in C at the iterate (arrays node-major, SI)."""
        np.copyto(self._X, Xbar, casting="same_kind")
        np.copyto(self._U, Ubar, casting="same_kind")
        np.copyto(self._P, P, casting="same_kind")
        if self._prepare_c(*self._in) != 0:
            raise NonFiniteError("the model produced non-finite values in the preparation (C)")
        self._token += 1
        return self._token

    def feedback(self, data, dx0):
        """The QP in C for ``dx0 = x0 - xbar_0`` (after :meth:`prepare`)."""
        if data != self._token:
            raise RuntimeError("feedback on a preparation that is not the last one")
        np.copyto(self._dx0, dx0, casting="same_kind")
        st = self._feedback_c(self._dx0_addr, *self._out)
        detail = self._detail.get(st)
        if detail is None:
            detail = f"attopt C QP status {st}"
        if self.float32:
            dX, dU = self._dX.astype(float), self._dU.astype(float)
            s = self._s[:, :self._ns].astype(float)
        else:
            dX, dU, s = self._dX.copy(), self._dU.copy(), self._s[:, :self._ns].copy()
        return self._QPStep(dX, dU, s, st == 0, detail, float(self._kkt[0]), int(self._it[0]))


def _factory(form, spec):
    return CEngine(form, spec)


class _Out(ctypes.Structure):
    _fields_ = [("status", ctypes.c_int), ("fallback", ctypes.c_int),
                ("qp_status", ctypes.c_int), ("qp_iterations", ctypes.c_int),
                ("kkt", ctypes.c_double), ("n_steps", ctypes.c_int),
                ("n_fallbacks", ctypes.c_int), ("n_shifted", ctypes.c_int),
                ("n_safe", ctypes.c_int), ("n_failures", ctypes.c_int)]


class CController:
    """The full C controller step (``nmpc_step``) for an :class:`~attopt.mpc.nmpc.NMPC`
    regulating to a constant :class:`~attopt.mpc.nmpc.AttitudeReference` (double build)."""

    def __init__(self, nmpc):
        from attopt.mpc.nmpc import AttitudeReference
        from attopt.errors import SpecError
        if not isinstance(nmpc.reference, AttitudeReference):
            raise SpecError("the C step regulates to a constant AttitudeReference",
                            field="reference")
        Xr, Ur = nmpc.reference.sample(np.zeros(1), nmpc.plant)
        self._lib = load_nmpc_library(nmpc.formulation, nmpc.spec,
                                      safe_law=nmpc.functions["safe_law_model"], x_ref=Xr[0],
                                      u_ref=Ur[0])
        self.n_x, self.n_u, self.N = nmpc.plant.n_x, nmpc.plant.n_u, nmpc.spec.horizon_intervals
        P = ctypes.POINTER(ctypes.c_double)
        self._lib.nmpc_step.argtypes = [ctypes.c_double, P, P, ctypes.POINTER(_Out)]
        self._lib.nmpc_x_pred.restype = P
        self._lib.nmpc_u_pred.restype = P
        self._u = np.zeros(self.n_u)
        self._lib.nmpc_reset()

    def reset(self):
        self._lib.nmpc_reset()

    def step(self, t_s, x):
        """``(u, info)``: the input to apply and a dict (status, fallback, qp_status,
        qp_iterations, kkt, counters, x_pred, u_pred)."""
        xa = np.ascontiguousarray(x, float)
        out = _Out()
        u = np.zeros(self.n_u)
        self._lib.nmpc_step(float(t_s), xa.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                            u.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), ctypes.byref(out))
        xp = np.ctypeslib.as_array(self._lib.nmpc_x_pred(), ((self.N + 1) * self.n_x,))
        up = np.ctypeslib.as_array(self._lib.nmpc_u_pred(), (self.N * self.n_u,))
        info = {k: getattr(out, k) for k, _ in _Out._fields_}
        info["status"] = _STATUS.get(out.status, str(out.status))
        info["fallback"] = _FALLBACK.get(out.fallback, str(out.fallback))
        info["x_pred"] = xp.reshape(self.N + 1, self.n_x).copy()
        info["u_pred"] = up.reshape(self.N, self.n_u).copy()
        return u, info


def register() -> None:
    """Register :class:`CEngine` as the NMPC backend ``"c"`` (idempotent)."""
    from attopt.mpc.nmpc import register_backend
    register_backend("c", _factory)


register()

"""Python handle on the generated C QP solver (``csrc/aqp.c``), for tests and the NMPC backend.

:class:`CQPSolver` compiles ``aqp.c`` (double or float) into a shared library and solves

    min 1/2 x' H x + g' x   s.t.  Aeq x = beq,  lbx <= x <= ubx,  lbA <= A x <= ubA

through :mod:`ctypes`, returning the C status word as a :class:`QPStatus` flag set (every failure
has its own bit: iteration cap, infeasible, non-finite input/output, non-convex H, dimensions).
Bounds of magnitude >= 1e20 (or ``inf``) are absent.
"""
from __future__ import annotations

import ctypes
import enum
from dataclasses import dataclass

import numpy as np

from attopt.codegen.build import CSRC, compile_library
from attopt.errors import DimensionError

__all__ = ["QPStatus", "CQPResult", "CQPSolver"]

BIG = 1e20


class QPStatus(enum.IntFlag):
    """Bits of the C solver's status word (``AQP_*`` in ``aqp.h``); 0 is success."""

    OK = 0
    MAX_ITER = 1
    INFEASIBLE = 2
    NONFINITE_INPUT = 4
    NONFINITE_OUTPUT = 8
    NOT_CONVEX = 16
    BAD_DIMENSION = 32


def _structs(real):
    P = ctypes.POINTER(real)

    class Problem(ctypes.Structure):
        _fields_ = [("n", ctypes.c_int), ("meq", ctypes.c_int), ("m", ctypes.c_int),
                    ("H", P), ("g", P), ("Aeq", P), ("beq", P), ("lbx", P), ("ubx", P),
                    ("A", P), ("lbA", P), ("ubA", P)]

    class Settings(ctypes.Structure):
        _fields_ = [("max_iter", ctypes.c_int), ("feas_tol", real), ("factored", ctypes.c_int),
                    ("lam", P)]

    class Info(ctypes.Structure):
        _fields_ = [("status", ctypes.c_int), ("iterations", ctypes.c_int),
                    ("n_active", ctypes.c_int), ("objective", real), ("max_violation", real)]

    return Problem, Settings, Info


@dataclass(frozen=True)
class CQPResult:
    """Outcome of one C QP solve: ``x`` (n,), ``status`` (:class:`QPStatus`), ``iterations``
    (active-set changes), ``n_active``, ``objective``, ``max_violation``."""

    x: np.ndarray
    status: QPStatus
    iterations: int
    n_active: int
    objective: float
    max_violation: float

    @property
    def ok(self) -> bool:
        return self.status == QPStatus.OK


class CQPSolver:
    """The C dense QP solver, compiled on first use (``float32=True``: single precision)."""

    def __init__(self, *, float32: bool = False, max_iter: int | None = None,
                 feas_tol: float | None = None):
        self.float32 = bool(float32)
        self._real = ctypes.c_float if float32 else ctypes.c_double
        self._dtype = np.float32 if float32 else np.float64
        so = compile_library([CSRC / "aqp.c"], name="aqp_f" if float32 else "aqp_d",
                             float32=float32)
        self._lib = ctypes.CDLL(str(so))
        self._Problem, self._Settings, self._Info = _structs(self._real)
        self._lib.aqp_solve.restype = ctypes.c_int
        self._lib.aqp_default_settings.restype = self._Settings
        self._lib.aqp_default_settings.argtypes = [ctypes.c_int, ctypes.c_int]
        for f in (self._lib.aqp_work_size, self._lib.aqp_iwork_size):   # aqp.h's macros
            f.restype, f.argtypes = ctypes.c_int, [ctypes.c_int] * 3
        self.max_iter, self.feas_tol = max_iter, feas_tol

    def _arr(self, v, shape, name, fill=None):
        if v is None:
            if fill is None:
                return None
            v = np.full(shape, fill)
        a = np.ascontiguousarray(np.asarray(v, dtype=float).reshape(shape) if np.size(v) ==
                                 int(np.prod(shape)) else v, dtype=self._dtype)
        if a.shape != tuple(shape):
            raise DimensionError(f"{name} must have shape {tuple(shape)}, got {a.shape}",
                                 field=name)
        return np.clip(a, -BIG, BIG) if name.startswith(("lb", "ub")) else a

    @staticmethod
    def _rows(M, n, name) -> int:
        """Rows of a constraint matrix with ``n`` columns (a single row may be 1-D)."""
        a = np.asarray(M, dtype=float)
        if a.ndim > 2 or a.size % max(n, 1) or (a.ndim == 2 and a.shape[1] != n):
            raise DimensionError(f"{name} must have {n} columns, got shape {a.shape}",
                                 field=name)
        return a.size // max(n, 1)

    def solve(self, H, g, *, Aeq=None, beq=None, lbx=None, ubx=None, A=None, lbA=None,
              ubA=None) -> CQPResult:
        """Solve the QP (shapes: H (n,n), g (n,), Aeq (meq,n), A (m,n), bounds matching)."""
        H = np.asarray(H, dtype=float)
        if H.ndim != 2 or H.shape[0] != H.shape[1]:
            raise DimensionError(f"H must be square, got {H.shape}", field="H")
        n = H.shape[0]
        meq, m = (0 if M is None else self._rows(M, n, name)
                  for M, name in ((Aeq, "Aeq"), (A, "A")))
        arrs = dict(H=self._arr(H, (n, n), "H"), g=self._arr(g, (n,), "g"),
                    Aeq=self._arr(Aeq, (meq, n), "Aeq") if meq else None,
                    beq=self._arr(beq, (meq,), "beq") if meq else None,
                    lbx=self._arr(lbx, (n,), "lbx"), ubx=self._arr(ubx, (n,), "ubx"),
                    A=self._arr(A, (m, n), "A") if m else None,
                    lbA=self._arr(lbA, (m,), "lbA") if m else None,
                    ubA=self._arr(ubA, (m,), "ubA") if m else None)
        P = self._Problem(n=n, meq=meq, m=m)
        PT = ctypes.POINTER(self._real)
        for k, a in arrs.items():
            setattr(P, k, a.ctypes.data_as(PT) if a is not None else PT())
        s = self._lib.aqp_default_settings(n, m)
        if self.max_iter is not None:
            s.max_iter = int(self.max_iter)
        if self.feas_tol is not None:
            s.feas_tol = float(self.feas_tol)
        work = np.zeros(self._lib.aqp_work_size(n, meq, m), dtype=self._dtype)
        iwork = np.zeros(self._lib.aqp_iwork_size(n, meq, m), dtype=np.intc)
        x = np.zeros(n, dtype=self._dtype)
        info = self._Info()
        self._lib.aqp_solve(ctypes.byref(P), ctypes.byref(s), x.ctypes.data_as(PT),
                            work.ctypes.data_as(PT), iwork.ctypes.data_as(
                                ctypes.POINTER(ctypes.c_int)), ctypes.byref(info))
        return CQPResult(x.astype(float), QPStatus(info.status), int(info.iterations),
                         int(info.n_active), float(info.objective), float(info.max_violation))

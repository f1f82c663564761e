"""Compiled evaluation of the NMPC's SX functions (speed of the Python RTI).

CasADi's virtual machine interprets an SX function at roughly 5-10 ns per instruction; the
horizon linearisation of B2 has ~10^5 of them. :func:`compiled` generates C for a function
(``casadi.CodeGenerator``), compiles it once with the system C compiler into a cache folder keyed
by the SHA-256 of the source (``$ATTOPT_CACHE`` or ``~/.cache/attopt``), and loads it with
``casadi.external``; the result is the same function (same inputs, outputs, maths). Without a
compiler the SX function itself is returned. :class:`FastCall` evaluates a function through
CasADi's buffer interface (no DM conversions).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["compiled", "FastCall", "cache_dir", "find_compiler", "have_compiler"]


def cache_dir() -> Path:
    """Folder of the compiled libraries."""
    root = os.environ.get("ATTOPT_CACHE") or os.path.join(os.path.expanduser("~"), ".cache",
                                                          "attopt")
    return Path(root) / "nmpc"


def find_compiler() -> str | None:
    """Path of the system C compiler: ``$CC``, else cc, gcc or clang on the PATH; None when
    there is none (the one look-up of the compiled model and of :mod:`attopt.codegen`)."""
    for cc in (os.environ.get("CC"), "cc", "gcc", "clang"):
        found = shutil.which(cc) if cc else None
        if found:
            return found
    return None


def have_compiler() -> bool:
    """Whether :func:`find_compiler` finds one."""
    return find_compiler() is not None


def compiled(fn: ca.Function, flags=("-O2",)) -> ca.Function:
    """``fn`` compiled to a shared library (cached), or ``fn`` itself without a compiler or
    when compilation fails."""
    cc = find_compiler()
    if cc is None:
        return fn
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(fn)
        src_path = Path(gen.generate(tmp + os.sep))   # into tmp (no chdir: threads)
        src = src_path.read_bytes()
        key = hashlib.sha256(src + " ".join(flags).encode()).hexdigest()[:20]
        out = cache_dir() / f"{name}_{key}.so"
        if not out.exists():
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp_so = Path(tmp) / "lib.so"
            res = subprocess.run([cc, "-shared", "-fPIC", *flags, "-o", str(tmp_so),
                                  str(src_path), "-lm"], capture_output=True, text=True)
            if res.returncode != 0:
                return fn
            os.replace(shutil.copy(tmp_so, out.with_suffix(f".{os.getpid()}.tmp")), out)
    return ca.external(name, str(out))


class FastCall:
    """Evaluate a casadi Function on numpy arrays through its buffer interface.

    ``FastCall(fn)(a0, a1, ...) -> list of 1-D arrays`` (each output's nonzeros,
    column-major); the returned arrays are reused by the next call (copy to keep them).
    """

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self._buf, self._eval = fn.buffer()
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buf.set_res(i, memoryview(r))

    def __call__(self, *args):
        for dst, a in zip(self._args, args):
            dst[:] = np.asarray(a, float).ravel(order="F")
        self._eval()
        return self._res

"""C code generation from attopt's symbolic models, as an explicit, testable step.

Flight code (``attopt codegen``, ``docs/codegen.md``): :mod:`.flight` (file -> verified folder),
:mod:`.emit` (folder writer, host / Cortex-M7 builds, QEMU runs), :mod:`.nmpc_c` (the NMPC's
CasADi pieces + ``csrc/nmpc.c``), :mod:`.nmpc_backend` (``NMPC(..., backend="c")``),
:mod:`.allocator`, :mod:`.mekf`, :mod:`.qp` (ctypes twins of ``csrc/alloc.c``, ``csrc/mekf.c``,
``csrc/aqp.c``), :mod:`.build` (compiler, strict flags, cached builds). The hand-written C lives
in ``csrc/``.

``generate(fn, out_dir) -> Path`` writes plain C (no dynamic memory: CasADi's generated code
works on caller-provided work arrays) for one or more ``casadi.Function`` objects into
``out_dir`` -- never into the current directory -- deterministically (the same functions give
byte-identical files). ``compile_shared(c_file)`` builds a shared library with the system C
compiler so tests can load it back with ``casadi.external`` and compare it with the Python
function on random inputs.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import casadi as ca

from attopt.errors import AttoptError, SpecError

__all__ = ["generate", "compile_shared", "CodegenError"]


class CodegenError(AttoptError, RuntimeError):
    """Code generation or compilation failed."""


def generate(functions, out_dir, *, name: str | None = None) -> Path:
    """Write C code for ``functions`` (one ``casadi.Function`` or a list) into ``out_dir``.

    Returns the path of the ``.c`` file (a matching ``.h`` header is written beside it). SX
    functions are generated as they are; MX functions are expanded to SX first so the code has
    no calls into the CasADi runtime.
    """
    fns = [functions] if isinstance(functions, ca.Function) else list(functions)
    if not fns:
        raise SpecError("nothing to generate", field="functions")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = name or fns[0].name()
    if not base.isidentifier():
        raise SpecError(f"'{base}' is not a valid C identifier", field="name")
    gen = ca.CodeGenerator(f"{base}.c", {"with_header": True, "with_mem": False,
                                         "verbose": False, "mex": False})
    for f in fns:
        gen.add(f.expand() if f.is_a("MXFunction") else f)
    # CasADi writes into a prefix directory; give it out_dir explicitly
    gen.generate(str(out) + "/")
    c_file = out / f"{base}.c"
    if not c_file.exists():  # pragma: no cover - CasADi contract
        raise CodegenError(f"CasADi did not write {c_file}")
    return c_file


def compile_shared(c_file, *, cc: str | None = None, flags=("-O2", "-fPIC", "-shared")) -> Path:
    """Compile generated C into a shared library beside it (``.so``); returns its path."""
    from attopt.codegen.build import find_cc
    c_file = Path(c_file)
    cc = find_cc(cc)               # the one compiler look-up ($CC, cc, gcc, clang)
    so = c_file.with_suffix(".so")
    res = subprocess.run([cc, *flags, str(c_file), "-o", str(so), "-lm"], capture_output=True,
                         text=True)
    if res.returncode != 0:
        raise CodegenError(f"compiling {c_file} failed:\n{res.stderr[-2000:]}")
    return so

"""Building attopt's C sources: the compiler, the strict flags, shared libraries for tests.

The hand-written C of the flight code (QP solver, MEKF, allocator, NMPC step) lives in
``attopt/codegen/csrc``; CasADi-generated pieces are written beside it by the emitters. This
module compiles them with the system compiler (``cc``/``gcc``) into a shared library that
:mod:`ctypes` loads, in double (default) or single precision (``-DATTOPT_FLOAT``), and with the
hardening flags of the flight build (``-std=c99 -Wall -Wextra -Werror -pedantic``).
"""
from __future__ import annotations

import hashlib
import shutil
import subprocess
import tempfile
from pathlib import Path

from attopt.errors import SpecError

__all__ = ["CSRC", "STRICT_FLAGS", "SANITIZE_FLAGS", "find_cc", "compile_library",
           "build_cache_dir"]

#: directory of the hand-written C sources shipped with attopt
CSRC = Path(__file__).resolve().parent / "csrc"

#: warnings of the flight build: any warning is an error
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")

#: AddressSanitizer + UndefinedBehaviorSanitizer, aborting on the first finding
SANITIZE_FLAGS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                  "-fno-omit-frame-pointer", "-g")


def find_cc(cc: str | None = None) -> str:
    """Path of the C compiler (``cc`` or ``gcc`` on PATH unless given)."""
    from attopt.codegen import CodegenError
    found = cc or shutil.which("cc") or shutil.which("gcc")
    if found is None:
        raise CodegenError("no C compiler (cc/gcc) found on PATH")
    return found


def build_cache_dir() -> Path:
    """Per-user temporary folder where test builds are cached (never the CWD or the repo)."""
    d = Path(tempfile.gettempdir()) / "attopt-codegen-cache"
    d.mkdir(parents=True, exist_ok=True)
    return d


def compile_library(sources, *, name: str, out_dir=None, float32: bool = False,
                    optimize: str = "-O2", extra_flags=(), include_dirs=(), cc: str | None = None,
                    strict: bool = True) -> Path:
    """Compile C ``sources`` into a shared library ``lib<name>.so`` and return its path.

    ``out_dir`` defaults to a content-addressed folder under :func:`build_cache_dir` (the same
    sources and flags are not rebuilt). ``float32`` builds with ``-DATTOPT_FLOAT``.
    """
    from attopt.codegen import CodegenError
    if not name.isidentifier():
        raise SpecError(f"'{name}' is not a valid library name", field="name")
    srcs = [Path(s) for s in sources]
    if not srcs:
        raise SpecError("no sources to compile", field="sources")
    cc = find_cc(cc)
    flags = [*(STRICT_FLAGS if strict else ("-std=c99",)), optimize, "-fPIC", "-shared",
             *extra_flags]
    if float32:
        flags.append("-DATTOPT_FLOAT")
    incs = [f"-I{CSRC}", *(f"-I{d}" for d in include_dirs)]
    if out_dir is None:
        h = hashlib.sha256()
        for s in srcs:
            h.update(s.read_bytes())
        for d in [CSRC, *map(Path, include_dirs)]:
            for hdr in sorted(Path(d).glob("*.h")):
                h.update(hdr.read_bytes())
        h.update(" ".join([cc, *flags, *incs]).encode())
        out_dir = build_cache_dir() / f"{name}-{h.hexdigest()[:16]}"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    so = out / f"lib{name}.so"
    if so.exists() and out_dir is not None and so.stat().st_size > 0 and \
            str(out).startswith(str(build_cache_dir())):
        return so
    tmp = out / f".lib{name}.so.tmp"
    res = subprocess.run([cc, *flags, *incs, *map(str, srcs), "-o", str(tmp), "-lm"],
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise CodegenError(f"compiling {', '.join(s.name for s in srcs)} failed:\n"
                           f"{res.stderr[-3000:]}")
    tmp.replace(so)
    return so

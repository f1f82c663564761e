"""Building attopt's C sources: the compiler, the strict flags, shared libraries for tests.

The hand-written C of the flight code (QP solver, MEKF, allocator, NMPC step) lives in
``attopt/codegen/csrc``; CasADi-generated pieces are written beside it by the emitters. This
module compiles them with the system compiler (``cc``/``gcc``) into a shared library that
:mod:`ctypes` loads, in double (default) or single precision (``-DATTOPT_FLOAT``), and with the
hardening flags of the flight build (``-std=c99 -Wall -Wextra -Werror -pedantic``).
"""
from __future__ import annotations

import hashlib
import os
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
    """Path of the C compiler: ``cc`` when given, else
    :func:`attopt.mpc.nmpc.compiled.find_compiler` (``$CC``, cc, gcc or clang on PATH)."""
    from attopt.codegen import CodegenError
    from attopt.mpc.nmpc.compiled import find_compiler
    found = cc or find_compiler()
    if found is None:
        raise CodegenError("no C compiler ($CC, cc, gcc or clang) found on PATH")
    return found


def build_cache_dir() -> Path:
    """Per-user temporary folder where test builds are cached (never the CWD or the repo)."""
    d = Path(tempfile.gettempdir()) / "attopt-codegen-cache"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _includes(src: Path, dirs) -> list:
    """Headers a source includes with quotes, found in its folder or ``dirs`` (one level, plus
    what those headers include in turn, bounded)."""
    import re
    seen, todo, out = set(), [src], []
    pat = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)
    for _ in range(64):
        if not todo:
            break
        f = todo.pop()
        for name in pat.findall(f.read_text(errors="replace")):
            if name in seen:
                continue
            seen.add(name)
            for d in [f.parent, *dirs]:
                p = Path(d) / name
                if p.exists():
                    out.append(p)
                    todo.append(p)
                    break
    return out


def compile_library(sources, *, name: str, out_dir=None, float32: bool = False,
                    optimize: str = "-O2", extra_flags=(), include_dirs=(), cc: str | None = None,
                    strict: bool = True) -> Path:
    """Compile C ``sources`` into a shared library ``lib<name>.so`` and return its path.

    Each object file is cached under :func:`build_cache_dir` by the SHA-256 of its source, the
    headers it includes and the flags (a large CasADi-generated source is compiled once), the
    library is linked into ``out_dir`` (default: a cache folder keyed by the objects).
    ``float32`` builds with ``-DATTOPT_FLOAT``.
    """
    from attopt.codegen import CodegenError
    if not name.isidentifier():
        raise SpecError(f"'{name}' is not a valid library name", field="name")
    srcs = [Path(s) for s in sources]
    if not srcs:
        raise SpecError("no sources to compile", field="sources")
    cc = find_cc(cc)
    flags = [*(STRICT_FLAGS if strict else ("-std=c99",)), optimize, "-fPIC", *extra_flags]
    if float32:
        flags.append("-DATTOPT_FLOAT")
    dirs = [CSRC, *map(Path, include_dirs)]
    incs = [f"-I{d}" for d in dirs]
    objs, h_all = [], hashlib.sha256()
    cache = build_cache_dir() / "obj"
    cache.mkdir(parents=True, exist_ok=True)
    for s in srcs:
        h = hashlib.sha256(s.read_bytes())
        for hdr in _includes(s, dirs):
            h.update(hdr.name.encode())
            h.update(hdr.read_bytes())
        h.update(" ".join([cc, *flags]).encode())
        key = h.hexdigest()[:24]
        obj = cache / f"{s.stem}-{key}.o"
        if not obj.exists():
            tmp = cache / f".{obj.name}.{os.getpid()}.tmp"
            res = subprocess.run([cc, *flags, *incs, "-c", str(s), "-o", str(tmp)],
                                 capture_output=True, text=True)
            if res.returncode != 0:
                raise CodegenError(f"compiling {s.name} failed:\n{res.stderr[-3000:]}")
            tmp.replace(obj)
        objs.append(obj)
        h_all.update(key.encode())
    if out_dir is None:
        out_dir = build_cache_dir() / f"{name}-{h_all.hexdigest()[:16]}"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    so = out / f"lib{name}.so"
    if so.exists() and so.stat().st_size > 0 and str(out).startswith(str(build_cache_dir())):
        return so
    tmp = out / f".lib{name}.so.{os.getpid()}.tmp"
    res = subprocess.run([cc, "-shared", *map(str, objs), "-o", str(tmp), "-lm"],
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise CodegenError(f"linking {name} failed:\n{res.stderr[-3000:]}")
    tmp.replace(so)
    return so

"""Write a flight-code folder: C99 sources, header, build files, test driver, target reports.

``emit(out_dir, mekf=..., allocator=..., nmpc=...)`` writes, for the components given,

* the hand-written C of :data:`attopt.codegen.build.CSRC` they need (QP solver, MEKF, allocator,
  NMPC step) and the CasADi-generated model functions (NMPC linearisation and plant step);
* ``attopt_flight.h`` -- every size as a macro and the exact input/output layout (units,
  frames) -- and ``attopt_flight_data.c`` with the constant configurations;
* ``driver.c`` (deterministic stream + fuzz, prints results as hex bit patterns),
  ``io_host.c`` / ``io_qemu.c`` (platform output), a ``Makefile`` and a ``CMakeLists.txt``.

The code uses static memory only (no malloc, no VLAs: ``-Wvla`` is part of the flags), no
recursion, and needs only ``libm``. :func:`build_host` compiles the driver with the strict flags
(double, float, or with AddressSanitizer + UndefinedBehaviorSanitizer), :func:`build_cortex_m7`
cross-compiles for a Cortex-M7 (``arm-none-eabi-gcc -mcpu=cortex-m7 -mfpu=fpv5-d16
-mfloat-abi=hard``) and reports flash, RAM and the worst stack (call graph of
``-fcallgraph-info=su``), and :func:`run_qemu` runs that build under ``qemu-arm``.

Install the cross tools (Debian/Ubuntu): ``apt-get install -y gcc-arm-none-eabi
libnewlib-arm-none-eabi qemu-user``.
"""
from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from attopt.codegen.build import CSRC, SANITIZE_FLAGS, STRICT_FLAGS, find_cc
from attopt.errors import SpecError

__all__ = ["Component", "FlightPackage", "TargetReport", "emit", "build_host",
           "build_cortex_m7", "run_qemu", "build_m7_machine", "run_qemu_system", "M7_FLAGS",
           "CROSS_INSTALL_COMMAND",
           "mekf_component", "allocator_component"]

#: the one OS command that installs the cross compiler and QEMU (Debian/Ubuntu)
CROSS_INSTALL_COMMAND = ("apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi "
                         "qemu-user")

#: Cortex-M7 with the double-precision FPU, hard-float ABI
M7_FLAGS = ("-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard", "-mthumb")

#: flags added to the strict ones for every build
EXTRA_FLAGS = ("-Wvla", "-Wshadow", "-Wstrict-prototypes")


@dataclass(frozen=True)
class Component:
    """One generated component: the C files it needs and its header/data text."""

    name: str                     # "mekf", "alloc", "nmpc"
    macro: str                    # ATTOPT_HAS_...
    csrc: tuple                   # files copied from CSRC
    header: str                   # text for attopt_flight.h
    data: str                     # text for attopt_flight_data.c
    generated: dict = field(default_factory=dict)   # file name -> text (CasADi output ...)


@dataclass(frozen=True)
class FlightPackage:
    """The folder written by :func:`emit`: ``sources`` (library C files), ``driver`` files,
    ``header`` path and the component names."""

    out_dir: Path
    sources: tuple
    driver: tuple
    header: Path
    components: tuple


@dataclass(frozen=True)
class TargetReport:
    """Size of the Cortex-M7 build (bytes): ``flash`` = text + data, ``ram`` = data + bss of the
    flight code (driver and libc excluded), the same for the linked driver image, the worst
    stack depth over the call graph and the deepest chain, per-function stack frames."""

    flash: int
    ram: int
    image_flash: int
    image_ram: int
    worst_stack: int
    worst_chain: tuple
    frames: dict
    elf: Path

    def summary(self) -> str:
        chain = " -> ".join(self.worst_chain)
        return (f"Cortex-M7 (-mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard): flight code "
                f"flash {self.flash} B, RAM {self.ram} B (static); worst stack {self.worst_stack}"
                f" B ({chain}); linked driver image flash {self.image_flash} B, RAM "
                f"{self.image_ram} B")


_COMMON = ("at_real.h", "aqp.h", "aqp.c")


def _c(v) -> str:
    return repr(float(v))


def mekf_component(config) -> Component:
    """The MEKF component for an :class:`attopt.estimation.mekf.MEKFConfig`."""
    from attopt.codegen.mekf import mekf_gates
    from attopt.estimation.mekf import MEKFConfig
    if not isinstance(config, MEKFConfig):
        raise SpecError("mekf must be an MEKFConfig", field="mekf")
    g = mekf_gates(config)
    header = f"""
/* ---- MEKF (attitude + gyro bias), see mekf.h --------------------------------------------
 * state: q_BN (4, scalar last, Hamilton), bias (3, rad/s, body), P (6 x 6 row-major, error state
 * [dtheta (rad, body), dbeta (rad/s, body)]).  Inputs: gyro omega_meas (3, rad/s, body) over dt
 * (s); vector update b_B (3, body), r_N (3, inertial), sigma (rad); quaternion update q_meas_BN
 * (4) with R_B (3 x 3, rad^2, body).  Noise: ARW {config.sigma_arw_rad_sqrt_s:g} rad/s^1/2, RRW
 * {config.sigma_rrw_rad_s_sqrt_s:g} rad/s^3/2.
 */
#define ATTOPT_HAS_MEKF 1
#include "mekf.h"
#define ATTOPT_MEKF_NQ 4
#define ATTOPT_MEKF_NERR 6
extern const mekf_config ATTOPT_MEKF_CONFIG;
/* initial state: q0_BN, zero bias, P = diag(sigma0_att^2 I3, sigma0_bias^2 I3) */
void attopt_mekf_init(mekf_state *s, const at_real q0_BN[4]);
"""
    data = f"""
const mekf_config ATTOPT_MEKF_CONFIG = {{
    {_c(config.sigma_arw_rad_sqrt_s)}, {_c(config.sigma_rrw_rad_s_sqrt_s)},
    {_c(config.sigma0_att_rad)}, {{{_c(g[0])}, {_c(g[1])}, {_c(g[2])}}},
    {int(config.gating)}, {int(config.reset_after_rejections)},
    {_c(config.underweighting)}, {_c(config.underweighting_ratio)}
}};

void attopt_mekf_init(mekf_state *s, const at_real q0_BN[4])
{{
    int i;
    memset(s, 0, sizeof *s);
    for (i = 0; i < 4; ++i) s->q[i] = q0_BN[i];
    for (i = 0; i < 3; ++i) {{
        s->P[i * 7] = AT_LIT({_c(config.sigma0_att_rad ** 2)});
        s->P[(i + 3) * 7] = AT_LIT({_c(config.sigma0_bias_rad_s ** 2)});
    }}
}}
"""
    return Component("mekf", "ATTOPT_HAS_MEKF", ("mekf.h", "mekf.c"), header, data)


def allocator_component(allocator) -> Component:
    """The wheel-allocator component for a :class:`attopt.mpc.allocation.WheelAllocator`."""
    from attopt.codegen.allocator import emit_alloc_data, wheel_alloc_constants
    k = wheel_alloc_constants(allocator)
    header = f"""
/* ---- Reaction-wheel allocator, see alloc.h -----------------------------------------------
 * input: torque_B (3, N m, body: torque the wheels exert on the body), optional h_w ({k['n']},
 * N m s, wheel order of the spec) and omega_B (3, rad/s, body); output: u = motor torques on
 * the wheels ({k['n']}, N m), achieved_B = M u (3, N m, body), M = -A.
 */
#define ATTOPT_HAS_ALLOC 1
#include "alloc.h"
#define ATTOPT_ALLOC_N_WHEELS {k['n']}
extern const alloc_config ATTOPT_ALLOC_CONFIG;
"""
    data = emit_alloc_data(k, "ATTOPT_ALLOC_CONFIG").split("\n", 1)[1]
    return Component("alloc", "ATTOPT_HAS_ALLOC", ("alloc.h", "alloc.c"), header, data)


def _header(components, title) -> str:
    body = "".join(c.header for c in components)
    return f"""/* attopt_flight.h -- generated by attopt.codegen ({title}); do not edit.
 *
 * C99, static memory only (no malloc, no VLAs), no recursion, every loop bounded; needs only
 * libm.  Scalar type at_real: double, or float when built with -DATTOPT_FLOAT.  Conventions:
 * quaternions scalar last [x, y, z, w] (Hamilton), q_BN rotates N axes onto B axes; SI units.
 * Functions that keep state use static storage: call them from one thread of control.
 */
#ifndef ATTOPT_FLIGHT_H
#define ATTOPT_FLIGHT_H

#include "at_real.h"
{body}
#endif
"""


def _makefile(sources, name) -> str:
    src = " ".join(sources)
    strict = " ".join((*STRICT_FLAGS, *EXTRA_FLAGS))
    m7 = " ".join(M7_FLAGS)
    san = " ".join(SANITIZE_FLAGS)
    return f"""# Makefile of the generated flight code ({name}); targets:
#   make            host driver, double (./attopt_driver) and float (./attopt_driver_float)
#   make lib        static library libattopt_flight.a (double)
#   make asan       driver with AddressSanitizer + UndefinedBehaviorSanitizer
#   make m7         Cortex-M7 build (arm-none-eabi-gcc), stack usage in *.su / *.ci
#   make qemu       run the Cortex-M7 driver under qemu-arm
# Cross tools: {CROSS_INSTALL_COMMAND}
CC ?= cc
ARM_CC ?= arm-none-eabi-gcc
QEMU ?= qemu-arm
CFLAGS ?= {strict} -O2
SRC = {src}

all: attopt_driver attopt_driver_float

attopt_driver: $(SRC) driver.c io_host.c
\t$(CC) $(CFLAGS) $^ -o $@ -lm

attopt_driver_float: $(SRC) driver.c io_host.c
\t$(CC) $(CFLAGS) -DATTOPT_FLOAT $^ -o $@ -lm

lib: $(SRC)
\t$(CC) $(CFLAGS) -c $(SRC)
\tar rcs libattopt_flight.a $(SRC:.c=.o)

asan: $(SRC) driver.c io_host.c
\t$(CC) $(CFLAGS) {san} $^ -o attopt_driver_asan -lm

m7: $(SRC) driver.c io_qemu.c
\t$(ARM_CC) $(CFLAGS) {m7} -ffunction-sections -fdata-sections -fstack-usage \\
\t  -fcallgraph-info=su -nostartfiles -Wl,--gc-sections $^ -o attopt_driver_m7.elf -lm -lc -lgcc

qemu: m7
\t$(QEMU) -cpu max ./attopt_driver_m7.elf

# bare-metal image for QEMU's mps2-an500 (Cortex-M7) machine, per-step instruction counts
m7-machine: $(SRC) driver.c start_m7.c
\t$(ARM_CC) -std=c99 -O2 {m7} -c start_m7.c -o start_m7.o
\t$(ARM_CC) $(CFLAGS) {m7} -DATTOPT_STEP_COUNTER -ffunction-sections -fdata-sections \\
\t  -nostartfiles -T m7.ld -Wl,--gc-sections $(SRC) driver.c start_m7.o \\
\t  -o attopt_driver_mps2.elf -lm -lc -lgcc
\tqemu-system-arm -M mps2-an500 -nographic -icount shift=0 \\
\t  -semihosting-config enable=on,target=native -kernel attopt_driver_mps2.elf

clean:
\trm -f attopt_driver attopt_driver_float attopt_driver_asan attopt_driver_*.elf *.o *.a \\
\t  *.su *.ci

.PHONY: all lib asan m7 qemu m7-machine clean
"""


def _cmake(sources, name) -> str:
    src = " ".join(sources)
    return f"""# CMake build of the generated flight code ({name})
cmake_minimum_required(VERSION 3.13)
project(attopt_flight C)
option(ATTOPT_FLOAT "single precision (at_real = float)" OFF)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
add_library(attopt_flight STATIC {src})
target_include_directories(attopt_flight PUBLIC ${{CMAKE_CURRENT_SOURCE_DIR}})
target_compile_options(attopt_flight PRIVATE {" ".join((*STRICT_FLAGS[1:], *EXTRA_FLAGS))})
if(ATTOPT_FLOAT)
  target_compile_definitions(attopt_flight PUBLIC ATTOPT_FLOAT)
endif()
find_library(M_LIB m)
if(M_LIB)
  target_link_libraries(attopt_flight PUBLIC ${{M_LIB}})
endif()
add_executable(attopt_driver driver.c io_host.c)
target_link_libraries(attopt_driver attopt_flight)
"""


def emit(out_dir, *, mekf=None, allocator=None, nmpc=None, extra=(),
         title: str = "attopt flight code") -> FlightPackage:
    """Write the flight-code folder for the components given (module docstring).

    Parameters
    ----------
    out_dir : folder to write (created; existing generated files are overwritten)
    mekf : :class:`~attopt.estimation.mekf.MEKFConfig` or None
    allocator : :class:`~attopt.mpc.allocation.WheelAllocator` or None
    nmpc : an NMPC controller (:class:`attopt.mpc.nmpc.NMPC`) or None
    extra : further :class:`Component` objects
    """
    comps = []
    if mekf is not None:
        comps.append(mekf_component(mekf))
    if allocator is not None:
        comps.append(allocator_component(allocator))
    if nmpc is not None:
        from attopt.codegen.nmpc_c import nmpc_component
        comps.append(nmpc_component(nmpc))
    comps.extend(extra)
    if not comps:
        raise SpecError("nothing to generate: give mekf, allocator and/or nmpc",
                        field="components")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = list(_COMMON)
    for c in comps:
        files += [f for f in c.csrc if f not in files]
    for f in files + ["at_io.h", "driver.c", "io_host.c", "io_qemu.c", "start_m7.c", "m7.ld"]:
        shutil.copyfile(CSRC / f, out / f)
    gen_c = []
    for c in comps:
        for fname, text in c.generated.items():
            (out / fname).write_text(text)
            if fname.endswith(".c"):
                gen_c.append(fname)
    header = out / "attopt_flight.h"
    header.write_text(_header(comps, title))
    data = ('/* attopt_flight_data.c -- generated constants; do not edit. */\n'
            '#include <string.h>\n\n#include "attopt_flight.h"\n' +
            "".join(c.data for c in comps))
    (out / "attopt_flight_data.c").write_text(data)
    sources = tuple([f for f in files if f.endswith(".c")] + gen_c + ["attopt_flight_data.c"])
    (out / "Makefile").write_text(_makefile(sources, title))
    (out / "CMakeLists.txt").write_text(_cmake(sources, title))
    return FlightPackage(out, sources, ("driver.c", "io_host.c"), header,
                         tuple(c.name for c in comps))


def _run(cmd, cwd, what):
    from attopt.codegen import CodegenError
    res = subprocess.run([str(c) for c in cmd], cwd=str(cwd), capture_output=True, text=True)
    if res.returncode != 0:
        raise CodegenError(f"{what} failed ({' '.join(map(str, cmd[:3]))} ...):\n"
                           f"{(res.stderr or res.stdout)[-3000:]}")
    return res


def build_host(pkg: FlightPackage, *, float32: bool = False, sanitize: bool = False,
               optimize: str = "-O2", cc: str | None = None, extra_sources=(),
               output: str | None = None, extra_flags=()) -> Path:
    """Compile the driver for the host with the strict flags; returns the executable."""
    cc = find_cc(cc)
    name = output or ("attopt_driver" + ("_float" if float32 else "") +
                      ("_asan" if sanitize else ""))
    flags = [*STRICT_FLAGS, *EXTRA_FLAGS, optimize, *extra_flags]
    if float32:
        flags.append("-DATTOPT_FLOAT")
    if sanitize:
        flags += list(SANITIZE_FLAGS)
    srcs = [*pkg.sources, *(extra_sources or pkg.driver)]
    _run([cc, *flags, *srcs, "-o", name, "-lm"], pkg.out_dir, "host build")
    return pkg.out_dir / name


def build_shared(pkg: FlightPackage, *, float32: bool = False, cc: str | None = None,
                 name: str = "libattopt_flight") -> Path:
    """The flight code as a shared library (for ctypes), strict flags, -O2."""
    cc = find_cc(cc)
    flags = [*STRICT_FLAGS, *EXTRA_FLAGS, "-O2", "-fPIC", "-shared"]
    if float32:
        flags.append("-DATTOPT_FLOAT")
    so = f"{name}{'_float' if float32 else ''}.so"
    _run([cc, *flags, *pkg.sources, "-o", so, "-lm"], pkg.out_dir, "shared build")
    return pkg.out_dir / so


def arm_tools() -> dict:
    """Paths of ``arm-none-eabi-gcc``, ``arm-none-eabi-size`` and ``qemu-arm`` (None if absent)."""
    return {k: shutil.which(k) for k in ("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-arm")}


def _parse_ci(files):
    """Call graph and frame sizes from GCC's ``.ci`` files: (frames, edges)."""
    frames, edges, owner = {}, {}, {}
    node = re.compile(r'node: \{ title: "([^"]+)" label: "[^"]*?\\n[^"]*?\\n(\d+) bytes')
    edge = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')

    def short(name):   # "/dir/file.c:fn" (static) -> "file.c:fn"
        return Path(name).name if ":" in name else name

    for f in files:
        text = Path(f).read_text()
        for name, size in node.findall(text):
            frames[short(name)] = max(frames.get(short(name), 0), int(size))
            owner[short(name)] = Path(f).stem
        for a, b in edge.findall(text):
            edges.setdefault(short(a), set()).add(short(b))
    return frames, edges, owner


def _worst_stack(frames, edges, roots):
    """Deepest stack over the (acyclic) call graph from ``roots``: (bytes, chain). Iterative
    (no recursion in our code, none here either); a cycle raises CodegenError."""
    from attopt.codegen import CodegenError
    best: dict = {}
    order, state, stack = [], {}, []
    for r in roots:
        if r in state:
            continue
        stack.append((r, iter(sorted(edges.get(r, ())))))
        state[r] = 1
        while stack:
            fn, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                stack.pop()
                state[fn] = 2
                order.append(fn)
            elif state.get(nxt) == 1:
                raise CodegenError(f"recursion in the call graph: {fn} -> {nxt}")
            elif nxt not in state:
                state[nxt] = 1
                stack.append((nxt, iter(sorted(edges.get(nxt, ())))))
    for fn in order:   # callees first
        own = frames.get(fn, 0)
        sub = [(best[c][0], c) for c in edges.get(fn, ()) if c in best]
        if sub:
            d, c = max(sub)
            best[fn] = (own + d, (fn, *best[c][1]))
        else:
            best[fn] = (own, (fn,))
    return max((best[r] for r in roots if r in best), default=(0, ()))


def build_cortex_m7(pkg: FlightPackage, *, float32: bool = False, entry_points=None,
                    defines=(), subdir: str | None = None) -> TargetReport:
    """Cross-compile for a Cortex-M7 and report flash, RAM and the worst stack.

    The flight code's sizes come from its object files (``arm-none-eabi-size``), the stack
    from GCC's ``-fcallgraph-info=su`` call graph (frames of the flight code; calls into libm
    are leaves of unknown depth and counted as 0, said in the report's chain). Raises
    :class:`~attopt.codegen.CodegenError` when the tools are missing."""
    from attopt.codegen import CodegenError
    tools = arm_tools()
    if tools["arm-none-eabi-gcc"] is None or tools["arm-none-eabi-size"] is None:
        raise CodegenError(f"arm-none-eabi-gcc not found; install it with: "
                           f"{CROSS_INSTALL_COMMAND}")
    d = pkg.out_dir / (subdir or ("m7_float" if float32 else "m7"))
    d.mkdir(exist_ok=True)
    flags = [*STRICT_FLAGS, *EXTRA_FLAGS, "-O2", *M7_FLAGS, "-ffunction-sections",
             "-fdata-sections", "-fstack-usage", "-fcallgraph-info=su", f"-I{pkg.out_dir}"]
    if float32:
        flags.append("-DATTOPT_FLOAT")
    flags += [f"-D{x}" for x in defines]
    objs = []
    for s in pkg.sources:
        o = Path(s).with_suffix(".o").name
        _run([tools["arm-none-eabi-gcc"], *flags, "-c", pkg.out_dir / s, "-o", o], d,
             f"Cortex-M7 compile of {s}")
        objs.append(o)
    for s in ("driver.c", "io_qemu.c"):
        o = Path(s).with_suffix(".o").name
        _run([tools["arm-none-eabi-gcc"], *flags, "-c", pkg.out_dir / s, "-o", o], d,
             f"Cortex-M7 compile of {s}")
    elf = d / "attopt_driver_m7.elf"
    _run([tools["arm-none-eabi-gcc"], *M7_FLAGS, "-nostartfiles", "-Wl,--gc-sections",
          *objs, "driver.o", "io_qemu.o", "-o", elf.name, "-lm", "-lc", "-lgcc"], d,
         "Cortex-M7 link")
    res = _run([tools["arm-none-eabi-size"], "-t", *objs], d, "size")
    tot = res.stdout.strip().splitlines()[-1].split()
    text, data, bss = int(tot[0]), int(tot[1]), int(tot[2])
    res = _run([tools["arm-none-eabi-size"], elf.name], d, "size")
    it, idata, ibss = (int(v) for v in res.stdout.strip().splitlines()[-1].split()[:3])
    frames, edges, owner = _parse_ci(sorted(d.glob("*.ci")))
    own = {f for f, o in owner.items() if o not in ("driver", "io_qemu")}
    called = {c for f in own for c in edges.get(f, ())}
    roots = entry_points or sorted(f for f in own if f not in called)
    if not roots:
        raise CodegenError("no entry points found in the call graph")
    worst, chain = _worst_stack(frames, edges, roots)
    return TargetReport(text + data, data + bss, it + idata, idata + ibss, worst, chain,
                        {k: v for k, v in frames.items() if k in own}, elf)


def run_qemu(report_or_elf, *, timeout_s: float = 600.0, count_instructions: bool = False):
    """Run the Cortex-M7 driver under ``qemu-arm`` (user mode, ``-cpu max``: user-mode QEMU has
    no M-profile machine; the Thumb-2/FPv5 instructions of the M7 build execute unchanged).
    Returns stdout, or ``(stdout, instructions)`` with ``count_instructions``: QEMU single-steps
    (one translation block per guest instruction) and logs each executed block into a pipe that
    is counted here (slow: about a few million instructions per second)."""
    import os
    import tempfile
    import threading
    from attopt.codegen import CodegenError
    elf = Path(getattr(report_or_elf, "elf", report_or_elf))
    q = arm_tools()["qemu-arm"]
    if q is None:
        raise CodegenError(f"qemu-arm not found; install it with: {CROSS_INSTALL_COMMAND}")
    cmd = [q, "-cpu", "max"]
    if not count_instructions:
        res = subprocess.run([*cmd, str(elf)], capture_output=True, text=True, timeout=timeout_s)
        if res.returncode not in (0, 1):
            raise CodegenError(f"qemu-arm run failed (exit {res.returncode}): "
                               f"{res.stderr[-2000:]}")
        return res.stdout
    with tempfile.TemporaryDirectory() as tmp:
        fifo = Path(tmp) / "trace"
        os.mkfifo(fifo)
        count = [0]

        def reader():
            tail = b""
            with open(fifo, "rb") as fh:
                while True:
                    chunk = fh.read(1 << 20)
                    if not chunk:
                        break
                    buf = tail + chunk
                    count[0] += buf.count(b"Trace ") - tail.count(b"Trace ")
                    tail = buf[-5:]

        th = threading.Thread(target=reader, daemon=True)
        th.start()
        res = subprocess.run([*cmd, "-singlestep", "-d", "exec,nochain", "-D", str(fifo),
                              str(elf)], capture_output=True, text=True, timeout=timeout_s)
        th.join(timeout=60)
    if res.returncode not in (0, 1):
        raise CodegenError(f"qemu-arm run failed (exit {res.returncode}): {res.stderr[-2000:]}")
    return res.stdout, count[0]


def build_m7_machine(pkg: FlightPackage, *, float32: bool = False,
                     step_counter: bool = True) -> Path:
    """Bare-metal Cortex-M7 image of the driver for QEMU's ``mps2-an500`` machine
    (``start_m7.c``: vector table, FPU enable, semihosting output; ``m7.ld``: code at 0x0, data
    at 0x20000000). With ``step_counter`` the driver prints the instructions of every NMPC step
    and allocator call (SysTick under ``-icount shift=0``)."""
    from attopt.codegen import CodegenError
    cc = arm_tools()["arm-none-eabi-gcc"]
    if cc is None:
        raise CodegenError(f"arm-none-eabi-gcc not found; install it with: "
                           f"{CROSS_INSTALL_COMMAND}")
    d = pkg.out_dir / ("mps2_float" if float32 else "mps2")
    d.mkdir(exist_ok=True)
    flags = [*STRICT_FLAGS, *EXTRA_FLAGS, "-O2", *M7_FLAGS, "-ffunction-sections",
             "-fdata-sections", f"-I{pkg.out_dir}"]
    if float32:
        flags.append("-DATTOPT_FLOAT")
    if step_counter:
        flags.append("-DATTOPT_STEP_COUNTER")
    srcs = [pkg.out_dir / s for s in (*pkg.sources, "driver.c")]
    elf = d / "attopt_driver_mps2.elf"
    # the start-up (vector table of addresses) is harness code outside ISO C: no -pedantic
    _run([cc, "-std=c99", "-O2", *M7_FLAGS, f"-I{pkg.out_dir}", "-c",
          pkg.out_dir / "start_m7.c", "-o", "start_m7.o"], d, "mps2-an500 start-up")
    _run([cc, *flags, "-nostartfiles", "-T", pkg.out_dir / "m7.ld", "-Wl,--gc-sections",
          *srcs, "start_m7.o", "-o", elf.name, "-lm", "-lc", "-lgcc"], d, "mps2-an500 build")
    return elf


def run_qemu_system(elf, *, timeout_s: float = 900.0) -> str:
    """Run a :func:`build_m7_machine` image on ``qemu-system-arm -M mps2-an500`` (a Cortex-M7
    CPU model) with ``-icount shift=0`` (deterministic: 1 ns of virtual time per
    instruction); returns the driver's output."""
    from attopt.codegen import CodegenError
    q = shutil.which("qemu-system-arm")
    if q is None:
        raise CodegenError("qemu-system-arm not found; install it with: apt-get install -y "
                           "qemu-system-arm")
    res = subprocess.run([q, "-M", "mps2-an500", "-nographic", "-icount", "shift=0",
                          "-semihosting-config", "enable=on,target=native", "-kernel",
                          str(elf)], capture_output=True, text=True, timeout=timeout_s)
    if "end " not in res.stdout:
        raise CodegenError(f"mps2-an500 run failed (exit {res.returncode}): "
                           f"{res.stderr[-2000:]}")
    return res.stdout

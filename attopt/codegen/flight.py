"""From a file to a verified flight-code folder (the library side of ``attopt codegen``).

:func:`components_from_file` reads what to generate from

* a closed-loop scenario (``attopt simulate`` file): its NMPC controller (``controller.type:
  nmpc``, plant and target of the scenario), the wheel allocator of its reaction wheels
  (control period ``1 / controller.rate_hz``) and its MEKF (when the navigation uses one);
* an estimation scenario (``attopt estimate`` file): its MEKF;
* an NMPC controller file (``horizon``/``weights``/``solver`` keys, ``docs/nmpc-schema.md``):
  that NMPC on the plant and target of ``plant_file`` (a slew problem with spacecraft,
  actuators and a final attitude), or on benchmark B2's plant and target when none is given;
* a slew problem file: the wheel allocator of its reaction wheels.

:func:`generate_flight_code` writes the folder atomically (:func:`attopt.io.atomic_output_dir`),
builds the driver for the host in double and float with the strict flags, runs it, builds and
reports the Cortex-M7 image and runs it under ``qemu-arm`` when the tools are installed
(``apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-user``), and writes
``report.json``.
"""
from __future__ import annotations

import shutil
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from attopt.errors import SpecError

__all__ = ["components_from_file", "generate_flight_code", "FlightCodeReport"]


def _wheels(actuators):
    from attopt.actuators.wheels import WheelArraySpec
    for a in actuators or ():
        spec = getattr(a, "spec", a)
        if isinstance(spec, WheelArraySpec):
            return spec
    return None


def components_from_file(path, *, plant_file=None) -> dict:
    """``{"mekf": MEKFConfig|None, "allocator": WheelAllocator|None, "nmpc": NMPC|None,
    "x0": initial state|None, "name": str, "kind": str}`` for the file (module docstring)."""
    from attopt.mpc.allocation import WheelAllocator
    from attopt.problem.yaml_io import read_yaml
    path = Path(path)
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise SpecError("expected a mapping at the top of the file", source=str(path))
    out = {"mekf": None, "allocator": None, "nmpc": None, "x0": None,
           "name": str(data.get("name", path.stem)), "kind": ""}
    if "horizon" in data or ("weights" in data and "solver" in data):
        from attopt.mpc.nmpc import NMPC, AttitudeReference, NMPCSpec
        spec = NMPCSpec.from_yaml(path)
        if plant_file is None:
            from attopt.mpc.nmpc.b2 import b2_plant, b2_target
            plant, target = b2_plant(), b2_target()
            out["kind"] = "NMPC controller file on the B2 plant (attopt.mpc.nmpc.b2)"
        else:
            from attopt.problem.loader import load_problem
            prob = load_problem(plant_file)
            plant = prob.plant
            target = prob.final.attitude.q_BN
            wheels = _wheels(prob.actuators)
            if wheels is not None:
                out["allocator"] = WheelAllocator(wheels, dt_s=spec.dt_s)
            out["kind"] = f"NMPC controller file on the plant of {plant_file}"
        out["nmpc"] = NMPC(plant, spec, AttitudeReference(target))
        return out
    if "controller" in data or "attitude" in data or "estimator" in data:
        from attopt.scenario.loader import Scenario, load_any_scenario
        sc = load_any_scenario(path)
        out["name"] = sc.name
        if isinstance(sc, Scenario):
            out["mekf"] = sc.mekf
            out["kind"] = "estimation scenario"
            return out
        c = sc.model.controller
        out["mekf"] = sc.mekf
        out["x0"] = np.asarray(sc.x0, float)
        wheels = _wheels(sc.problem.actuators)
        if wheels is not None:
            out["allocator"] = WheelAllocator(wheels, dt_s=1.0 / c.rate_hz)
        if c.type == "nmpc":
            from attopt.mpc.nmpc import NMPC, AttitudeReference, NMPCSpec
            if sc.model.manoeuvre.type not in ("hold", "slew"):
                raise SpecError("the generated NMPC step regulates to a fixed attitude "
                                "(manoeuvre hold or slew)", field="manoeuvre.type",
                                source=str(path))
            spec = NMPCSpec.from_dict(c.nmpc, str(path))
            out["nmpc"] = NMPC(sc.plant, spec, AttitudeReference(sc.problem.final.attitude.q_BN))
        out["kind"] = f"closed-loop scenario ({c.type} controller)"
        return out
    if "actuators" in data:
        from attopt.problem.loader import load_problem
        prob = load_problem(path)
        wheels = _wheels(prob.actuators)
        if wheels is None:
            raise SpecError("no reaction wheels in the problem: nothing to generate",
                            field="actuators", source=str(path))
        out["allocator"] = WheelAllocator(wheels)
        out["name"] = prob.name
        out["kind"] = "slew problem (wheel allocator)"
        return out
    raise SpecError("not a scenario, NMPC controller or problem file: expected 'controller', "
                    "'estimator', 'horizon' or 'actuators'", source=str(path))


@dataclass
class FlightCodeReport:
    """What :func:`generate_flight_code` did and measured (also saved as ``report.json``)."""

    out_dir: Path
    components: tuple
    files: tuple
    host: dict = field(default_factory=dict)
    cortex_m7: dict | None = None
    qemu: dict | None = None
    mps2: dict | None = None
    skipped: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"out_dir": str(self.out_dir), "components": list(self.components),
                "files": list(self.files), "host": self.host, "cortex_m7": self.cortex_m7,
                "qemu": self.qemu, "mps2_an500": self.mps2, "skipped": self.skipped}

    def lines(self) -> list:
        out = [f"components: {', '.join(self.components)}; {len(self.files)} files"]
        for k, v in self.host.items():
            out.append(f"host {k}: {v}")
        if self.cortex_m7:
            m = self.cortex_m7
            out.append(f"Cortex-M7: flight code flash {m['flash_bytes']} B, RAM {m['ram_bytes']}"
                       f" B, worst stack {m['worst_stack_bytes']} B "
                       f"({' -> '.join(m['worst_chain'])})")
        if self.qemu:
            out.append(f"qemu-arm: {self.qemu['summary']}")
        if self.mps2:
            c = self.mps2["comparison"]
            line = (f"mps2-an500 (Cortex-M7 model): {c['identical_lines']}/{c['lines']} records "
                    f"bit-identical to x86-64")
            if "nmpc_step_instructions" in self.mps2:
                n = self.mps2["nmpc_step_instructions"]
                line += (f"; NMPC step {n['median']:,.0f} instructions median, {n['max']:,} max")
            if "alloc_instructions" in self.mps2:
                line += f"; allocator {self.mps2['alloc_instructions']['mean']:,} mean"
            out.append(line)
        out += [f"skipped: {s}" for s in self.skipped]
        return out


def _compare(x86: str, arm: str) -> dict:
    """Compare two driver outputs record by record: bit-identical lines, and the largest
    relative difference of the numbers elsewhere (transcendental functions of two libms may
    differ in the last bit)."""
    import struct
    a, b = x86.splitlines(), arm.splitlines()
    same = sum(x == y for x, y in zip(a, b))
    worst = 0.0
    differing = set()
    for x, y in zip(a, b):
        if x == y:
            continue
        differing.add(x.split()[0])
        for hx, hy in zip(x.split()[1:], y.split()[1:]):
            try:
                fx = struct.unpack(">d", bytes.fromhex(hx.zfill(16)))[0] if len(hx) == 16 else \
                    struct.unpack(">f", bytes.fromhex(hx))[0]
                fy = struct.unpack(">d", bytes.fromhex(hy.zfill(16)))[0] if len(hy) == 16 else \
                    struct.unpack(">f", bytes.fromhex(hy))[0]
            except ValueError:
                worst = float("inf")
                continue
            scale = max(abs(fx), abs(fy), 1e-300)
            worst = max(worst, abs(fx - fy) / scale)
    return {"lines": len(a), "identical_lines": same, "same_length": len(a) == len(b),
            "differing_records": sorted(differing), "max_relative_difference": worst}


def generate_flight_code(source, out_dir, *, plant_file=None, force: bool = False,
                         build: bool = True, cross: bool | None = None,
                         qemu: bool | None = None) -> FlightCodeReport:
    """Write and verify the flight code of ``source`` into ``out_dir`` (module docstring).

    ``cross`` / ``qemu``: None = when the tools are installed, True = required (error if
    missing), False = skip. Returns the :class:`FlightCodeReport`.
    """
    from attopt.codegen.emit import (CROSS_INSTALL_COMMAND, arm_tools, build_cortex_m7,
                                     build_host, build_m7_machine, emit, run_qemu,
                                     run_qemu_system)
    from attopt.io import atomic_output_dir, write_json
    from attopt.codegen import CodegenError
    comps = components_from_file(source, plant_file=plant_file)
    if comps["mekf"] is None and comps["allocator"] is None and comps["nmpc"] is None:
        raise SpecError("nothing to generate in this file (no NMPC, wheels or MEKF)",
                        source=str(source))
    tools = arm_tools()
    have_cross = tools["arm-none-eabi-gcc"] is not None and tools["arm-none-eabi-size"] is not None
    have_qemu = tools["qemu-arm"] is not None
    if cross and not have_cross:
        raise CodegenError(f"arm-none-eabi-gcc is not installed ({CROSS_INSTALL_COMMAND})")
    if qemu and not have_qemu:
        raise CodegenError(f"qemu-arm is not installed ({CROSS_INSTALL_COMMAND})")
    do_cross = build and (have_cross if cross is None else cross)
    do_qemu = do_cross and (have_qemu if qemu is None else qemu)
    with atomic_output_dir(out_dir, force=force) as tmp:
        pkg = emit(tmp, mekf=comps["mekf"], allocator=comps["allocator"], nmpc=None,
                   extra=_nmpc_extra(comps), title=f"{comps['name']}: {comps['kind']}")
        rep = FlightCodeReport(Path(out_dir), pkg.components,
                               tuple(sorted(p.name for p in tmp.iterdir())))
        if build:
            outs = {}
            for f32 in (False, True):
                t0 = time.perf_counter()
                exe = build_host(pkg, float32=f32)
                res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600)
                outs[f32] = res.stdout
                last = res.stdout.strip().splitlines()[-1] if res.stdout.strip() else ""
                rep.host["float" if f32 else "double"] = (
                    f"built with -std=c99 -Wall -Wextra -Werror -pedantic, driver exit "
                    f"{res.returncode} ({last}), {time.perf_counter() - t0:.1f} s")
                if res.returncode != 0:
                    raise CodegenError(f"the host driver failed: {res.stdout[-500:]}"
                                       f"{res.stderr[-500:]}")
            (tmp / "driver_output_x86_64.txt").write_text(outs[False])
        else:
            rep.skipped.append("builds (--no-build)")
        if do_cross:
            m7 = build_cortex_m7(pkg)
            rep.cortex_m7 = {"flash_bytes": m7.flash, "ram_bytes": m7.ram,
                             "image_flash_bytes": m7.image_flash,
                             "image_ram_bytes": m7.image_ram,
                             "worst_stack_bytes": m7.worst_stack,
                             "worst_chain": list(m7.worst_chain), "frames": m7.frames,
                             "flags": "-mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -O2"}
            if do_qemu:
                arm = run_qemu(m7)
                (tmp / "driver_output_cortex_m7_qemu.txt").write_text(arm)
                cmp = _compare(outs[False], arm)
                cmp["summary"] = (f"{cmp['identical_lines']}/{cmp['lines']} driver records "
                                  f"bit-identical to x86-64; max relative difference "
                                  f"{cmp['max_relative_difference']:.3g}"
                                  + (f" in {', '.join(cmp['differing_records'])}"
                                     if cmp["differing_records"] else ""))
                rep.qemu = cmp
            else:
                rep.skipped.append(f"qemu-arm run (not installed: {CROSS_INSTALL_COMMAND})"
                                   if not have_qemu else "qemu-arm run")
            if shutil.which("qemu-system-arm") and build:
                out = run_qemu_system(build_m7_machine(pkg))
                counts = [int(ln.split()[1]) for ln in out.splitlines()
                          if ln.startswith("nmpc_count")]
                plain = "\n".join(ln for ln in out.splitlines()
                                  if not ln.startswith(("nmpc_count", "alloc_count"))) + "\n"
                cmp = _compare(outs[False], plain)
                alloc = [int(v) for ln in out.splitlines() if ln.startswith("alloc_count")
                         for v in ln.split()[1:]]
                rep.mps2 = {"machine": "qemu-system-arm -M mps2-an500 (Cortex-M7), -icount "
                                       "shift=0", "comparison": cmp}
                if counts:
                    rep.mps2["nmpc_step_instructions"] = {
                        "median": float(np.median(counts)), "p99": float(np.percentile(counts, 99)),
                        "max": int(max(counts))}
                if alloc:
                    rep.mps2["alloc_instructions"] = {"mean": alloc[0], "max": alloc[1]}
            else:
                rep.skipped.append("mps2-an500 run (qemu-system-arm not installed: apt-get "
                                   "install -y qemu-system-arm)")
        elif build:
            rep.skipped.append(f"Cortex-M7 build (arm-none-eabi-gcc not installed: "
                               f"{CROSS_INSTALL_COMMAND})" if not have_cross else
                               "Cortex-M7 build")
        write_json(tmp / "report.json", rep.as_dict())
    return rep


def _nmpc_extra(comps):
    if comps["nmpc"] is None:
        return ()
    from attopt.codegen.nmpc_c import nmpc_component
    return (nmpc_component(comps["nmpc"], x0=comps["x0"]),)

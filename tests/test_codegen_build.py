"""The generated flight-code folder: strict C99 builds, sanitizers, build files, Cortex-M7
report, QEMU run equal to x86-64, and the ``attopt codegen`` command."""
import shutil
import subprocess

import numpy as np
import pytest

from attopt.mpc.nmpc.compiled import have_compiler

from attopt.actuators import WheelArraySpec
from attopt.estimation.mekf import MEKFConfig
from attopt.mpc.allocation import WheelAllocator

HAVE_CC = have_compiler()
INSTALL = "apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-user"
pytestmark = pytest.mark.skipif(not HAVE_CC, reason="no C compiler (apt-get install gcc)")
needs_arm = pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                               reason=f"no arm-none-eabi-gcc ({INSTALL})")
needs_qemu = pytest.mark.skipif(shutil.which("qemu-arm") is None or
                                shutil.which("arm-none-eabi-gcc") is None,
                                reason=f"no qemu-arm / arm-none-eabi-gcc ({INSTALL})")

SPEC = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.01, max_torque_Nm=0.1, max_momentum_Nms=2.0)


@pytest.fixture(scope="module")
def small_pkg(tmp_path_factory):
    from attopt.codegen.emit import emit
    return emit(tmp_path_factory.mktemp("flight"), mekf=MEKFConfig(1e-5, 1e-8),
                allocator=WheelAllocator(SPEC, dt_s=0.5))


@pytest.fixture(scope="module")
def nmpc_pkg(tmp_path_factory):
    from attopt.codegen.emit import emit
    from attopt.mpc.nmpc import NMPC, AttitudeReference
    from attopt.mpc.nmpc.b2 import b2_plant, b2_spec, b2_target
    ctrl = NMPC(b2_plant(), b2_spec(), AttitudeReference(b2_target()))
    return emit(tmp_path_factory.mktemp("nmpc"), nmpc=ctrl)


def _run(exe):
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600)
    return res.returncode, res.stdout, res.stderr


def test_folder_contents_static_memory_only(small_pkg):
    names = {p.name for p in small_pkg.out_dir.iterdir()}
    assert {"attopt_flight.h", "attopt_flight_data.c", "Makefile", "CMakeLists.txt", "driver.c",
            "aqp.c", "mekf.c", "alloc.c"} <= names
    for src in small_pkg.out_dir.glob("*.[ch]"):
        text = src.read_text()
        for word in ("malloc(", "calloc(", "realloc(", "free("):
            assert word not in text, f"{word} in {src.name}"
    hdr = (small_pkg.out_dir / "attopt_flight.h").read_text()
    assert "#define ATTOPT_ALLOC_N_WHEELS 4" in hdr and "N m s" in hdr and "rad/s" in hdr


@pytest.mark.parametrize("float32", [False, True])
def test_strict_builds_run_clean(small_pkg, float32):
    from attopt.codegen.emit import build_host
    rc, out, err = _run(build_host(small_pkg, float32=float32))   # -Werror: no warning at all
    assert rc == 0 and out.strip().endswith("end 0"), err


def test_sanitizers_clean_over_stream_and_fuzz(small_pkg):
    """ASan + UBSan (abort on the first finding) over the driver's stream and its fuzz of NaN,
    inf, huge and denormal inputs."""
    from attopt.codegen.emit import build_host
    rc, out, err = _run(build_host(small_pkg, sanitize=True, optimize="-O1"))
    assert rc == 0 and "runtime error" not in err and "AddressSanitizer" not in err, err[-2000:]


@pytest.mark.slow
def test_nmpc_b2_loop_under_sanitizers(nmpc_pkg):
    """The NMPC's B2 closed loop (120 steps) and a fuzz of bad states, under ASan + UBSan."""
    from attopt.codegen.emit import build_host
    rc, out, err = _run(build_host(nmpc_pkg, sanitize=True, optimize="-O1"))
    assert rc == 0 and "runtime error" not in err and "AddressSanitizer" not in err, err[-2000:]
    lines = out.splitlines()
    assert sum(ln.startswith("nmpc_status 0") for ln in lines) == 120
    fuzz = [int(ln.split()[1]) for ln in lines if ln.startswith("nmpc_fuzz")]
    # NaN/inf states and non-unit quaternions: NMPC_BAD_STATE (3); finite huge or denormal
    # states are flown (solved, or a failed QP and the fallback); every u finite ("end 0")
    assert len(fuzz) == 12 and fuzz[:4] == [3] * 4 and fuzz[6:] == [3] * 6
    assert lines[-1] == "end 0"


def test_makefile_and_cmake_build(small_pkg, tmp_path):
    if shutil.which("make"):
        res = subprocess.run(["make", "-s", "all", "lib"], cwd=small_pkg.out_dir,
                             capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        assert (small_pkg.out_dir / "libattopt_flight.a").exists()
    if shutil.which("cmake"):
        b = tmp_path / "build"
        res = subprocess.run(["cmake", "-S", str(small_pkg.out_dir), "-B", str(b)],
                             capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        res = subprocess.run(["cmake", "--build", str(b)], capture_output=True, text=True)
        assert res.returncode == 0, res.stdout + res.stderr
        rc, out, _ = _run(b / "attopt_driver")
        assert rc == 0 and out.strip().endswith("end 0")


@needs_arm
def test_cortex_m7_report(small_pkg):
    from attopt.codegen.emit import build_cortex_m7
    rep = build_cortex_m7(small_pkg)
    assert 1000 < rep.flash < 200_000 and 0 < rep.ram < 100_000
    assert rep.worst_stack >= max(rep.frames.values()) > 0
    assert rep.worst_chain[0] in {"mekf_update_vector", "mekf_update_quaternion",
                                  "mekf_propagate", "alloc_wheels", "alloc_wheel_limits",
                                  "aqp_solve", "aqp_default_settings"}


@needs_qemu
def test_qemu_run_equals_x86(small_pkg):
    """The Cortex-M7 image under qemu-arm prints the allocator's results bit for bit as on
    x86-64 (-std=c99: no FMA contraction); the MEKF's differ at most by the last bits that
    newlib's and glibc's sin/cos/atan2 may round differently."""
    from attopt.codegen.emit import build_cortex_m7, build_host, run_qemu
    from attopt.codegen.flight import _compare
    _, x86, _ = _run(build_host(small_pkg))
    arm = run_qemu(build_cortex_m7(small_pkg))
    cmp = _compare(x86, arm)
    assert cmp["same_length"] and arm.strip().endswith("end 0")
    assert not any(r.startswith("alloc") for r in cmp["differing_records"])
    assert cmp["max_relative_difference"] < 1e-12


def test_worst_stack_refuses_recursion():
    from attopt.codegen import CodegenError
    from attopt.codegen.emit import _worst_stack
    assert _worst_stack({"a": 8, "b": 16, "c": 4}, {"a": {"b", "c"}, "b": {"c"}}, ["a"]) == \
        (28, ("a", "b", "c"))
    with pytest.raises(CodegenError, match="recursion"):
        _worst_stack({"a": 8, "b": 8}, {"a": {"b"}, "b": {"a"}}, ["a"])


def test_cli_codegen_estimation_scenario(tmp_path, monkeypatch, capsys):
    """`attopt codegen` on an estimation scenario writes the MEKF folder to --out only."""
    from pathlib import Path

    from attopt.cli import main
    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out" / "leo"
    rc = main(["codegen", str(root / "problems" / "estimation_leo_slew.yaml"), "--out",
               str(out), "--no-cross"])
    assert rc == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert (out / "mekf.c").exists() and (out / "report.json").exists()
    assert "components: mekf" in capsys.readouterr().out
    # refused: the folder is not empty now; a missing file
    assert main(["codegen", str(root / "problems" / "estimation_leo_slew.yaml"), "--out",
                 str(out)]) == 2
    assert main(["codegen", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "x")]) == 2


def test_float_driver_close_to_double(small_pkg):
    """Float build of the same stream: allocations within 1e-6 N m of the double build."""
    import struct

    from attopt.codegen.emit import build_host
    _, d, _ = _run(build_host(small_pkg))
    _, f, _ = _run(build_host(small_pkg, float32=True))

    def nums(text, tag, width):
        out = []
        for ln in text.splitlines():
            if ln.startswith(tag):
                out.append([struct.unpack(">d" if width == 16 else ">f", bytes.fromhex(h))[0]
                            for h in ln.split()[1:]])
        return np.array(out)

    ud, uf = nums(d, "alloc_u", 16), nums(f, "alloc_u", 8)
    assert ud.shape == uf.shape and np.max(np.abs(ud - uf)) < 1e-6


def test_cli_codegen_closed_loop_nmpc_scenario_sources(tmp_path, capsys):
    """A closed-loop NMPC scenario gives all three components; the header carries the sizes
    and the layout (sources only: the builds are covered above)."""
    from pathlib import Path

    from attopt.cli import main
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "sim"
    assert main(["codegen", str(root / "problems" / "sim_rw_slew_nmpc.yaml"), "--out", str(out),
                 "--no-build"]) == 0
    assert "components: mekf, alloc, nmpc" in capsys.readouterr().out
    prob = (out / "nmpc_problem.h").read_text()
    for macro in ("#define NMPC_N 20", "#define NMPC_NX 11", "#define NMPC_NU 4",
                  "#define NMPC_NROW 80"):
        assert macro in prob
    hdr = (out / "attopt_flight.h").read_text()
    assert "'q_BN', 'omega_B', 'h_w'" in hdr and "scalar last" in hdr


@pytest.mark.skipif(shutil.which("qemu-system-arm") is None or
                    shutil.which("arm-none-eabi-gcc") is None,
                    reason="no qemu-system-arm / arm-none-eabi-gcc (apt-get install -y "
                           "qemu-system-arm gcc-arm-none-eabi libnewlib-arm-none-eabi)")
def test_mps2_an500_cortex_m7_machine_run(small_pkg):
    """The bare-metal image on QEMU's Cortex-M7 machine model (mps2-an500): the allocator's
    records bit-identical to x86-64, per-call instruction counts reported."""
    from attopt.codegen.emit import build_host, build_m7_machine, run_qemu_system
    from attopt.codegen.flight import _compare
    out = run_qemu_system(build_m7_machine(small_pkg))
    plain = "\n".join(ln for ln in out.splitlines() if not ln.startswith("alloc_count")) + "\n"
    _, x86, _ = _run(build_host(small_pkg))
    cmp = _compare(x86, plain)
    assert cmp["same_length"] and plain.strip().endswith("end 0")
    assert not any(r.startswith("alloc") for r in cmp["differing_records"])
    mean, mx = (int(v) for v in next(ln for ln in out.splitlines()
                                     if ln.startswith("alloc_count")).split()[1:])
    assert 0 < mean <= mx

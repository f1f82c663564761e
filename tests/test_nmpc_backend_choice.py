"""The default QP backend (``qp_backend: auto``): the generated C engine where a C compiler is
found, DAQP otherwise; a C build that fails under ``auto`` says so and uses DAQP, an explicit
``c`` raises; a C engine leaves no files behind."""
import dataclasses
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

import attopt.mpc.nmpc.compiled as compiled_mod
from attopt.errors import SpecError
from attopt.mpc.nmpc import NMPC, AttitudeReference, NMPCSolver, NMPCSpec, QPBackend
from attopt.mpc.nmpc.b2 import b2_plant, b2_spec, b2_target
from attopt.mpc.nmpc.qp import DenseEngine, resolve_backend

needs_cc = pytest.mark.skipif(not compiled_mod.have_compiler(),
                              reason="no C compiler (apt-get install gcc)")


def _ctl(**changes):
    return NMPC(b2_plant(), b2_spec(horizon_intervals=6, **changes),
                AttitudeReference(b2_target()))


def test_default_is_auto():
    assert NMPCSpec().qp_backend is QPBackend.AUTO
    assert b2_spec().qp_backend is QPBackend.AUTO


@needs_cc
def test_auto_is_c_with_a_compiler_for_rti_and_gauss_newton():
    from attopt.codegen.nmpc_backend import CEngine
    for solver in (NMPCSolver.RTI, NMPCSolver.SQP_GAUSS_NEWTON):
        ctl = _ctl(solver=solver)
        assert ctl.qp_backend is QPBackend.C and isinstance(ctl.backend, CEngine)
        r = ctl.step(0.0, np.r_[0, 0, 0, 1.0, np.zeros(7)])
        assert r.ok and np.max(np.abs(r.u)) == pytest.approx(0.1)  # saturated at the start
    assert _ctl(solver=NMPCSolver.IPOPT).qp_backend is None


def test_auto_is_daqp_without_a_compiler_or_when_not_compiled(monkeypatch):
    ctl = _ctl(compiled=False)
    assert ctl.qp_backend is QPBackend.DAQP and isinstance(ctl.backend, DenseEngine)
    monkeypatch.setattr(compiled_mod, "find_compiler", lambda: None)
    assert resolve_backend(b2_spec()) is QPBackend.DAQP
    ctl = _ctl()
    assert ctl.qp_backend is QPBackend.DAQP and isinstance(ctl.backend, DenseEngine)
    assert ctl.step(0.0, np.r_[0, 0, 0, 1.0, np.zeros(7)]).ok


@needs_cc
def test_failing_c_build_warns_under_auto_and_raises_when_asked_for(monkeypatch, tmp_path):
    """A compiler that fails (``$CC`` = ``false``): auto warns with the reason and flies on
    DAQP; an explicit ``c`` is an error."""
    from attopt.codegen import CodegenError
    false = shutil.which("false")
    if false is None:
        pytest.skip("no 'false' program to stand for a failing compiler")
    monkeypatch.setenv("CC", false)
    monkeypatch.setenv("ATTOPT_CACHE", str(tmp_path))  # no compiled model from the cache
    with pytest.warns(RuntimeWarning, match="C engine could not be built"):
        ctl = _ctl()
    assert ctl.qp_backend is QPBackend.DAQP
    assert ctl.step(0.0, np.r_[0, 0, 0, 1.0, np.zeros(7)]).ok
    with pytest.raises(CodegenError):
        _ctl(qp_backend=QPBackend.C)


@needs_cc
def test_c_engines_leave_no_temporary_folders():
    tmp = Path(tempfile.gettempdir())
    before = set(tmp.glob("attopt_nmpc_*"))
    ctls = [_ctl(qp_backend=QPBackend.C) for _ in range(3)]
    assert set(tmp.glob("attopt_nmpc_*")) == before
    x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    u = [c.step(0.0, x).u for c in ctls]  # each loaded copy has its own state and works
    np.testing.assert_array_equal(u[0], u[1])
    np.testing.assert_array_equal(u[0], u[2])


def test_yaml_takes_auto_and_c_and_names_a_bad_backend():
    base = {"horizon": {"intervals": 6, "dt_s": 0.5}}
    for name, want in (("auto", QPBackend.AUTO), ("c", QPBackend.C), ("daqp", QPBackend.DAQP)):
        spec = NMPCSpec.from_dict({**base, "solver": {"type": "rti", "qp_backend": name}})
        assert spec.qp_backend is want
    with pytest.raises(SpecError, match="qp_backend"):
        NMPCSpec.from_dict({**base, "solver": {"type": "rti", "qp_backend": "acados"}})
    with pytest.raises(SpecError, match="qp_backend"):
        dataclasses.replace(b2_spec(), qp_backend="fast")


def test_yaml_takes_sqpmethod_gauss_newton():
    spec = NMPCSpec.from_dict({"solver": {"type": "sqpmethod_gauss_newton"}})
    assert spec.solver is NMPCSolver.SQPMETHOD_GAUSS_NEWTON

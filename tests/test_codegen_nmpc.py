"""The generated C RTI step equals the Python NMPC (issue 7's maths, rti.py docstring)."""
import numpy as np
import pytest

from attopt.dynamics.integrators import rk4_step_function
from attopt.errors import NonFiniteError, SpecError
from attopt.mpc.nmpc import NMPC, AttitudeReference, Fallback, QPBackend, StepStatus
from attopt.mpc.nmpc.compiled import have_compiler
from attopt.mpc.nmpc.b2 import B2_PLANT_SUBSTEPS, B2_STEPS, b2_plant, b2_spec, b2_target

pytestmark = pytest.mark.skipif(not have_compiler(),
                                reason="no C compiler (apt-get install gcc)")


@pytest.fixture(scope="module")
def b2():
    plant = b2_plant()
    truth = rk4_step_function(plant.ode, substeps=B2_PLANT_SUBSTEPS)
    return plant, truth


def _loop(ctrl_steps, truth, n, x0):
    """Fly the controllers side by side (each its own truth state); returns inputs and states."""
    xs = [x0.copy() for _ in ctrl_steps]
    U = np.zeros((len(ctrl_steps), n, 4))
    X = np.zeros((len(ctrl_steps), n + 1, 11))
    for c in range(len(ctrl_steps)):
        X[c, 0] = x0
    for k in range(n):
        t = 0.5 * k
        for c, stepf in enumerate(ctrl_steps):
            u = stepf(t, xs[c])
            U[c, k] = u
            xs[c] = np.asarray(truth(xs[c], u, t, 0.5)).ravel()
            X[c, k + 1] = xs[c]
    return U, X


def test_b2_closed_loop_c_backend_and_c_step_equal_python(b2):
    """B2, 120 steps: Python NMPC (DAQP), the same NMPC with backend='c', and the full C step
    (controller logic in C too) give the same inputs to 1e-9."""
    from attopt.codegen.nmpc_backend import CController
    plant, truth = b2
    ref = AttitudeReference(b2_target())
    py = NMPC(plant, b2_spec(qp_backend=QPBackend.DAQP), ref)
    cb = NMPC(plant, b2_spec(), ref, backend="c")
    assert py.qp_backend is QPBackend.DAQP and cb.qp_backend is QPBackend.C
    cc = CController(py)
    statuses = []

    def c_step(t, x):
        u, info = cc.step(t, x)
        statuses.append(info["status"])
        return u

    x0 = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    U, X = _loop([lambda t, x: py.step(t, x).u, lambda t, x: cb.step(t, x).u, c_step],
                 truth, B2_STEPS, x0)
    d1, d2 = np.abs(U[1] - U[0]), np.abs(U[2] - U[0])
    assert d1.max() <= 1e-9, (d1.max(), np.unravel_index(d1.argmax(), d1.shape))
    assert d2.max() <= 1e-9, (d2.max(), np.unravel_index(d2.argmax(), d2.shape))
    assert np.max(np.abs(X[2] - X[0])) <= 1e-9
    assert set(statuses) == {"solved"} and py.n_fallbacks == cb.n_fallbacks == 0
    # the loop did the manoeuvre (60 deg in ~20 s) and the inputs saturated at the start
    qe = X[0, -1, :4] @ b2_target()
    assert 2 * np.degrees(np.arccos(min(1.0, abs(qe)))) < 0.1
    assert np.max(np.abs(U[0, :5])) == pytest.approx(0.1)


def test_c_step_fallbacks_equal_python_logic(b2):
    """Failures forced in mid-flight (states whose rate overflows the model, so the
    linearisation is non-finite) and a QP cap that fails the first step: the C controller's
    shifted-plan / safe-law / recovery sequence equals the Python controller's."""
    from attopt.codegen.nmpc_backend import CController
    plant, truth = b2
    for cap, bad_steps in ((1000, (8, 9, 10, 11, 12, 13, 14)), (5, ())):
        py = NMPC(plant, b2_spec(qp_max_iterations=cap), AttitudeReference(b2_target()),
                  backend="c")
        cc = CController(py)
        x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
        seq_py, seq_c = [], []
        for k in range(20):
            xin = x.copy()
            if k in bad_steps:
                xin[4] = 1e200
            r = py.step(0.5 * k, xin)
            u, info = cc.step(0.5 * k, xin)
            seq_py.append((r.status.value, r.fallback.value))
            seq_c.append((info["status"], info["fallback"]))
            assert np.max(np.abs(u - r.u)) <= 1e-9
            assert np.all(np.abs(u) <= 0.1 + 1e-15)
            x = np.asarray(truth(x, r.u, 0.5 * k, 0.5)).ravel()
        assert seq_py == seq_c
        assert info["n_fallbacks"] == py.n_fallbacks and info["n_shifted"] == py.n_shifted
        if bad_steps:   # 5 shifted-plan steps, then the safe law, then the NMPC again (the
            fbs = [f for _, f in seq_py]   # step after the last bad state is prepared at it)
            assert fbs[:8] == ["none"] * 8 and fbs[8:13] == ["shifted_plan"] * 5
            assert fbs[13:16] == ["safe_law"] * 3 and fbs[16:] == ["none"] * 4
        else:
            assert {s for s, _ in seq_py} == {"qp_failed"}


def test_c_step_refuses_bad_states_with_a_finite_zero_command(b2):
    from attopt.codegen.nmpc_backend import CController
    plant, _ = b2
    py = NMPC(plant, b2_spec(), AttitudeReference(b2_target()))
    cc = CController(py)
    good = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    for bad in (np.r_[np.nan, good[1:]], np.r_[good[:5], np.inf, good[6:]],
                np.r_[0, 0, 0, 1.2, np.zeros(7)]):
        u, info = cc.step(0.0, bad)
        assert info["status"] == "bad_state" and np.all(u == 0)
        with pytest.raises((SpecError, NonFiniteError)):
            py.step(0.0, bad)
    u, info = cc.step(0.0, good)                 # the controller state was left untouched
    assert info["status"] == "solved" and info["n_steps"] == 1


def test_nonfinite_model_falls_back_like_python(b2):
    """A state whose rate overflows the RK4 (non-finite linearisation): NONFINITE and the safe
    law in both, inputs within the box."""
    from attopt.codegen.nmpc_backend import CController
    plant, _ = b2
    py = NMPC(plant, b2_spec(), AttitudeReference(b2_target()), backend="c")
    cc = CController(py)
    x = np.r_[0, 0, 0, 1.0, 1e200, 0, 0, np.zeros(4)]
    r = py.step(0.0, x)
    u, info = cc.step(0.0, x)
    assert r.status is StepStatus.NONFINITE and r.fallback is Fallback.SAFE_LAW
    assert info["status"] == "nonfinite" and info["fallback"] == "safe_law"
    np.testing.assert_allclose(u, r.u, atol=1e-12)
    assert np.all(np.abs(u) <= 0.1)


def test_float_build_b2_loop_within_stated_tolerance(b2):
    """The single-precision build of the C preparation/feedback flies B2 within 1e-5 N m of the
    double controller (seen: 7e-7) and ends on target."""
    from attopt.codegen.nmpc_backend import CEngine
    from attopt.mpc.nmpc.formulation import build_formulation
    plant, truth = b2
    spec, ref = b2_spec(), AttitudeReference(b2_target())
    py = NMPC(plant, b2_spec(qp_backend=QPBackend.DAQP), ref)
    fl = NMPC(plant, spec, ref, backend=CEngine(build_formulation(plant, spec), spec,
                                                 float32=True))
    U, X = _loop([lambda t, x: py.step(t, x).u, lambda t, x: fl.step(t, x).u], truth,
                 B2_STEPS, np.r_[0, 0, 0, 1.0, np.zeros(7)])
    assert np.max(np.abs(U[1] - U[0])) <= 1e-5
    assert fl.n_fallbacks == 0
    assert 2 * np.degrees(np.arccos(min(1.0, abs(X[1, -1, :4] @ b2_target())))) < 1e-3


def test_rate_limit_and_keep_out_rows_c_backend_equal_python(b2):
    """The condensing's general paths: a body-rate limit (node rows on omega, whose G rows are
    closed under A only by all 11 states) and a keep-out cone (soft rows, slack variables in the
    QP). 40 steps of B2 with both: backend='c' equals the Python NMPC (DAQP) to 1e-9, and the
    rate limit binds (so the rows are not idle)."""
    import dataclasses

    import attopt.codegen.nmpc_backend  # noqa: F401  (registers backend "c")
    from attopt.codegen.nmpc_c import nmpc_sources
    from attopt.mpc.nmpc import KeepOutCone
    plant, truth = b2
    wmax = 0.03
    cone = KeepOutCone([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], np.deg2rad(20.0), name="side")
    spec = dataclasses.replace(b2_spec(), max_rate_rad_s=wmax, keep_out=(cone,))
    ref = AttitudeReference(b2_target())
    py = NMPC(plant, dataclasses.replace(spec, qp_backend=QPBackend.DAQP), ref)
    cb = NMPC(plant, spec, ref, backend="c")
    hdr = nmpc_sources(py.formulation, spec=spec)["nmpc_problem.h"]
    assert "#define NMPC_NGS 11" in hdr and "#define NMPC_NS 1" in hdr
    x0 = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    U, X = _loop([lambda t, x: py.step(t, x).u, lambda t, x: cb.step(t, x).u], truth, 40, x0)
    d = np.abs(U[1] - U[0])
    assert d.max() <= 1e-9, (d.max(), np.unravel_index(d.argmax(), d.shape))
    assert np.max(np.abs(X[1] - X[0])) <= 1e-9
    assert py.n_fallbacks == cb.n_fallbacks == 0
    assert np.max(np.abs(X[0, :, 4:7])) == pytest.approx(wmax, rel=0.05)

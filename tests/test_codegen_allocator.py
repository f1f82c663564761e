"""The C wheel allocator (``attopt/codegen/csrc/alloc.c``) equals the Python WheelAllocator."""

import numpy as np
import pytest

from attopt.mpc.nmpc.compiled import have_compiler

from attopt.actuators import WheelArraySpec
from attopt.mpc.allocation import WheelAllocator

pytestmark = pytest.mark.skipif(not have_compiler(),
                                reason="no C compiler (apt-get install gcc)")

SPEC = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.01, max_torque_Nm=0.1, max_momentum_Nms=2.0)


@pytest.mark.parametrize("dt_s", [None, 0.5])
def test_b3_commands_equal_python(dt_s):
    """B3 commands (|T_j| <= 0.25 N m, some beyond reach), half with momentum/speed limits."""
    from attopt.codegen.allocator import AllocStatus, CWheelAllocator
    al = WheelAllocator(SPEC, dt_s=dt_s)
    c = CWheelAllocator(al)
    rng = np.random.default_rng(3)
    kinds = set()
    for i in range(1500):
        T = rng.uniform(-0.25, 0.25, 3)
        h = rng.uniform(-2.1, 2.1, 4) if i % 2 else None
        w = rng.normal(scale=0.05, size=3) if i % 2 else None
        r = al.allocate(T, h, w)
        u, a, info = c.allocate(T, h, w)
        lo, hi = al.limits(h, w)
        assert np.all(u >= lo) and np.all(u <= hi)
        assert info["feasible"] == r.feasible
        # exact QP both ways; the least-error path carries a 1e-9 effort regulariser
        tol = 5e-9 if info["status"] & AllocStatus.LEAST_ERROR else 1e-9
        np.testing.assert_allclose(u, r.u, atol=tol, rtol=0)
        np.testing.assert_allclose(a, r.achieved, atol=tol, rtol=0)
        assert abs(info["scale"] - r.scale) <= 1e-9 or info["status"] & AllocStatus.LEAST_ERROR
        kinds.add(AllocStatus(info["status"]))
    assert {AllocStatus.SOLVED, AllocStatus.SATURATED} <= kinds


def test_pseudo_inverse_inside_limits_and_float_build():
    from attopt.codegen.allocator import CWheelAllocator
    from attopt.mpc.allocation import weighted_pinv
    al = WheelAllocator(SPEC)
    T = np.array([0.05, -0.02, 0.03])
    u, a, info = CWheelAllocator(al).allocate(T)
    np.testing.assert_allclose(u, weighted_pinv(-SPEC.axes_B) @ T, atol=1e-15)
    uf, af, _ = CWheelAllocator(al, float32=True).allocate(T)
    np.testing.assert_allclose(uf, u, atol=1e-7)      # float build: 1e-7 N m


def test_bad_and_zero_commands():
    from attopt.codegen.allocator import AllocStatus, CWheelAllocator
    c = CWheelAllocator(WheelAllocator(SPEC, dt_s=0.5))
    for T, h in (([np.nan, 0, 0], None), ([1e308, 1e308, 0], None),
                 ([0.1, 0, 0], [np.inf, 0, 0, 0])):
        u, a, info = c.allocate(T, h)
        assert info["status"] == AllocStatus.NONFINITE_INPUT and np.all(u == 0)
    u, a, info = c.allocate([0.0, 0.0, 0.0])
    assert info["status"] == AllocStatus.ZERO_COMMAND and np.all(u == 0)
    u, a, info = c.allocate([5e-324, 0, 0])            # denormal command: finite answer
    assert np.all(np.isfinite(u))

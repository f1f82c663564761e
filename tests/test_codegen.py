"""Generated C equals the CasADi functions it came from (the path to flight code)."""
import shutil

import casadi as ca
import numpy as np
import pytest

from attopt.actuators.wheels import WheelArraySpec, wheel_part
from attopt.codegen import compile_shared, generate
from attopt.dynamics.integrators import rk4_step_function
from attopt.dynamics.plant import assemble_plant
from attopt.dynamics.rigid_body import RigidBodySpec

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler")

J = np.array([[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]])


def _b2_plant():
    spec = WheelArraySpec.pyramid4(spin_inertia_kg_m2=0.01, max_torque_Nm=0.1,
                                   max_momentum_Nms=2.0)
    return assemble_plant(RigidBodySpec(J), [wheel_part(spec)])


def test_generated_rk4_step_equals_python(tmp_path):
    plant = _b2_plant()
    step = rk4_step_function(plant.ode, substeps=1, name="b2_rk4")
    c = generate([step, plant.momentum], tmp_path, name="b2_model")
    lib = ca.external("b2_rk4", str(compile_shared(c)))
    mom = ca.external("momentum", str(compile_shared(c)))
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.normal(size=4)
        x = np.concatenate([q / np.linalg.norm(q), rng.normal(scale=0.1, size=3),
                            rng.uniform(-2, 2, 4)])
        u = rng.uniform(-0.1, 0.1, 4)
        np.testing.assert_allclose(np.asarray(lib(x, u, 0.0, 0.5)),
                                   np.asarray(step(x, u, 0.0, 0.5)), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(np.asarray(mom(x)[1]), np.asarray(plant.momentum(x)[1]),
                                   rtol=1e-14, atol=1e-15)


def test_generation_is_deterministic_and_stays_in_out_dir(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    plant = _b2_plant()
    a = generate(plant.ode, tmp_path / "a", name="ode").read_text()
    b = generate(plant.ode, tmp_path / "b", name="ode").read_text()
    assert a == b
    assert "malloc" not in a
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b"]

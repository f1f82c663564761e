"""The symbolic pieces the NMPC exposes (``NMPC.functions``) against independent computations,
and the RTI of the rti.py docstring re-implemented here from those functions alone."""
import dataclasses

import numpy as np
import pytest

from attopt.dynamics.integrators import rk4_step_function
from attopt.mpc.nmpc import AttitudeReference, KeepOutCone, NMPC, NMPCSpec, QPBackend
from attopt.mpc.nmpc.b2 import b2_plant, b2_spec, b2_target


@pytest.fixture(scope="module")
def ctl():
    cone = KeepOutCone([0, 0, 1], [0.3, 0.1, 1.0], np.deg2rad(20.0), name="sun")
    spec = dataclasses.replace(b2_spec(), horizon_intervals=6, keep_out=(cone,),
                               max_rate_rad_s=0.05, rk4_substeps=2,
                               qp_backend=QPBackend.DAQP)  # the Python condensing and QP
    return NMPC(b2_plant(), spec, AttitudeReference(b2_target()))


def _point(rng, ctl):
    N = ctl.spec.horizon_intervals
    X = np.tile(np.r_[0, 0, 0, 1.0, np.zeros(7)], (N + 1, 1)) + 0.01 * rng.normal(size=(N + 1, 11))
    X[:, :4] /= np.linalg.norm(X[:, :4], axis=1, keepdims=True)
    U = 0.05 * rng.normal(size=(N, 4))
    return X, U, ctl._params(1.0)


def test_stage_dynamics_is_the_plant_rk4(ctl):
    rng = np.random.default_rng(0)
    X, U, P = _point(rng, ctl)
    rk4 = rk4_step_function(ctl.plant.ode, 2)
    for k in range(3):
        a = np.asarray(ctl.functions["F"](X[k], U[k], P[k])).ravel()
        b = np.asarray(rk4(X[k], U[k], P[k, 0], 0.5)).ravel()
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)


def test_prepare_jacobians_match_finite_differences(ctl):
    rng = np.random.default_rng(1)
    X, U, P = _point(rng, ctl)
    out = dict(zip(ctl.functions["prepare"].name_out(),
                   ctl.functions["prepare"](X.T, U.T, P.T)))
    F = ctl.functions["F"]
    k, h = 2, 1e-6
    A = np.asarray(out["A"])[:, 11 * k:11 * (k + 1)]
    B = np.asarray(out["B"])[:, 4 * k:4 * (k + 1)]
    for j in range(11):
        e = np.zeros(11)
        e[j] = h
        fd = (np.asarray(F(X[k] + e, U[k], P[k])) - np.asarray(F(X[k] - e, U[k], P[k]))) / (2 * h)
        np.testing.assert_allclose(A[:, j], fd.ravel(), atol=1e-8)
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        fd = (np.asarray(F(X[k], U[k] + e, P[k])) - np.asarray(F(X[k], U[k] - e, P[k]))) / (2 * h)
        np.testing.assert_allclose(B[:, j], fd.ravel(), atol=1e-8)
    d = np.asarray(out["d"])[:, k]
    np.testing.assert_allclose(d, np.asarray(F(X[k], U[k], P[k])).ravel() - X[k + 1], atol=1e-15)


def test_casadi_condensing_equals_numpy_condensing(ctl):
    rng = np.random.default_rng(2)
    X, U, P = _point(rng, ctl)
    d = ctl.backend.condenser.condense(X, U, P)
    out = dict(zip(ctl.functions["condensed_qp"].name_out(),
                   ctl.functions["condensed_qp"](X.T, U.T, P.T)))
    for k in ["H", "g0", "Gx", "L", "lb0", "ub0", "E", "lbv", "ubv"]:
        a = np.asarray(out[k]).reshape(np.shape(getattr(d, k)))
        b = getattr(d, k)
        np.testing.assert_array_equal(np.isinf(a), np.isinf(b))
        fin = np.isfinite(b)
        np.testing.assert_allclose(a[fin], b[fin], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(out["G"]), d.G.reshape(-1, d.G.shape[2]), atol=1e-14)


def test_rti_reimplemented_from_the_docstring(ctl):
    """Closed loop with an RTI written here from functions['condensed_qp'] and DAQP, following
    the rti.py docstring (sign alignment, dx0, QP, full step, shift, first-step guess): the
    inputs equal NMPC.step's to 1e-9."""
    import daqp
    spec, plant = ctl.spec, ctl.plant
    N, nx, nu = spec.horizon_intervals, plant.n_x, plant.n_u
    ctl.reset()
    cq = ctl.functions["condensed_qp"]
    sim = rk4_step_function(plant.ode, 10)
    x = np.r_[0, 0, 0, 1.0, np.zeros(7)]
    Xb, Ub = np.tile(x, (N + 1, 1)), np.zeros((N, nu))
    for step in range(6):
        t = 0.5 * step
        tk = t + 0.5 * np.arange(N + 1)
        Xr, Ur = ctl.reference.sample(tk, plant)
        P = np.hstack([tk[:, None], Xr, Ur])
        o = {k: np.asarray(v) for k, v in zip(cq.name_out(), cq(Xb.T, Ub.T, P.T))}
        xm = x.copy()
        if xm[:4] @ Xb[0, :4] < 0:
            xm[:4] = -xm[:4]
        dx0 = xm - Xb[0]
        g = o["g0"].ravel() + o["Gx"] @ dx0
        Edx = o["E"] @ dx0
        v, _, flag, _ = daqp.solve(o["H"], g, o["L"],
                                   np.r_[o["ubv"].ravel(), o["ub0"].ravel() - Edx],
                                   np.r_[o["lbv"].ravel(), o["lb0"].ravel() - Edx],
                                   np.zeros(o["H"].shape[0] + o["L"].shape[0], dtype=np.int32),
                                   primal_tol=1e-10)
        assert flag >= 1
        dU = v[:N * nu]
        G = o["G"].reshape(N + 1, nx, -1)
        Xn = Xb + G @ np.r_[dx0, dU, 1.0]
        Un = Ub + dU.reshape(N, nu)
        u_mine = np.clip(Un[0], -0.1, 0.1)
        r = ctl.step(t, x)
        np.testing.assert_allclose(r.u, u_mine, atol=1e-9)
        np.testing.assert_allclose(r.x_pred, Xn, atol=1e-9)
        Xb, Ub = np.vstack([Xn[1:], Xn[-1:]]), np.vstack([Un[1:], Un[-1:]])
        x = np.asarray(sim(x, r.u, t, 0.5)).ravel()



def test_yaml_spec_equals_python_spec():
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    assert NMPCSpec.from_yaml(root / "problems" / "nmpc_b2.yaml") == b2_spec()
    ko = NMPCSpec.from_yaml(root / "problems" / "nmpc_keep_out.yaml")
    assert ko.max_rate_rad_s == pytest.approx((np.deg2rad(2.0),) * 3)
    assert ko.keep_out[0].half_angle_rad == pytest.approx(np.deg2rad(30))
    assert ko.weights.states == (("h_w", (0.01,)),)


def test_yaml_errors_name_the_key():
    from attopt.errors import SpecError
    cases = [({"horizon": {"intervals": 20, "dt": 0.5}}, "dt_s"),
             ({"constraints": {"max_rate": 0.5}}, "max_rate_deg_s"),
             ({"weights": {"atitude": 1}}, "attitude"),
             ({"solver": {"type": "magic"}}, "solver.type"),
             ({"horizon": {"intervals": 0}}, "horizon.intervals"),
             ({"constraints": {"keep_out": [{"boresight_B": [0, 0, 1], "direction_N": [0, 0, 0],
                                             "half_angle_deg": 10}]}}, "direction_N"),
             ({"constraints": {"max_rate_deg_s": 1, "max_rate_rad_s": 0.1}}, "only one")]
    for data, needle in cases:
        with pytest.raises(SpecError, match=needle):
            NMPCSpec.from_dict(data, "ctl.yaml")

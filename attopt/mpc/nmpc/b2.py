"""Benchmark B2 (docs/benchmarks.md, RW4-NMPC): its plant, controller spec and reference.

Plant: J = [[10, 0.2, -0.1], [0.2, 12, 0.15], [-0.1, 0.15, 8]] kg m^2, four wheels with spin axes
the columns of A = a [[-1, 1, 1, -1], [-1, -1, 1, 1], [1, 1, 1, 1]], a = 1/sqrt(3), |u_i| <= 0.1 N m,
|h_w,i| <= 2 N m s, no friction (``J w_dot = -w x (J w + A h_w) - A u``, ``h_w_dot = u``).
NMPC: N = 20, dt = 0.5 s, one RK4 step per interval, weights 100 / 10 / 1, terminal 1000 / 100.
Closed loop from rest at identity to 60 deg about [1, 1, 1]/sqrt(3).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from attopt.actuators.wheels import WheelArraySpec, wheel_part
from attopt.dynamics.plant import assemble_plant
from attopt.dynamics.quaternion import quat_from_axis_angle
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.mpc.nmpc.spec import NMPCSpec, NMPCWeights

__all__ = ["b2_plant", "b2_spec", "b2_target", "B2_INERTIA", "B2_AXES", "B2_STEPS",
           "B2_PLANT_SUBSTEPS"]

B2_INERTIA = np.array([[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]])
_a = 1 / np.sqrt(3)
B2_AXES = np.array([[-_a, _a, _a, -_a], [-_a, -_a, _a, _a], [_a, _a, _a, _a]])
B2_STEPS = 120
B2_PLANT_SUBSTEPS = 10


def b2_plant():
    """The B2 plant (state ``[q_BN, omega_B, h_w]``, input ``tau_w``)."""
    wheels = WheelArraySpec(axes_B=B2_AXES, spin_inertia_kg_m2=0.01, max_torque_Nm=0.1,
                            max_momentum_Nms=2.0)
    return assemble_plant(RigidBodySpec(B2_INERTIA), [wheel_part(wheels)])


def b2_spec(**changes) -> NMPCSpec:
    """The B2 controller spec (fields overridable, e.g. ``solver=NMPCSolver.IPOPT``)."""
    base = NMPCSpec(horizon_intervals=20, dt_s=0.5, rk4_substeps=1,
                    weights=NMPCWeights(attitude=100.0, rate=10.0, input=1.0,
                                        terminal_attitude=1000.0, terminal_rate=100.0))
    return dataclasses.replace(base, **changes)


def b2_target() -> np.ndarray:
    """Target attitude ``q_BN``: 60 deg about [1, 1, 1]/sqrt(3)."""
    return quat_from_axis_angle(np.ones(3) / np.sqrt(3), np.deg2rad(60.0))

"""Actuators: validated specs, numeric twins and symbolic :class:`ActuatorPart` builders.

Every actuator set gives an :class:`attopt.dynamics.plant.ActuatorPart` (states, inputs with
limits, ``dynamics(q_BN, omega_B, x_a, u_a, t) -> (torque_B, h_B, x_a_dot)``, path constraints,
effort) for :func:`attopt.dynamics.plant.assemble_plant`, and a numeric ``dynamics`` twin with
the same signature for simulation; allocators live in :mod:`attopt.mpc.allocation`.

body_torque     ideal per-axis body torque
wheels          reaction / momentum wheels (presets, torque-speed curve, friction, failures)
cmg             single-gimbal CMGs (pyramid, Jacobian, singularity, envelope, steering laws)
magnetorquers   coils, m x B along the orbit, the notes' laws, B-dot, momentum dumping
thrusters       torque/force matrices, generalized inverse, PWM/PWPF, spinning-spacecraft firing

"The notes": F. Bernelli Zazzera, "Spacecraft Attitude Dynamics and Control", course notes, part
2: attitude sensors and actuators, attitude determination (Politecnico di Milano), section
"Actuators for spacecraft attitude control" (pp. 39-); see docs/references.md.
"""
import enum

from attopt.actuators.body_torque import BodyTorqueSpec, body_torque_part
from attopt.actuators.cmg import CMGArraySpec, cmg_part, steer_null_motion, steer_pinv, steer_sr
from attopt.actuators.magnetorquers import (MagnetorquerArraySpec, MagnetorquerSpec,
                                           magnetorquer_part)
from attopt.actuators.thrusters import ThrusterArraySpec, ThrusterSetSpec, thruster_part
from attopt.actuators.wheels import WheelArraySpec, wheel_part


class ActuatorKind(enum.Flag):
    """Kinds of actuator, combinable (``WHEELS | MAGNETORQUERS``) to declare what a tool
    (e.g. an allocator) supports."""

    BODY_TORQUE = enum.auto()
    WHEELS = enum.auto()
    CMG = enum.auto()
    MAGNETORQUERS = enum.auto()
    THRUSTERS = enum.auto()
    INTERNAL = WHEELS | CMG  #: momentum-exchange devices (internal momentum h_B)
    EXTERNAL = BODY_TORQUE | MAGNETORQUERS | THRUSTERS

    @classmethod
    def of(cls, spec) -> "ActuatorKind":
        """The kind of an actuator spec object."""
        table = {BodyTorqueSpec: cls.BODY_TORQUE, WheelArraySpec: cls.WHEELS,
                 CMGArraySpec: cls.CMG, MagnetorquerArraySpec: cls.MAGNETORQUERS,
                 ThrusterArraySpec: cls.THRUSTERS}
        for t, k in table.items():
            if isinstance(spec, t):
                return k
        raise TypeError(f"not an actuator spec: {type(spec).__name__}")


__all__ = ["ActuatorKind", "BodyTorqueSpec", "body_torque_part", "WheelArraySpec", "wheel_part",
           "CMGArraySpec", "cmg_part", "steer_pinv", "steer_sr", "steer_null_motion",
           "MagnetorquerArraySpec", "magnetorquer_part", "ThrusterArraySpec", "thruster_part",
           "MagnetorquerSpec", "ThrusterSetSpec"]  # the last two: deprecated aliases

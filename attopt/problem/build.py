"""From a :class:`~attopt.problem.spec.SlewProblem` to its :class:`~attopt.dynamics.plant.Plant`.

Actuator specs are turned into :class:`~attopt.dynamics.plant.ActuatorPart` objects through the
``PART_BUILDERS`` registry (spec type -> ``builder(spec, problem, name, **options)``), so a new
actuator kind registers itself here once and is then usable from YAML, the slew OCP, an NMPC and
code generation alike.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from attopt.actuators.body_torque import BodyTorqueSpec, body_torque_part
from attopt.actuators.cmg import CMGArraySpec, cmg_part
from attopt.actuators.magnetorquers import MagnetorquerArraySpec, magnetorquer_part
from attopt.actuators.thrusters import ThrusterArraySpec, thruster_part
from attopt.actuators.wheels import WheelArraySpec, wheel_part
from attopt.dynamics.plant import assemble_plant
from attopt.dynamics.torques import constant_disturbance, gravity_gradient, rotor_spin_inertia_B
from attopt.errors import DimensionError, SpecError


def _magnetorquers(spec, problem, name):
    if problem.environment.orbit is None:
        raise SpecError("magnetorquers need an orbit (environment.orbit) for the field along "
                        "it")
    return magnetorquer_part(spec, problem.environment.orbit, name=name)


PART_BUILDERS = {
    BodyTorqueSpec: (lambda spec, problem, name: body_torque_part(spec, name), "torque"),
    WheelArraySpec: (lambda spec, problem, name: wheel_part(spec, name), "wheels"),
    CMGArraySpec: (lambda spec, problem, name, min_singularity=None:
                   cmg_part(spec, min_singularity, name), "cmg"),
    MagnetorquerArraySpec: (_magnetorquers, "magnetorquers"),
    ThrusterArraySpec: (lambda spec, problem, name: thruster_part(spec, name), "thrusters"),
}


def build_plant(problem):
    """Assemble the :class:`~attopt.dynamics.plant.Plant` of a slew problem (SI units, frame B).

    One part per actuator set (through ``PART_BUILDERS``), initial actuator states taken from
    ``problem.initial.actuator_states``, external torques from ``problem.environment``; end
    states and state-only constraints are checked against the plant.
    Raises :class:`~attopt.errors.SpecError` naming the field on any inconsistency.
    """
    parts = []
    seen = {}
    for i, entry in enumerate(problem.actuators):
        spec = entry.spec
        reg = PART_BUILDERS.get(type(spec))
        if reg is None:
            raise SpecError(f"no plant model for actuator type {type(spec).__name__}",
                            field=f"actuators[{i}]")
        builder, name = reg
        if name in seen:
            raise SpecError(f"a second '{name}' set (actuators[{seen[name]}] is one already): "
                            "declare all actuators of one type as a single set",
                            field=f"actuators[{i}]")
        seen[name] = i
        try:
            parts.append(builder(spec, problem, name, **entry.options))
        except TypeError as err:
            raise SpecError(f"invalid options {dict(entry.options)} for {name}: {err}",
                            field=f"actuators[{i}]") from None
        except SpecError as err:
            raise err.located(field_prefix=f"actuators[{i}]") from None
    parts = [_with_initial(p, problem.initial.actuator_states) for p in parts]
    ext = []
    env = problem.environment
    if env.gravity_gradient:
        # the whole mass distribution: J excludes the rotors' spin inertia (issue 11 item 10)
        ext.append(gravity_gradient(problem.body, env.orbit, rotor_spin_inertia_B(
            [a.spec for a in problem.actuators])))
    if env.disturbance_Nm is not None:
        ext.append(constant_disturbance(env.disturbance_Nm, env.disturbance_frame))
    plant = assemble_plant(problem.body, parts, ext)
    for end, bc in (("initial", problem.initial), ("final", problem.final)):
        for k, v in bc.actuator_states.items():
            if k not in plant.x_layout or k in ("q_BN", "omega_B"):
                raise SpecError(f"no actuator state '{k}' in this problem (actuator states: "
                                f"{', '.join(plant.x_layout.names[2:]) or 'none'})",
                                field=f"{end}.{k}")
            n = plant.x_layout[k].stop - plant.x_layout[k].start
            if v.size != n:
                raise DimensionError(f"'{k}' has {n} components, got {v.size}",
                                     field=f"{end}.{k}")
            sl = plant.x_layout[k]
            lo, up = plant.x_layout.lower[sl], plant.x_layout.upper[sl]
            if np.any(v < lo - 1e-12) or np.any(v > up + 1e-12):
                raise SpecError(f"'{k}' = {v.tolist()} is outside its bounds "
                                f"[{lo.tolist()}, {up.tolist()}]", field=f"{end}.{k}")
    _check_end_constraints(problem, plant)
    return plant


def _check_end_constraints(problem, plant):
    """State-only path constraints (e.g. a CMG singularity bound) must hold where the end
    states are fixed: at the start, and at the end for the blocks that are imposed there."""
    from attopt.errors import InfeasibleError
    from attopt.mpc.slew.guess import initial_state
    x0 = initial_state(problem, plant)
    for c in plant.constraints:
        if c.needs_inputs:
            continue
        g = np.asarray(c.fn(x0, np.zeros(plant.n_u), 0.0)).ravel()
        if np.any(g < np.array(c.lower) - 1e-12) or np.any(g > np.array(c.upper) + 1e-12):
            raise InfeasibleError(f"constraint '{c.name}' is violated at the initial state "
                                  f"(value {g.tolist()}, bounds [{list(c.lower)}, "
                                  f"{list(c.upper)}]); no slew can satisfy it",
                                  field="initial")


def _with_initial(part, overrides):
    names = {b.name for b in part.states}
    mine = {k: tuple(float(x) for x in v) for k, v in overrides.items() if k in names}
    if not mine:
        return part
    return dataclasses.replace(part, initial_state={**dict(part.initial_state), **mine})

"""From a validated closed-loop scenario file to the pieces of the loop.

The spacecraft, actuator, initial-state and target sections are those of the slew problems:
they are validated and turned into specs by the slew-problem loader
(:func:`attopt.problem.loader.problem_from_dict`, so errors name the same keys and a
``manoeuvre: slew`` has a ready :class:`~attopt.problem.spec.SlewProblem` to solve and track).
The truth plant is assembled from the same actuator parts (the part registry of
:mod:`attopt.problem.build`; magnetorquers in the scenario's field model) plus the scenario's
environment torques (:mod:`attopt.dynamics.torques`): gravity gradient with the **total**
inertia ``J + sum I_s a a^T`` (the YAML ``spacecraft.inertia_kg_m2`` is the body inertia
*without* the wheels' spin inertia about their axes, as in the problem files), residual dipole,
solar pressure, aerodynamic drag, a constant disturbance.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from attopt.errors import SpecError
from attopt.scenario import schema as S
from attopt.scenario.loader import DEG_H, _At, check_divides

__all__ = ["SimulationScenario", "build_simulation", "make_loop"]



@dataclass(frozen=True, eq=False)
class SimulationScenario:
    """A validated closed-loop scenario (SI inside). Build the loop with :func:`make_loop`
    (fresh controllers and filters each time, so runs repeat exactly for a seed).

    Attributes
    ----------
    name, description, source, seed, duration_s
    model : the validated file model (:class:`attopt.scenario.schema.ScenarioFile`)
    environment : :class:`attopt.environment.snapshot.Environment`
    problem : :class:`attopt.problem.spec.SlewProblem` (spacecraft, actuators, initial, target)
    plant : the truth :class:`attopt.dynamics.plant.Plant`; x0 : its initial state
    gyro, sensors, mekf, initial_error_rad : navigation (``gyro``/``mekf`` None for truth)
    dt_s, substeps : loop period (s) and RK4 sub-steps per period
    record_every, settle_s, requirement_rad : output options
    flight_problem, flight_plant : what the flight software believes (the ``flight_software``
        section: the controllers' and the allocator's spacecraft and actuator models); the
        truth's ``problem`` and ``plant`` without that section
    """

    name: str
    description: str
    source: str
    seed: int
    duration_s: float
    model: object
    environment: object
    problem: object
    plant: object
    x0: np.ndarray
    gyro: object
    sensors: dict
    mekf: object
    initial_error_rad: np.ndarray
    dt_s: float
    substeps: int
    record_every: int
    settle_s: float
    requirement_rad: float | None
    flight_problem: object = None
    flight_plant: object = None

    def __post_init__(self):
        if self.flight_problem is None:  # no flight_software section: the FSW knows the truth
            object.__setattr__(self, "flight_problem", self.problem)
        if self.flight_plant is None:
            object.__setattr__(self, "flight_plant", self.plant)

    def describe(self) -> str:
        """One-line summary (``attopt check``)."""
        c = self.model.controller
        return (f"{self.source}: OK: closed-loop scenario '{self.name}', {self.duration_s:g} s, "
                f"{self.model.manoeuvre.type} with {c.type} at {c.rate_hz:g} Hz, "
                f"{len(self.problem.actuators)} actuator set(s), navigation "
                f"{self.model.estimator.navigation}, loop {1 / self.dt_s:g} Hz x "
                f"{self.substeps} RK4 sub-steps")

    @classmethod
    def from_yaml(cls, path) -> "SimulationScenario":
        """Load a closed-loop scenario file (refuses an estimation scenario)."""
        from attopt.scenario.loader import load_any_scenario
        sc = load_any_scenario(path)
        if not isinstance(sc, cls):
            raise SpecError("this is an estimation scenario (no 'controller' section); run it "
                            "with 'attopt estimate'", field="controller", source=str(path))
        return sc


def _rename(err: SpecError, source) -> SpecError:
    f = err.field
    if f:
        f = re.sub(r"^final\b", "manoeuvre.target", f)
        f = re.sub(r"^environment\.orbit", "orbit", f)
    return type(err)(err.message, field=f, source=source)


def _problem_dict(m: S.ScenarioFile, data: dict) -> dict:
    o = m.orbit
    man = m.manoeuvre
    target = data["manoeuvre"].get("target") if man.target is not None else None
    d = {"name": m.name, "spacecraft": data["spacecraft"], "actuators": data["actuators"],
         "initial": data["initial"],
         "final": target if target is not None else {"attitude": data["initial"]["attitude"]},
         "environment": {"orbit": {"altitude_km": o.altitude_km,
                                   "inclination_deg": o.inclination_deg,
                                   "raan_deg": o.raan_deg,
                                   "mean_anomaly_deg": o.arg_latitude_deg}},
         "objective": {"type": man.objective}}
    if man.final_time_s is not None:
        d["objective"]["final_time_s"] = man.final_time_s
    elif man.objective == "minimum_energy":
        raise SpecError("a minimum-energy slew needs final_time_s", field="manoeuvre")
    return d


def _plant(problem, env, m: S.ScenarioFile):
    from attopt.actuators.magnetorquers import MagnetorquerArraySpec, magnetorquer_part
    from attopt.dynamics import torques as TQ
    from attopt.dynamics.plant import assemble_plant
    from attopt.problem.build import PART_BUILDERS
    parts = []
    for i, entry in enumerate(problem.actuators):
        spec = entry.spec
        builder, name = PART_BUILDERS[type(spec)]
        if isinstance(spec, MagnetorquerArraySpec):
            fld = env.field if callable(getattr(env.field, "field_function", None)) else None
            kw = {} if fld is None else {"field": fld}
            parts.append(magnetorquer_part(spec, env.orbit, name=name, **kw))
        else:
            parts.append(builder(spec, problem, name, **entry.options))
    e = m.environment
    ext = []
    orbit = env.orbit
    if e.gravity_gradient:
        ext.append(TQ.gravity_gradient(problem.body, orbit, TQ.rotor_spin_inertia_B(
            [a.spec for a in problem.actuators])))
    if e.residual_dipole_Am2 is not None:
        with _At("environment.residual_dipole_Am2"):
            fld = env.field if callable(getattr(env.field, "field_function", None)) else None
            ext.append(TQ.residual_dipole(e.residual_dipole_Am2, orbit, fld))
    if e.solar_pressure is not None:
        sp = e.solar_pressure
        with _At("environment.solar_pressure"):
            ext.append(TQ.solar_pressure(env.sun.direction_N(0.0), sp.area_m2, sp.cp_offset_m,
                                         sp.reflectivity,
                                         sun_function=sun_function(env, m.duration_s)))
    if e.aerodynamic is not None:
        a = e.aerodynamic
        with _At("environment.aerodynamic"):
            ext.append(TQ.aerodynamic_drag(orbit, a.area_m2, a.cp_offset_m, a.drag_coefficient,
                                           a.density_kg_m3))
    if e.disturbance_Nm is not None:
        with _At("environment.disturbance_Nm"):
            ext.append(TQ.constant_disturbance(e.disturbance_Nm, e.disturbance_frame))
    plant = assemble_plant(problem.body, parts, ext)
    x0 = np.zeros(plant.n_x)
    x0[plant.x_layout["q_BN"]] = problem.initial.attitude.q_BN
    x0[plant.x_layout["omega_B"]] = problem.initial.omega_B
    for p in parts:
        for name, v in p.initial_state.items():
            x0[plant.x_layout[name]] = v
    for name, v in problem.initial.actuator_states.items():
        x0[plant.x_layout[name]] = v
    return plant, x0


def sun_function(env, duration_s: float):
    """``casadi.Function('sun', [t], [s_N, nu])`` along a run of ``duration_s`` (s): the unit
    geocentric Sun direction in N of ``env.sun`` (:mod:`attopt.environment.sun`) at nodes at
    most a day apart from ``t = 0`` to the end, linearly interpolated and renormalised (the
    Sun moves ~1 deg/day on a great circle: the interpolated direction stays on it, off in
    time by < 1e-6 rad), and the illuminated fraction ``nu`` of the orbit's position in the
    Earth's cylindrical shadow (0 or 1: ``along . s < 0`` and ``|r_N - (r_N . s) s| < R_E``;
    the numpy twin is :func:`~attopt.environment.sun.shadow_fraction` with ``"cylindrical"``;
    the conical penumbra, ~10 s in LEO, is not resolved)."""
    import casadi as ca

    from attopt.environment.orbit import R_EARTH
    n = max(2, int(np.ceil(max(duration_s, 1.0) / 86400.0)) + 1)
    tn = np.linspace(0.0, max(duration_s, 1.0), n)
    sn = np.atleast_2d(env.sun.direction_N(tn))
    t = ca.SX.sym("t")
    s = ca.vertcat(*[ca.pw_lin(t, ca.DM(tn), ca.DM(sn[:, i])) for i in range(3)])
    s = s / ca.norm_2(s)
    r_N, _ = env.orbit.state_function()(t)
    along = ca.dot(r_N, s)
    perp = ca.norm_2(r_N - along * s)
    nu = ca.if_else(ca.logic_and(along < 0, perp < R_EARTH), 0.0, 1.0)
    return ca.Function("sun", [t], [s, nu], ["t"], ["sun_N", "illumination"])


def _divides(rate, clock, field):
    check_divides(rate, clock, field, "the loop rate simulation.rate_hz =", why="")


def _spec(problem, cls):
    for a in problem.actuators:
        if isinstance(a.spec, cls):
            return a.spec
    return None


def build_simulation(m: S.ScenarioFile, data: dict, source: str) -> SimulationScenario:
    """Validate the closed-loop sections of ``m`` (raw mapping ``data``) into a
    :class:`SimulationScenario`; every error is a :class:`SpecError` naming the field."""
    from attopt.actuators.magnetorquers import MagnetorquerArraySpec
    from attopt.actuators.wheels import WheelArraySpec
    from attopt.problem.loader import problem_from_dict
    from attopt.scenario.loader import (build_environment, build_gyro, build_mekf,
                                        build_sensors)
    from attopt.simulation.truth import default_substeps
    env = build_environment(m.orbit)
    try:
        problem = problem_from_dict(_problem_dict(m, data), source)
    except SpecError as err:
        raise _rename(err, source) from None
    plant, x0 = _plant(problem, env, m)
    flight_problem, flight_plant = _flight_software(m, data, source, env, problem, plant)
    sim = m.simulation
    loop_hz = sim.rate_hz
    dt = 1.0 / loop_hz
    if sim.max_step_s > dt * (1 + 1e-12) and sim.max_step_s != S.SimulationModel().max_step_s:
        raise SpecError(f"must not exceed the loop period {dt:g} s", field="simulation.max_step_s")
    substeps = default_substeps(dt, sim.max_step_s)
    c = m.controller
    _divides(c.rate_hz, loop_hz, "controller.rate_hz")
    if c.momentum_dumping is not None:
        _divides(c.momentum_dumping.rate_hz, loop_hz, "controller.momentum_dumping.rate_hz")
        if _spec(problem, MagnetorquerArraySpec) is None or _spec(problem, WheelArraySpec) is None:
            raise SpecError("momentum dumping needs magnetorquers and reaction wheels among the "
                            "actuators", field="controller.momentum_dumping")
    kinds = {type(a.spec).__name__ for a in problem.actuators}
    if c.type == "bdot":
        if _spec(problem, MagnetorquerArraySpec) is None:
            raise SpecError("B-dot needs magnetorquers among the actuators",
                            field="controller.type")
        if m.manoeuvre.type != "detumble":
            raise SpecError("B-dot detumbles: use manoeuvre type 'detumble'",
                            field="manoeuvre.type")
    elif m.manoeuvre.type == "detumble":
        raise SpecError(f"manoeuvre 'detumble' is flown with controller type 'bdot', not "
                        f"'{c.type}'", field="manoeuvre.type")
    if c.type == "slew_tracking" and m.manoeuvre.type != "slew":
        raise SpecError("slew_tracking tracks an optimal slew: use manoeuvre type 'slew'",
                        field="manoeuvre.type")
    if c.allocator == "pinv" and _spec(problem, WheelArraySpec) is None:
        raise SpecError("allocator 'pinv' is the wheels' pseudo-inverse; there are no reaction "
                        "wheels", field="controller.allocator")
    nav = m.estimator.navigation
    gyro = mekf = None
    err0 = np.zeros(3)
    sensors = build_sensors(m.sensors, loop_hz, "the loop rate")
    if nav == "mekf":
        if m.sensors.gyro is None:
            raise SpecError("required key 'gyro' is missing (MEKF navigation; or set "
                            "estimator.navigation: truth)", field="sensors")
        _divides(m.sensors.gyro.rate_hz, loop_hz, "sensors.gyro.rate_hz")
        gyro = build_gyro(m.sensors.gyro)
        if not sensors:
            raise SpecError("MEKF navigation needs an attitude sensor besides the gyro "
                            "(star_tracker, sun_sensor, magnetometer)", field="sensors")
        mekf, err0 = build_mekf(m.estimator, m.sensors.gyro)
    if c.type == "bdot" and nav == "mekf" and "magnetometer" not in sensors:
        raise SpecError("B-dot needs a magnetometer", field="sensors.magnetometer")
    for i, f in enumerate(m.faults):
        fld = f"faults[{i}]"
        if f.type == "actuator_failure":
            names = {"reaction_wheels": "WheelArraySpec", "cmg": "CMGArraySpec",
                     "magnetorquers": "MagnetorquerArraySpec", "thrusters": "ThrusterArraySpec"}
            if names[f.actuator] not in kinds:
                raise SpecError(f"no {f.actuator} among the actuators", field=f"{fld}.actuator")
            spec = next(a.spec for a in problem.actuators
                        if type(a.spec).__name__ == names[f.actuator])
            if f.index >= spec.n:
                raise SpecError(f"no actuator {f.index} in a set of {spec.n}",
                                field=f"{fld}.index")
            if f.actuator == "reaction_wheels":
                from attopt.errors import InfeasibleError
                try:
                    spec.without(f.index)
                except InfeasibleError as err:
                    raise SpecError(err.message, field=f"{fld}.index") from None
            if f.time_s > m.duration_s:
                raise SpecError("after the end of the run", field=f"{fld}.time_s")
        elif f.type == "sensor_outage":
            if f.sensor not in sensors:
                raise SpecError(f"no sensor '{f.sensor}' is flown (sensors: "
                                f"{', '.join(sensors) or 'none'})", field=f"{fld}.sensor")
        elif f.type == "gyro_bias_jump" and gyro is None:
            raise SpecError("a gyro bias jump needs MEKF navigation with a gyro", field=fld)
    o = m.output
    _divides(o.record_rate_hz, loop_hz, "output.record_rate_hz")
    if o.settle_s >= m.duration_s:
        raise SpecError("must be shorter than duration_s", field="output.settle_s")
    K = m.duration_s * loop_hz
    if K > 2e6:
        raise SpecError("more than 2 million loop periods; shorten the run or lower "
                        "simulation.rate_hz", field="duration_s")
    if K < 1:
        raise SpecError("shorter than one loop period", field="duration_s")
    if c.type == "nmpc":
        _check_nmpc(c.nmpc, source)
    req = None if o.pointing_requirement_deg is None else float(np.deg2rad(
        o.pointing_requirement_deg))
    sc = SimulationScenario(m.name, m.description, source, m.seed, m.duration_s, m, env,
                            problem, plant, x0, gyro, sensors, mekf, err0, dt, substeps,
                            int(round(loop_hz / o.record_rate_hz)), o.settle_s, req,
                            flight_problem, flight_plant)
    _hardware(sc)            # validates the hardware section against the actuators
    return sc


def _flight_software(m: S.ScenarioFile, data: dict, source: str, env, problem, plant):
    """``(problem, plant)`` of what the flight software believes: the truth's with the
    ``flight_software`` section's spacecraft and/or actuators in place of the truth's; the
    same actuator sets (types, order, sizes) as the truth, so that commands and states keep
    the truth plant's layouts."""
    fs = data.get("flight_software") if isinstance(data, dict) else None
    if m.flight_software is None or not isinstance(fs, dict):
        return problem, plant
    d = dict(data)
    for key in ("spacecraft", "actuators"):
        if fs.get(key) is not None:
            d[key] = fs[key]
    from attopt.problem.loader import problem_from_dict
    try:
        fproblem = problem_from_dict(_problem_dict(m, d), source)
    except SpecError as err:
        err = _rename(err, source)
        head = re.split(r"[.\[]", err.field or "")[0]
        if head in ("spacecraft", "actuators"):
            raise err.located(field_prefix="flight_software") from None
        # the truth's other sections (initial wheel momenta, ...) do not fit these actuators
        raise SpecError(f"must have the same actuator sets, in the same order and of the same "
                        f"sizes, as the truth's 'actuators' ({err.field}: {err.message})",
                        field="flight_software.actuators", source=source) from None
    fplant, _ = _plant(fproblem, env, m)
    same = (fplant.x_layout.names == plant.x_layout.names
            and fplant.u_layout.names == plant.u_layout.names and fplant.n_x == plant.n_x
            and fplant.n_u == plant.n_u)
    if not same:
        raise SpecError("must have the same actuator sets, in the same order and of the same "
                        "sizes, as the truth's 'actuators'", field="flight_software.actuators",
                        source=source)
    return fproblem, fplant


def _check_nmpc(d, source):
    try:
        from attopt.mpc.nmpc import NMPCSpec
    except ImportError as err:
        raise SpecError(f"the NMPC is not available in this installation ({err})",
                        field="controller.type") from None
    try:
        NMPCSpec.from_dict(d, source)
    except ImportError as err:
        raise SpecError(f"the NMPC schema is not available in this installation ({err})",
                        field="controller.nmpc") from None
    except SpecError as err:
        raise err.located(field_prefix="controller.nmpc") from None


# --------------------------------------------------------------------------- the loop
def _guidance(sc: SimulationScenario):
    from attopt.simulation.controllers import HoldGuidance, NadirGuidance
    t = sc.model.manoeuvre.type
    if t in ("hold", "slew"):
        return HoldGuidance(sc.problem.final.attitude.q_BN)
    if t == "nadir":
        return NadirGuidance(sc.environment.orbit)
    return None


def _hardware(sc: SimulationScenario):
    from attopt.actuators.thrusters import PWPFModulator
    from attopt.problem.build import PART_BUILDERS
    from attopt.simulation.hardware import ActuatorHardware
    keys = {"wheels": "reaction_wheels", "cmg": "cmg", "magnetorquers": "magnetorquers",
            "thrusters": "thrusters", "torque": "body_torque"}
    out = {}
    specs = {PART_BUILDERS[type(a.spec)][1]: a.spec for a in sc.problem.actuators}
    given = {}
    for i, hm in enumerate(sc.model.hardware):
        if hm.actuator in given:
            raise SpecError(f"a second entry for {hm.actuator}", field=f"hardware[{i}].actuator")
        given[hm.actuator] = (i, hm)
    present = {keys.get(p.name, p.name) for p in sc.plant.parts}
    for name, (i, _) in given.items():
        if name not in present:
            raise SpecError(f"no {name} among the actuators", field=f"hardware[{i}].actuator")
    for part in sc.plant.parts:
        i, hm = given.get(keys.get(part.name, part.name), (None, None))
        b = part.inputs[0]
        kw = {}
        if hm is not None:
            kw = dict(delay_samples=hm.delay_samples, lsb=hm.lsb, modulation=hm.modulation)
            if hm.modulation != "none" and part.name != "thrusters":
                raise SpecError("PWM/PWPF modulation is for thrusters",
                                field=f"hardware[{i}].modulation")
            if hm.modulation == "pwm":
                tmin = np.max(getattr(specs.get(part.name), "min_on_time_s", 0.0))
                if tmin > sc.dt_s * (1 + 1e-12):
                    raise SpecError(f"the thrusters' minimum pulse (MIB / F_max = {tmin:g} s) "
                                    f"is longer than the {sc.dt_s:g} s loop period: PWM cannot "
                                    "deliver it (lower simulation.rate_hz for a longer period, or "
                                    "lower min_impulse_bit_Ns)", field=f"hardware[{i}].modulation")
            if hm.modulation == "pwpf":
                try:
                    kw["pwpf"] = PWPFModulator(hm.pwpf_Km, hm.pwpf_Tm_s, hm.pwpf_u_on,
                                               hm.pwpf_u_off)
                except SpecError as err:
                    raise err.located(field_prefix=f"hardware[{i}]") from None
        out[part.name] = ActuatorHardware(part.name, b.name, specs.get(part.name),
                                          np.array(b.lower), np.array(b.upper), **kw)
    return out


def _allocation(sc: SimulationScenario):
    """The torque allocation of the flight software (its actuator models)."""
    from attopt.actuators.body_torque import BodyTorqueSpec
    from attopt.actuators.cmg import CMGArraySpec
    from attopt.actuators.magnetorquers import MagnetorquerArraySpec
    from attopt.actuators.thrusters import ThrusterArraySpec
    from attopt.actuators.wheels import WheelArraySpec
    from attopt.simulation.loop import TorqueAllocation
    p = sc.flight_problem
    c = sc.model.controller
    for cls, kind in ((WheelArraySpec, "wheels"), (CMGArraySpec, "cmg"),
                      (ThrusterArraySpec, "thrusters"), (BodyTorqueSpec, "body_torque"),
                      (MagnetorquerArraySpec, "magnetorquers")):
        spec = _spec(p, cls)
        if spec is not None:
            if kind == "wheels" and c.allocator == "pinv":
                kind = "pinv"
            return TorqueAllocation(kind, spec, dt_s=1.0 / c.rate_hz)
    return None


def make_loop(sc: SimulationScenario, solution=None):
    """The :class:`~attopt.simulation.loop.ClosedLoop` of a scenario, with fresh controllers,
    navigation and hardware. ``solution``: the slew solution a ``slew_tracking`` controller
    tracks (solved from ``sc.problem`` if not given)."""
    from attopt.actuators.magnetorquers import MagnetorquerArraySpec
    from attopt.actuators.wheels import WheelArraySpec
    from attopt.dynamics.quaternion import quat_mul
    from attopt.sensors.base import small_rotation_quat
    from attopt.simulation import controllers as C
    from attopt.simulation.loop import ClosedLoop
    from attopt.simulation.navigation import MEKFNavigation, TruthNavigation
    m = sc.model
    c = m.controller
    rng = np.random.default_rng(sc.seed)
    guidance = _guidance(sc)
    fsw = sc.flight_problem  # the controllers' and the allocator's models (flight_software)
    wheels = _spec(fsw, WheelArraySpec)
    mtq = _spec(fsw, MagnetorquerArraySpec)
    J = np.asarray(fsw.body.inertia_kg_m2, dtype=float)
    ctrls = []
    if c.type == "pd":
        ctrls.append(C.MRPFeedback(c.pd.K_Nm, c.pd.P_Nms, Ki=c.pd.Ki_per_s,
                                   integral_limit=c.pd.integral_limit, inertia_B=J,
                                   guidance=guidance, rate_hz=c.rate_hz,
                                   wheel_axes_B=None if wheels is None else wheels.axes_B,
                                   control_law_type=c.pd.control_law_type))
    elif c.type == "slew_tracking":
        if solution is None:
            from attopt.mpc.slew import solve
            solution = solve(fsw)
        tr = C.SlewTracking(solution, c.pd.K_Nm, c.pd.P_Nms, rate_hz=c.rate_hz)
        ctrls.append(tr)
        guidance = tr.reference
    elif c.type == "bdot":
        ctrls.append(C.BDot(c.bdot.gain_Am2_s_T, mtq, rate_hz=c.rate_hz,
                            bang_bang=c.bdot.bang_bang))
    elif c.type == "nmpc":
        from attopt.simulation.nmpc import nmpc_controller
        ctrls.append(nmpc_controller(sc, c, guidance))
    if c.momentum_dumping is not None:
        ctrls.append(C.MomentumDumping(c.momentum_dumping.gain_per_s, mtq, wheels,
                                       rate_hz=c.momentum_dumping.rate_hz))
    if sc.mekf is None:
        nav = TruthNavigation(sc.plant)
    else:
        q0e = quat_mul(sc.x0[:4], small_rotation_quat(-sc.initial_error_rad))
        outages, jumps = {}, []
        for f in m.faults:
            if f.type == "sensor_outage":
                outages.setdefault(f.sensor, []).append((f.start_s, f.end_s))
            elif f.type == "gyro_bias_jump":
                jumps.append((f.time_s, np.asarray(f.delta_deg_h) * DEG_H))
        nav = MEKFNavigation(sc.plant, sc.gyro, sc.sensors, sc.mekf, q0e, rng,
                             loop_rate_hz=1.0 / sc.dt_s, outages=outages, bias_jumps=jumps)
    failures = []
    faults_log = []
    part_of = {"reaction_wheels": "wheels", "cmg": "cmg", "magnetorquers": "magnetorquers",
               "thrusters": "thrusters"}
    for f in m.faults:
        d = {k: v for k, v in f.model_dump().items() if v is not None}
        faults_log.append(d)
        if f.type == "actuator_failure":
            failures.append((part_of[f.actuator], f.index, f.time_s, f.detection_delay_s))
    return ClosedLoop(sc.plant, sc.x0, sc.dt_s, controllers=ctrls, navigation=nav,
                      allocation=_allocation(sc), hardware=_hardware(sc),
                      environment=sc.environment, guidance=guidance, substeps=sc.substeps,
                      failures=failures, record_every=sc.record_every, faults_log=faults_log)

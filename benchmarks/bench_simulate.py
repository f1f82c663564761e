"""Closed-loop simulation speed: simulated seconds per wall second (issue 8 item 7).

Case: the B2 spacecraft (J = [[10, 0.2, -0.1], [0.2, 12, 0.15], [-0.1, 0.15, 8]] kg m^2) with
the B2 wheel pyramid (Js = 0.01 kg m^2, |tau| <= 0.1 N m, |h| <= 2 N m s), a 60 deg slew about
[1, 1, 1] then an inertial hold, perfect navigation, for one orbit (5700 s; --duration to
shorten). Truth: RK4 at 0.02 s on both sides.

* attopt PD through ``attopt simulate``'s code path: problems/sim_bench_pd_orbit.yaml (the same
  case: mrpFeedback at 10 Hz, the QP wheel allocator, wheel hardware limits, recorded at 1 Hz)
  loaded and flown by attopt.simulation.run.simulate (loop construction and the fast path's
  compilation included in the time); the periods whose loop body is closed form run compiled
  in chunks (attopt.simulation.fastpath), the saturated ones through Python and the QP;
* the same with the fast path off (every period through the Python loop; one repeat: slow);
* attopt NMPC-RTI at 2 Hz (N = 20, dt = 0.5 s, the default QP backend -- ``auto``: the generated
  C engine where a compiler is found, else DAQP; the engine used is printed), loop at 2 Hz with
  25 RK4 sub-steps;
* Basilisk: spacecraft + reactionWheelStateEffector (RK4 0.02 s) + simpleNav + inertial3D +
  attTrackingError + mrpFeedback + rwMotorTorque at 10 Hz (the cross-checked configuration of
  tests/test_crosscheck_basilisk_loop.py), skipped if Basilisk is not installed.

Targets: PD at least 2x Basilisk's speed; NMPC-RTI at least 100x faster than real time.
Run:  python benchmarks/bench_simulate.py [--duration 5700] [--repeat 3]
Timing: time.perf_counter around each run -- for the ``attopt simulate`` rows the loading, loop
construction and fast-path compilation are included (above); the NMPC controller is built before
its clock starts; Basilisk's own wall time excludes its InitializeSimulation. Median and best of
the repeats. The machine may be shared: figures are then pessimistic.
"""
from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

import numpy as np

from attopt.actuators.wheels import WheelArraySpec, wheel_part
from attopt.dynamics.plant import assemble_plant
from attopt.dynamics.quaternion import quat_angle, quat_error
from attopt.dynamics.rigid_body import RigidBodySpec
from attopt.mpc.nmpc.b2 import B2_AXES, B2_INERTIA, b2_target
from attopt.simulation.controllers import HoldGuidance, MRPFeedback
from attopt.simulation.hardware import ActuatorHardware
from attopt.simulation.loop import ClosedLoop, TorqueAllocation
from attopt.simulation.navigation import TruthNavigation

J, A = B2_INERTIA, B2_AXES            # the B2 spacecraft and wheel pyramid
JS, TMAX, HMAX = 0.01, 0.1, 2.0
K, P = 1.6, 6.0
Q_T = b2_target()                      # 60 deg about [1, 1, 1]/sqrt(3)


def _plant():
    spec = WheelArraySpec(axes_B=A, spin_inertia_kg_m2=JS, max_torque_Nm=TMAX,
                          max_momentum_Nms=HMAX)
    return spec, assemble_plant(RigidBodySpec(J), [wheel_part(spec)])


def _hw(plant, spec):
    b = plant.u_layout.blocks[0]
    return {"wheels": ActuatorHardware("wheels", "tau_w", spec, np.array(b.lower),
                                       np.array(b.upper))}


SCENARIO = os.path.join(os.path.dirname(__file__), "..", "problems", "sim_bench_pd_orbit.yaml")


def _scenario(duration):
    import dataclasses

    from attopt.scenario.loader import load_any_scenario
    return dataclasses.replace(load_any_scenario(SCENARIO), duration_s=float(duration))


def run_pd_simulate(duration):
    from attopt.simulation.run import simulate
    sc = _scenario(duration)
    t0 = time.perf_counter()
    r = simulate(sc)
    el = time.perf_counter() - t0
    fp = r.counters["fast_path"]
    return el, float(np.rad2deg(r.err_point_rad[-1])), (
        f"fast path: {fp['periods']} of {r.counters['loop_periods']} periods compiled, "
        f"{fp['rejected']} rejections")


def run_pd_python(duration):
    from attopt.simulation.build import make_loop
    sc = _scenario(duration)
    t0 = time.perf_counter()
    loop = make_loop(sc)
    loop.fast_path = False
    r = loop.run(duration)
    return time.perf_counter() - t0, float(np.rad2deg(r.err_point_rad[-1]))


def run_pd_pinv(duration):
    spec, plant = _plant()
    x0 = np.r_[0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0.0]
    g = HoldGuidance(Q_T)
    c = MRPFeedback(K, P, inertia_B=J, guidance=g, rate_hz=10, wheel_axes_B=A)
    loop = ClosedLoop(plant, x0, 0.1, controllers=[c], navigation=TruthNavigation(plant),
                      allocation=TorqueAllocation("pinv", spec), hardware=_hw(plant, spec),
                      guidance=g, substeps=5, record_every=10)
    t0 = time.perf_counter()
    r = loop.run(duration)
    return time.perf_counter() - t0, float(np.rad2deg(r.err_point_rad[-1]))


def run_nmpc(duration):
    from attopt.mpc.nmpc import NMPC, AttitudeReference
    from attopt.mpc.nmpc.b2 import b2_spec
    from attopt.simulation.nmpc import NMPCController
    spec, plant = _plant()
    x0 = np.r_[0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0.0]
    ctrl = NMPCController(NMPC(plant, b2_spec(), AttitudeReference(Q_T)))
    run_nmpc.engine = getattr(ctrl.nmpc.qp_backend, "value", ctrl.nmpc.qp_backend)
    loop = ClosedLoop(plant, x0, 0.5, controllers=[ctrl], navigation=TruthNavigation(plant),
                      hardware=_hw(plant, spec), guidance=HoldGuidance(Q_T), substeps=25,
                      record_every=2)
    t0 = time.perf_counter()
    r = loop.run(duration)
    return time.perf_counter() - t0, float(np.rad2deg(r.err_point_rad[-1]))


def run_basilisk(duration):
    from attopt.dynamics.quaternion import quat_from_mrp
    from attopt.simulation.basilisk import basilisk_wheel_pd
    _, sig, _, _, wall = basilisk_wheel_pd(J, A, JS, K, P, Q_T, u_max=TMAX, h_max=HMAX,
                                           dt_dyn=0.02, dt_fsw=0.1, t_end=duration,
                                           record_dt=1.0)
    return wall, float(np.rad2deg(quat_angle(quat_error(Q_T, quat_from_mrp(sig[-1])))))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5700.0, help="simulated seconds")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    print(f"closed-loop speed, {args.duration:g} s simulated, {args.repeat} repeats; "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpu, "
          f"load {os.getloadavg()[0]:.1f}")
    cases = [("attopt simulate PD (10 Hz, QP alloc.)", run_pd_simulate),
             ("  same, fast path off (Python loop)", run_pd_python),
             ("attopt ClosedLoop PD (10 Hz, pinv alloc.)", run_pd_pinv),
             ("attopt NMPC-RTI (2 Hz)", run_nmpc)]
    try:
        import Basilisk  # noqa: F401
        cases.append(("Basilisk mrpFeedback + rwMotorTorque (10 Hz)", run_basilisk))
    except ImportError:
        print("Basilisk not installed: its row is skipped")
    rows = {}
    for name, fn in cases:
        times, note = [], ""
        for _ in range(1 if fn is run_pd_python else args.repeat):
            out = fn(args.duration)
            el, final = out[0], out[1]
            note = out[2] if len(out) > 2 else ""
            times.append(el)
        med = float(np.median(times))
        rows[name] = med
        print(f"  {name:48s} median {med:8.3f} s  best {min(times):8.3f} s  -> "
              f"{args.duration / med:9.1f} x real time   (final error {final:.2e} deg)"
              + (f"\n      {note}" if note else ""))
    b = rows.get("Basilisk mrpFeedback + rwMotorTorque (10 Hz)")
    if b:
        for name in ("attopt simulate PD (10 Hz, QP alloc.)", "  same, fast path off (Python loop)",
                     "attopt ClosedLoop PD (10 Hz, pinv alloc.)"):
            print(f"  {name}: {b / rows[name]:.2f} x Basilisk's speed (target >= 2)")
    n = rows["attopt NMPC-RTI (2 Hz)"]
    print(f"  NMPC-RTI: {args.duration / n:.1f} x real time (target >= 100); QP engine "
          f"{getattr(run_nmpc, 'engine', '?')}")


if __name__ == "__main__":
    main()

# Closed loop benchmark case (benchmarks/bench_simulate.py, BENCHMARKS.md B2 spacecraft and
# wheels): 60 deg slew about [1,1,1] then an inertial hold for one orbit, Basilisk's
# mrpFeedback PD law at 10 Hz, perfect navigation, wheel torques by the QP allocator,
# RK4 at 0.02 s, recorded at 1 Hz. The same case is flown in Basilisk by the benchmark.
# Run:  attopt simulate problems/sim_bench_pd_orbit.yaml --out out/sim_bench_pd_orbit
name: sim_bench_pd_orbit
description: 4-RW pyramid, 60 deg slew then hold for one orbit, mrpFeedback PD at 10 Hz
seed: 1
duration_s: 5700
orbit: {altitude_km: 550, inclination_deg: 97.6, raan_deg: 40, arg_latitude_deg: 60}
spacecraft:
  inertia_kg_m2: [[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]]
actuators:
  - type: reaction_wheels
    preset: pyramid4
    spin_inertia_kg_m2: 0.01
    max_torque_Nm: 0.1
    max_momentum_Nms: 2.0
initial:
  attitude: {quaternion: [0, 0, 0, 1]}
  wheel_momentum_Nms: [0, 0, 0, 0]
manoeuvre:
  type: slew
  target: {attitude: {axis: [1, 1, 1], angle_deg: 60}}
controller:
  type: pd
  rate_hz: 10
  pd: {K_Nm: 1.6, P_Nms: 6.0}
estimator:
  navigation: truth
simulation: {rate_hz: 10, max_step_s: 0.02}
output: {record_rate_hz: 1, settle_s: 300, pointing_requirement_deg: 0.01}

# Closed loop: 60 deg slew about [1,1,1] with a 4-wheel pyramid under Basilisk's mrpFeedback PD
# law (perfect navigation), wheel torques by the QP allocator. The spacecraft and wheels are
# those of problems/rw_pyramid_min_time.yaml (BENCHMARKS.md B2) with larger wheels.
# Run:  attopt simulate problems/sim_rw_slew_pd.yaml --out out/sim_rw_slew_pd
name: sim_rw_slew_pd
description: 4-RW pyramid, 60 deg slew, mrpFeedback PD at 10 Hz, perfect navigation
seed: 1
duration_s: 300
orbit: {altitude_km: 550, inclination_deg: 97.6, raan_deg: 40, arg_latitude_deg: 60}
spacecraft:
  inertia_kg_m2: [[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]]
actuators:
  - type: reaction_wheels
    preset: pyramid4
    spin_inertia_kg_m2: 0.01
    max_torque_Nm: 0.1
    max_momentum_Nms: 1.0
    saturation_speed_rpm: 6000
initial:
  attitude: {quaternion: [0, 0, 0, 1]}
  wheel_momentum_Nms: [0, 0, 0, 0]
manoeuvre:
  type: slew
  target: {attitude: {axis: [1, 1, 1], angle_deg: 60}}
controller:
  type: pd
  rate_hz: 10
  pd: {K_Nm: 1.6, P_Nms: 4.0}
estimator:
  navigation: truth
simulation: {rate_hz: 10, max_step_s: 0.02}
output: {record_rate_hz: 10, settle_s: 150, pointing_requirement_deg: 0.01}

# Closed loop: a 60 deg slew about z with the 4-CMG pyramid of problems/cmg_pyramid_slew.yaml
# (skew 54.73 deg, 5 N m s rotors, gimbal rates <= 30 deg/s) under mrpFeedback; the gimbal
# rates come from the CMG allocator linearised at the current gimbal angles (direction-
# preserving scaling near singular sets). Perfect navigation.
# Run:  attopt simulate problems/sim_cmg_slew.yaml --out out/sim_cmg_slew
name: sim_cmg_slew
description: 4-CMG pyramid, 60 deg slew about z, mrpFeedback at 10 Hz, QP gimbal-rate allocation
seed: 2
duration_s: 150
orbit: {altitude_km: 550, inclination_deg: 97.6, raan_deg: 40, arg_latitude_deg: 60}
spacecraft:
  inertia_kg_m2: [100.0, 120.0, 80.0]
actuators:
  - type: cmg
    preset: pyramid4
    skew_angle_deg: 54.73
    rotor_momentum_Nms: 5.0
    max_gimbal_rate_deg_s: 30
initial:
  attitude: {quaternion: [0, 0, 0, 1]}
  gimbal_angles_deg: [0, 0, 0, 0]
manoeuvre:
  type: slew
  target: {attitude: {axis: [0, 0, 1], angle_deg: 60}}
controller:
  type: pd
  rate_hz: 10
  pd: {K_Nm: 14.0, P_Nms: 50.0}
estimator:
  navigation: truth
simulation: {rate_hz: 10, max_step_s: 0.02}
output: {record_rate_hz: 10, settle_s: 115, pointing_requirement_deg: 0.01}

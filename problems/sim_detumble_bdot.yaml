# Closed loop: a 3U CubeSat tumbling at 10 deg/s detumbled by B-dot (m = -k dB/dt from
# successive field samples) with 0.2 A m^2 torque rods, along a 500 km, 51.6 deg orbit. B-dot's terminal inertial rate is about
# twice the field's rotation rate seen from the body (~2 x orbit rate = 0.13 deg/s): the rate
# drops below 0.1 deg/s after ~1500 s and then stays within 0.2 deg/s.
# Run:  attopt simulate problems/sim_detumble_bdot.yaml --out out/sim_detumble
name: sim_detumble_bdot
description: 3U CubeSat, 10 deg/s tumble, B-dot at 1 Hz with 0.2 A m^2 rods, tilted-dipole field
seed: 3
duration_s: 6000
orbit: {altitude_km: 500, inclination_deg: 51.6, raan_deg: 10, arg_latitude_deg: 0}
spacecraft:
  inertia_kg_m2: [0.035, 0.036, 0.008]
actuators:
  - type: magnetorquers
    max_dipole_Am2: 0.2
initial:
  attitude: {quaternion: [0, 0, 0, 1]}
  rate_deg_s: [6.0, -5.0, 6.0]        # |omega| = 9.8 deg/s
manoeuvre:
  type: detumble
controller:
  type: bdot
  rate_hz: 1
  bdot: {gain_Am2_s_T: 1.0e+6}
estimator:
  navigation: truth                 # the controller uses the true field in B
environment:
  gravity_gradient: true
  residual_dipole_Am2: [0.001, 0.001, 0.002]
simulation: {rate_hz: 1, max_step_s: 0.05}
output: {record_rate_hz: 1, settle_s: 3000}

# Closed loop: the B2 60 deg slew (BENCHMARKS.md: 4-wheel pyramid, |tau_w| <= 0.1 N m,
# |h_w| <= 2 N m s) flown by the NMPC (real-time iteration at 2 Hz, horizon 20 x 0.5 s, DAQP)
# commanding the wheel torques directly, with gyro + star tracker + MEKF navigation.
# Run:  attopt simulate problems/sim_rw_slew_nmpc.yaml --out out/sim_rw_slew_nmpc
name: sim_rw_slew_nmpc
description: 4-RW pyramid 60 deg slew, NMPC-RTI at 2 Hz, gyro + star tracker + MEKF
seed: 5
duration_s: 120
orbit: {altitude_km: 550, inclination_deg: 97.6, raan_deg: 40, arg_latitude_deg: 60,
        epoch_jd: 2461023.5}
spacecraft:
  inertia_kg_m2: [[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]]
actuators:
  - type: reaction_wheels
    axes_B: [[-0.57735027, -0.57735027, 0.57735027], [0.57735027, -0.57735027, 0.57735027],
             [0.57735027, 0.57735027, 0.57735027], [-0.57735027, 0.57735027, 0.57735027]]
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
  type: nmpc
  rate_hz: 2
  nmpc:
    horizon: {intervals: 20, dt_s: 0.5}
    weights: {attitude: 100, rate: 10, input: 1, terminal_attitude: 1000, terminal_rate: 100}
    solver: {type: rti, qp_backend: auto}
sensors:
  gyro: {rate_hz: 10, arw_rad_sqrt_s: 1.0e-5, rrw_rad_s_sqrt_s: 1.0e-8, bias_deg_h: [2, -1, 3]}
  star_tracker: {rate_hz: 2, boresight_B: [0, 0, 1], sigma_cross_arcsec: 5,
                 sigma_roll_arcsec: 40, max_rate_deg_s: 6, earth_exclusion_deg: 10}
estimator:
  navigation: mekf
  mekf: {initial_error_deg: 0.5, sigma0_att_deg: 1, sigma0_bias_deg_h: 10}
simulation: {rate_hz: 10, max_step_s: 0.02}
output: {record_rate_hz: 10, settle_s: 60, pointing_requirement_deg: 0.02}

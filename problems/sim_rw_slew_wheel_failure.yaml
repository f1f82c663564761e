# Closed loop: the 60 deg pyramid slew of sim_rw_slew_pd.yaml flown with gyro + star tracker +
# MEKF navigation, and wheel 1 (index 0) failing 20 s into the slew: from then on its motor
# delivers nothing; the allocator is reconfigured to the three remaining wheels 0.5 s later
# (FDIR), which still span the three body axes. Motor commands quantised to 0.1 mN m and held
# one sample late.
# Run:  attopt simulate problems/sim_rw_slew_wheel_failure.yaml --out out/sim_rw_failure
name: sim_rw_slew_wheel_failure
description: 4-RW pyramid 60 deg slew, mrpFeedback + MEKF, wheel 1 fails at t = 20 s
seed: 11
duration_s: 300
orbit: {altitude_km: 550, inclination_deg: 97.6, raan_deg: 40, arg_latitude_deg: 60,
        epoch_jd: 2461023.5}
spacecraft:
  inertia_kg_m2: [[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]]
actuators:
  - type: reaction_wheels
    preset: pyramid4
    spin_inertia_kg_m2: 0.01
    max_torque_Nm: 0.1
    max_momentum_Nms: 1.0
    saturation_speed_rpm: 6000
    viscous_friction_Nms: 1.0e-6
    coulomb_friction_Nm: 1.0e-4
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
hardware:
  - {actuator: reaction_wheels, delay_samples: 1, lsb: 1.0e-4}
faults:
  - {type: actuator_failure, actuator: reaction_wheels, index: 0, time_s: 20, detection_delay_s: 0.5}
sensors:
  gyro: {rate_hz: 10, arw_rad_sqrt_s: 1.0e-5, rrw_rad_s_sqrt_s: 1.0e-8, bias_deg_h: [2, -1, 3]}
  star_tracker: {rate_hz: 2, boresight_B: [0, 0, 1], sigma_cross_arcsec: 5,
                 sigma_roll_arcsec: 40, max_rate_deg_s: 4, earth_exclusion_deg: 10}
estimator:
  navigation: mekf
  mekf: {initial_error_deg: 0.5, sigma0_att_deg: 1, sigma0_bias_deg_h: 10}
simulation: {rate_hz: 10, max_step_s: 0.02}
output: {record_rate_hz: 10, settle_s: 150, pointing_requirement_deg: 0.01}

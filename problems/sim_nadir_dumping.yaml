# Closed loop: nadir pointing for one orbit with a 4-wheel pyramid under mrpFeedback (tracking
# the LVLH frame, its rate and acceleration fed forward) and magnetic momentum dumping beside it
# (cross-product law, the wheels cancel the rods' torque). A body-fixed disturbance torque and a
# residual dipole load the wheels; gravity gradient uses the total inertia (rotors included).
# Gyro + star tracker + magnetometer + MEKF navigation.
# Run:  attopt simulate problems/sim_nadir_dumping.yaml --out out/sim_nadir
name: sim_nadir_dumping
description: nadir pointing, 1 orbit, 4-RW pyramid + 5 A m^2 rods, momentum dumping, MEKF
seed: 7
duration_s: 5700
orbit: {altitude_km: 550, inclination_deg: 97.6, raan_deg: 40, arg_latitude_deg: 0,
        epoch_jd: 2461023.5}
spacecraft:
  inertia_kg_m2: [[10.0, 0.2, -0.1], [0.2, 12.0, 0.15], [-0.1, 0.15, 8.0]]
actuators:
  - type: reaction_wheels
    preset: pyramid4
    spin_inertia_kg_m2: 0.01
    max_torque_Nm: 0.05
    max_momentum_Nms: 0.5
  - type: magnetorquers
    max_dipole_Am2: 5.0
initial:
  attitude: {quaternion: [0.297157, -0.643433, 0.208538, 0.673947]}  # LVLH at t = 0, 2 deg off about x
  rate_deg_s: [0.0, -0.0627, 0.0]                # the orbit rate about -y
  wheel_momentum_Nms: [0.05, -0.05, 0.05, 0.05]
manoeuvre:
  type: nadir
controller:
  type: pd
  rate_hz: 2
  pd: {K_Nm: 0.4, P_Nms: 4.0}
  momentum_dumping: {gain_per_s: 0.002, rate_hz: 1}
environment:
  gravity_gradient: true
  residual_dipole_Am2: [0.02, -0.01, 0.03]
  disturbance_Nm: [2.0e-5, -1.0e-5, 1.5e-5]
sensors:
  gyro: {rate_hz: 2, arw_rad_sqrt_s: 1.0e-5, rrw_rad_s_sqrt_s: 1.0e-8, bias_deg_h: [2, -1, 3]}
  star_tracker: {rate_hz: 1, boresight_B: [0, 0, -1], sigma_cross_arcsec: 5,
                 sigma_roll_arcsec: 40, earth_exclusion_deg: 10}
  magnetometer: {rate_hz: 1, sigma_nT: 100}
estimator:
  navigation: mekf
  mekf: {initial_error_deg: 1, sigma0_att_deg: 2, sigma0_bias_deg_h: 10}
simulation: {rate_hz: 2, max_step_s: 0.05}
output: {record_rate_hz: 1, settle_s: 600, pointing_requirement_deg: 0.05}

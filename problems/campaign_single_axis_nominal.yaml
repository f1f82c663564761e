# Nominal of the single-axis campaigns: rest-to-rest 90 deg about the principal z axis,
# J_z = 2 kg m^2, |tau_z| <= 0.5 N m (x and y torques 1e-6 N m: the optimum is single-axis).
# Closed form (bang-bang): t_f = 2 sqrt(theta J_z / u) = 5.01326 s.
name: single_axis_90
description: Single-axis 90 deg rest-to-rest slew about principal z (closed-form optimum)
spacecraft:
  inertia_kg_m2: [3.0, 3.0, 2.0]
actuators:
  - type: body_torque
    max_torque_Nm: [1.0e-6, 1.0e-6, 0.5]
initial:
  attitude: {quaternion: [0, 0, 0, 1]}
  rate_rad_s: [0, 0, 0]
final:
  attitude: {axis: [0, 0, 1], angle_deg: 90}
  rate_rad_s: [0, 0, 0]
objective:
  type: minimum_time
solver:
  intervals: 20
  multistart: 1

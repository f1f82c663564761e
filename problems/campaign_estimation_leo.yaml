# Attitude-estimation Monte Carlo of problems/estimation_leo_slew.yaml (SSO, slow roll, gyro +
# star tracker + Sun sensor + magnetometer, MEKF starting 60 deg off): dispersed gyro biases,
# star-tracker mounting (0.05 deg RMS misalignment), initial attitude, magnetometer noise; each
# run has its own sensor-noise seed (reseed). Requirement: the post-settle RMS attitude error
# below 30 arcsec for 99 % of the runs at 90 % confidence.
# Run:  attopt campaign problems/campaign_estimation_leo.yaml --out out/mc_est
name: estimation_leo_mc
description: MEKF along an SSO slew with dispersed biases, mounting, initial attitude and noise
nominal: estimation_leo_slew.yaml
kind: estimate
seed: 314159
runs: 300
overrides:
  duration_s: 900
dispersions:
  sensors.gyro.bias_deg_h:
    type: normal
    sigma: [3.0, 3.0, 3.0]
  sensors.star_tracker.boresight_B:
    type: random_rotation
    rms_deg: 0.05
  attitude.q0_BN:
    type: random_rotation
    rms_deg: 10.0
  sensors.magnetometer.sigma_nT:
    type: uniform
    low: 50.0
    high: 300.0
requirements:
  - name: RMS attitude error after settle
    figure: att_err_rms_arcsec
    max: 30.0
    percentile: 99
    confidence: 0.9

# Closed-loop Monte Carlo of problems/sim_rw_slew_pd.yaml (60 deg slew, 4-wheel pyramid,
# mrpFeedback PD at 10 Hz): dispersed inertia (principal moments 5 %, axes 1 deg RMS), initial
# attitude error (2 deg RMS about the nominal start), wheel torque capability, wheel
# misalignment, and each wheel failing with probability 2 % at a random time in the first 100 s.
# The flight software (PD gyroscopic term, QP allocator) knows the nominal spacecraft and
# wheels (flight_software: nominal, the default): the dispersions change the truth only.
# Requirement: pointing error after settle <= 0.05 deg for 99.73 % of the runs at 90 %
# confidence (a zero-failure demonstration needs 852 runs).
# Run:  attopt campaign problems/campaign_rw_slew_pd.yaml --runs 852 --out out/mc_rw_pd
name: rw_slew_pd_mc
description: 60 deg PD slew with a 4-wheel pyramid, dispersed inertia/attitude/wheels/failures
nominal: sim_rw_slew_pd.yaml
kind: simulate
seed: 20261216
runs: 200
overrides:
  faults: []
dispersions:
  spacecraft.inertia_kg_m2:
    type: inertia
    moments_sigma_fraction: 0.05
    truncate_sigmas: 3
    axes_rms_deg: 1.0
  initial.attitude:
    type: random_rotation
    rms_deg: 2.0
  actuators[0].max_torque_Nm:
    type: truncated_normal
    sigma_fraction: 0.05
    truncate_sigmas: 3
  faults:
    type: failure
    probability: 0.02
    append: {type: actuator_failure, actuator: reaction_wheels}
    items: [0, 1, 2, 3]
    item_key: index
    onset_low_s: 0
    onset_high_s: 100
    onset_key: time_s
requirements:
  - name: pointing after settle
    figure: pointing_err_max_deg
    max: 0.05
    percentile: 99.73
    confidence: 0.9
  - name: settled by 120 s
    figure: settle_time_s
    max: 120
    percentile: 95
    confidence: 0.9
output:
  history_points: 300

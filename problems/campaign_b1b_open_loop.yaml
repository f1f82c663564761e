# Dispersed inertia against a fixed optimal slew: the B1b minimum-time solution (150 deg about
# x, J = diag(5621, 4547, 2364) kg m^2, |u_i| <= 50 N m, t_f = 28.63 s) is solved once for the
# nominal inertia and its bang-bang torque history flown open loop on each drawn spacecraft.
# The figures say how far the open-loop slew misses the target when the inertia is off by its
# uncertainty (principal moments 3 % 1-sigma, principal axes 1 deg RMS), i.e. what the
# closed-loop controller has to take out at the end of the manoeuvre. 100 runs (seed 1993):
# miss 8.8 deg mean, 7.5 deg median, 26.9 deg worst, residual rate 0.89 deg/s mean -- the
# requirements below fail, which is the point: an open-loop optimal slew needs feedback.
# Run:  attopt campaign problems/campaign_b1b_open_loop.yaml --out out/mc_b1b
name: b1b_open_loop_inertia
description: B1b optimal slew flown open loop on dispersed inertias
nominal: b1b_asymmetric_150.yaml
kind: slew
slew: {mode: open_loop}
seed: 1993
runs: 500
dispersions:
  spacecraft.inertia_kg_m2:
    type: inertia
    moments_sigma_fraction: 0.03
    truncate_sigmas: 3
    axes_rms_deg: 1.0
requirements:
  - name: open-loop miss within the fine-pointing capture range
    figure: final_attitude_error_deg
    max: 10.0
    percentile: 99.73
    confidence: 0.9
  - name: residual rate the controller can absorb
    figure: final_rate_deg_s
    max: 0.5
    percentile: 99
    confidence: 0.9

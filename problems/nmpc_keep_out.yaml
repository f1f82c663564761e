# A regulating controller with a soft Sun keep-out cone and a body-rate limit.
name: nmpc_keep_out
horizon: {intervals: 20, dt_s: 0.5}
weights: {attitude: 100, rate: 10, input: 1, terminal_attitude: 1000, terminal_rate: 100,
          states: {h_w: 0.01}}
solver: {type: sqp_gauss_newton, qp_backend: auto, max_iterations: 30, tolerance: 1.0e-8}
constraints:
  max_rate_deg_s: 2.0
  keep_out:
    - {name: sun, boresight_B: [0, 0, 1], direction_N: [1, 0, 0], half_angle_deg: 30,
       margin_deg: 1}
soft_constraints: {penalty: 1.0e4, quadratic: 1.0e-2}
fallback: {rate_gain_1_s: 0.2, max_shifted_steps: 5}

# Benchmark B2 (shared/BENCHMARKS.md): RW4-NMPC controller settings; the plant is attopt.mpc.nmpc.b2.
name: nmpc_b2
description: four-wheel pyramid, N = 20 x 0.5 s, RK4 one step per interval, real-time iteration
horizon:
  intervals: 20
  dt_s: 0.5
  rk4_substeps: 1
weights:
  attitude: 100
  rate: 10
  input: 1
  terminal_attitude: 1000
  terminal_rate: 100
solver:
  type: rti
  qp_backend: auto     # generated C where a compiler is found, else daqp

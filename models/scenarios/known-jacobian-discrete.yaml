# The known-Jacobian case (known-jacobian.yaml: arm, trajectory (50), gains, seed) with a
# discrete plant: MultibodyPlant time_step = 1 ms. Frozen 2026-12-16 before comparing.
# Integrating design chosen from measurements (20 s runs, real-time factors on the shared
# 2-core machine): Radau3 with the continuous controller restarts at every plant step
# (0.7-1.1x real time); continuous controller + fixed-step explicit Euler / RK2 / RK3
# ~3-4.7x; the sampled controller (period_s = 1 ms, one controller update per plant step)
# + explicit Euler for the quadrature 3.3-6.2x, and its int_e2 / int_tau2 are closest to
# the continuous plant's (-0.01 % / +0.01 % over 20 s).
name: known-jacobian-discrete
law: !Known {}
controller: afl
duration_s: 60.0
seed: 0
robot:
  variant: 2dof
  q0: [0.0, 1.5707963267948966]
  v0: [0.0, 0.0]
  time_step: 0.001
trajectory:
  kind: paper
  x0: [0.65, 0.25]
gains:
  K_r: [50.0, 20.0]
  alpha: [8.0, 7.6]
  Gamma_w: 1.0
  Gamma_delta: 0.02
  Gamma_p: 0.07
  k_w: 0.002
  k_delta: 0.8
  k_p: 0.5
  rules_per_input: [3, 3]
  input_scaling: []
  w0_range: [-1.0, 1.0]
  p0_range: [-1.0, 1.0]
  delta0_range: [0.1, 1.0]
  w0_zero: false
  projection:
    w_max: 100.0
    w_layer: 5.0
    p_max: 10.0
    p_layer: 0.5
    delta_min: 0.05
    delta_max: 10.0
    delta_layer: 0.05
  min_sigma_J: 0.01
simulator:
  # 2026-12-16 (CHANGELOG): nothing continuous is left to integrate (the sampled controller
  # keeps [int |e|^2, int |tau|^2] in its discrete state); the simulator steps event to event
  # and these settings only apply if a continuous system is added
  integration_scheme: explicit_euler
  accuracy: 0.001
  max_step_size: 0.001
  use_error_control: false
max_task_error_m: 0.5
# 2026-12-16 (CHANGELOG): the time series logged every 10 ms, not after every 1 ms plant step
# (per-step logging of six Python ports was ~40 % of the run's cost; int_e2, int_tau2 and the
# final error are unchanged, tests/test_closed_loop.py)
log_period_s: 0.01
sim_to_real:
  # the controller sampled at the plant's rate (the paper's 1 kHz), adaptation by forward
  # Euler over a sample; no sensors or saturation (the ideal loop, discretized)
  period_s: 0.001
  delay_samples: 0
  adaptation_scheme: euler

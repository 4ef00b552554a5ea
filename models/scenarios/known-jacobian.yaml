# Section VI, known-Jacobian case: the 2-DOF arm (joint 1 locked), trajectory (50),
# the paper's gains and adaptation gains. Frozen 2026-12-13 before any comparison;
# every later change is logged in CHANGELOG.md with its reason.
name: known-jacobian
law: !Known {}
controller: afl
duration_s: 60.0
seed: 0
robot:
  variant: 2dof
  q0: [0.0, 1.5707963267948966]
  v0: [0.0, 0.0]
  time_step: 0.0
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
  integration_scheme: radau3
  accuracy: 0.001
  max_step_size: 0.5
  use_error_control: true
max_task_error_m: 0.5

# Section VI, known-Jacobian case in sim-to-real mode: the frozen known-jacobian scenario
# (same plant, gains, trajectory, seed) with the experiment's hardware effects switched on:
# 1 kHz sampled controller (Simulink rate, zero-order hold, explicit-Euler adaptation),
# 12-bit encoders (AS5045), joint velocity from a filtered backward difference of the
# quantized positions (10 Hz first-order low-pass; chosen 2026-12-13 from a 10 s sweep of
# 10/20/50/100/200 Hz as the cut-off with the lowest int_e2 and int_tau2, see the issue-7
# note), torque limit 78.2e-3 N m x 100 = 7.82 N m (Table I). No computation delay: a
# one-sample delay at 1 kHz destabilizes this loop (issue-7 note). The plant is integrated
# by error-controlled RK3 between the 1 ms events.
name: known-jacobian-sim-to-real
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
  integration_scheme: runge_kutta3
  accuracy: 0.001
  max_step_size: 0.1
  use_error_control: true
max_task_error_m: 0.5
sim_to_real:
  period_s: 0.001
  delay_samples: 0
  adaptation_scheme: euler
  encoder: true
  encoder_bits: 12
  velocity_estimator: true
  velocity_cutoff_hz: 10.0
  torque_saturation: true
  motor_nominal_torque_Nm: 0.0782
  gear_ratio: 100.0

# Section V, uncertain-Jacobian case on a persistently exciting path: the uncertain-jacobian
# scenario (same arm, gains, adaptation gains, l_hat(0) = 0.5 m, box, margins) with the
# trajectory replaced by a circle of radius 0.1 m about (0.55, 0.25) m at 1 rad/s, starting
# at the arm's initial tip position (0.65, 0.25) m. Along it the elbow stays in
# q_2 in [1.41, 2.35] rad (sigma_min(J_hat) >= 0.052 over the whole box there, far from the
# 0.01 guard) and lambda_min(int_0^60 W_J^T W_J dt) = 3.68 rad^2/s on the desired path
# (safl.analysis.runs.excitation.desired_path_gramian), against 0.052 on trajectory (50).
# Gamma_J = 10 I chosen from that number before any comparison: the quasi-static contraction
# exponent min(Gamma_J) lambda_min / max(alpha) = 10 * 3.68 / 8 = 4.6 >= 4, i.e. a predicted
# relative link-length error of about 0.67 * exp(-4.6) ~ 0.007, a margin of 7 under the 0.05
# target for what the first-order estimate leaves out. Frozen before any comparison; every
# later change is logged in CHANGELOG.md with its reason.
name: uncertain-jacobian-pe
law: !Uncertain
  kinematic_adaptation:
    Gamma_J: [10.0, 10.0]
    l_hat0: [0.5, 0.5]
    l_min: 0.1
    l_max: 1.0
    layer: 0.02
    min_sigma_J_hat: 0.01
controller: afl
duration_s: 60.0
seed: 0
robot:
  variant: 2dof
  q0: [0.0, 1.5707963267948966]
  v0: [0.0, 0.0]
  time_step: 0.0
trajectory:
  kind: circle
  center: [0.55, 0.25]
  radius: 0.1
  rate: 1.0
  phase: 0.0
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

# Universal Robots UR5, full pose of the flange through its wrist singularity: all 6 joints,
# as ur5-pose, on a path that turns the tool axis (the flange's z) onto the axis of the shoulder and elbow joints (joints
# 2-4), where wrist 2 (q5) is 0 and the axes of wrists 1 and 3 align: the UR5's wrist
# singularity; the hand holds that orientation while the flange circles, so the path passes
# through it (sigma_min(J) down to about 1e-4, far below the guard min_sigma_J = 0.01). With the singularity-robust inverse (dls_epsilon > 0: damped least
# squares, lambda^2 = dls_lambda_max^2 (1 - (sigma / dls_epsilon)^2) below dls_epsilon; outside
# the proof, docs/pose.md) the run completes; with dls_epsilon = 0 the guard stops it with one
# line. The held orientation's configuration has wrist 1 (q4) beyond the URDF's -pi limit (the
# UR5's own range is +-2 pi; the continuous plant does not stop at limits), so every controller
# reports a negative min_joint_limit_margin_rad on this path. Frozen before any comparison; later
# changes are logged in CHANGELOG.md.
#
# q(0), gains and network: those of ur5-pose (the same rule). Damping: dls_epsilon = 0.04 (the
# sigma_min of wrist 2 at 0.12 rad from singular), dls_lambda_max = 0.04 (the largest damped
# gain sigma / (sigma^2 + lambda^2) is 1 / (2 lambda) = 12.5 rad per metre of task error),
# chosen by that rule before any run.
name: ur5-pose-near-singular
law: !Known {}
controller: afl
duration_s: 30.0
seed: 0
robot:
  variant: ur5
  q0: []
  v0: []
  time_step: 0.0
  task: pose
  characteristic_length_m: 1.0
# Trajectory: the flange's position on a circle of radius 5 cm at 0.5 rad/s in the world y-z
# plane about p(q0) (as ur5-pose, 1 s smooth start); the orientation slerps from the measured
# start to Q_target from t = 2 s over 8 s (quintic in time, at rest at both ends), then holds it.
# Q_target puts the tool axis on the joint-2 axis of the held configuration: the shoulder (q1)
# turns with the orientation, so it was found by a fixed point (start from the tool axis onto
# the joint-2 axis at q0, run, realign onto the joint-2 axis of the final configuration: one
# step left wrist 2 at 0.0026 rad), before any comparison of controllers.
trajectory:
  kind: circle
  center: [0.6099, 0.1092, 0.2502]
  axis_u: [0.0, 1.0, 0.0]
  axis_v: [0.0, 0.0, 1.0]
  radius: 0.05
  rate: 0.5
  phase: 0.0
  smooth_start_s: 1.0
  orientation:
    kind: target
    quaternion_wxyz: [0.547182, -0.448308, 0.546827, 0.447874]
    start_s: 2.0
    duration_s: 8.0
gains:
  K_r: [12.99, 20.0, 7.07, 2.0, 2.07, 2.0]
  alpha: [8.0, 8.0, 8.0, 8.0, 8.0, 8.0]
  Gamma_w: 1.0
  Gamma_delta: 0.02
  Gamma_p: 0.07
  k_w: 0.002
  k_delta: 0.8
  k_p: 0.5
  rules_per_input: [3, 3, 3, 3, 3, 3]
  input_groups: [3, 3]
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
  dls_epsilon: 0.04
  dls_lambda_max: 0.04
# Integrator: the spatial scenarios' error-controlled RK3 at accuracy 1e-2 (benchmarks/README.md,
# "Spatial arms").
simulator:
  integration_scheme: runge_kutta3
  accuracy: 0.01
  max_step_size: 0.5
  use_error_control: true
max_task_error_m: 0.5

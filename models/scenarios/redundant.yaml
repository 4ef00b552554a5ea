# Appendix A, kinematically redundant case: the paper's 3-DOF arm (Fig. 1) with all three
# joints free and the 2-D task (x, z): n = 3 > m = 2. Law (54)-(58), subtask (60)-(62),
# the core's self-adjusting fuzzy compensator unchanged (n = 3 outputs, chi = 5 m = 10
# task-space inputs, rules [3, 3]: a = 45, b = 30). Frozen 2026-12-13 before any
# comparison; every later change is logged in CHANGELOG.md with its reason.
#
# q(0) = [0, 0, pi/2] puts the end effector at x_d(0) = (0.65, 0.25) m (e(0) = 0).
# K_r: the paper's diag(50, 20) for its q1, q2 (our joint2, joint3); the third entry, for
# the base joint1, is 50 N m s/rad: joint1 carries all three links (largest inertia and
# gravity load), so it gets at least the shoulder's gain; it was chosen before any run.
# alpha: Section VI, diag(8, 7.6).
# Subtask: joint-limit avoidance, psi in [0, 1] (1 at the centre of every joint range,
# 0 on a nominal URDF limit), c_s = 1 (psi is already normalised), k_s = 10 (sized from
# a kinematic estimate |N g| ~ k_s c_s y_s^2 |N grad psi| ~ 0.1 rad/s at q(0), before any
# closed-loop run). k_s = 0 is the comparison run without the subtask.
name: redundant
law: !Redundant
  subtask:
    k_s: 10.0
    c_s: 1.0
    objective: joint_limits
controller: afl
duration_s: 60.0
seed: 0
robot:
  variant: 3dof
  q0: [0.0, 0.0, 1.5707963267948966]
  v0: [0.0, 0.0, 0.0]
  time_step: 0.0
trajectory:
  kind: paper
  x0: [0.65, 0.25]
gains:
  K_r: [50.0, 50.0, 20.0]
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

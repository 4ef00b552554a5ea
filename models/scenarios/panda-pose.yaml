# Franka Emika Panda (example-robot-data; models/robots/arms.py: fingers welded, one actuator per
# joint, identified friction slopes, assumed rotor inertia), 7 joints, full pose of the flange
# (panda_link8): position and orientation, m = 6 < n = 7 (a one-dimensional null space), the
# redundant law (54)-(58) of Appendix A on the 6-D pose coordinates of systems/tasks/pose.py
# (orientation error from unit quaternions, e = [p_d - p; L eps_e], L = 1 m) with the
# joint-limit subtask (60)-(62) on the Panda's real limits. Frozen before any comparison; later
# changes are logged in CHANGELOG.md with their reason.
#
# q(0) = the Panda's "ready" pose [0, -pi/4, 0, -3 pi/4, 0, pi/2, pi/4] (empty q0).
# Gains (fixed before any comparison, the rule of every spatial scenario, models/robots/gain_rules.py):
# alpha = 8 on all six coordinates; K_r,i = max(2, 20 M_ii(q0) / max_j M_jj(q0)) (the values of
# panda-redundant); Lambda = 3 rules per input in two input groups per signal (position,
# orientation: 5 (27 + 27) = 270 rules, docs/pose.md); the adaptation gains, leakages, initial
# ranges and projection bounds are the paper's. Subtask: k_s = 10, c_s = 1, as panda-redundant.
name: panda-pose
law: !Redundant
  subtask:
    k_s: 10.0
    c_s: 1.0
    objective: joint_limits
controller: afl
duration_s: 20.0
seed: 0
robot:
  variant: panda
  q0: []
  v0: []
  time_step: 0.0
  task: pose
  characteristic_length_m: 1.0
# Trajectory: the flange's position on a circle of radius 5 cm at 0.5 rad/s in the world y-z
# plane about p(q0) = (0.3069, 0.0, 0.5903) m, starting 5 cm from the hand (+y), while the hand
# turns about its own z axis (the tool axis) by 0.3 sin(0.5 t) rad; both entered through a 1 s
# smooth start from the measured pose (quintic C2 blend, no torque spike).
trajectory:
  kind: circle
  center: [0.3069, 0.0, 0.5903]
  axis_u: [0.0, 1.0, 0.0]
  axis_v: [0.0, 0.0, 1.0]
  radius: 0.05
  rate: 0.5
  phase: 0.0
  smooth_start_s: 1.0
  orientation:
    kind: tool_axis
    axis_E: [0.0, 0.0, 1.0]
    amplitude_rad: 0.3
    rate: 0.5
    phase: 0.0
gains:
  K_r: [7.62, 20.0, 13.12, 12.77, 2.0, 2.0, 2.0]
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
# Integrator: the spatial scenarios' error-controlled RK3 at accuracy 1e-2 (benchmarks/README.md,
# "Spatial arms").
simulator:
  integration_scheme: runge_kutta3
  accuracy: 0.01
  max_step_size: 0.5
  use_error_control: true
max_task_error_m: 0.5

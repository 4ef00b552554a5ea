# Franka Emika Panda (example-robot-data; models/robots/arms.py: fingers welded, one actuator per
# joint, identified friction slopes, assumed rotor inertia), 7 joints, 3-D position of the
# flange: kinematically redundant (n = 7 > m = 3), law (54)-(58) of Appendix A with the
# joint-limit subtask (60)-(62) on the Panda's real limits (from the URDF). Frozen before any
# comparison; later changes are logged in CHANGELOG.md with their reason.
#
# q(0) = the Panda's "ready" pose [0, -pi/4, 0, -3 pi/4, 0, pi/2, pi/4] (empty q0 = the
# arm's nominal configuration).
# Gains (fixed before any comparison, the same rule on every arm): alpha = 8 I3 (the paper's
# first-axis value on all three axes), Lambda = 3 rules per input (a = 3^3 = 27 rules),
# K_r,i = max(2, 20 M_ii(q0) / max_j M_jj(q0)) N m s/rad: the designer sizes the r-loop gain
# of each joint in proportion to its inertia at the nominal pose (from the published model,
# evaluated once offline and written here; the controller never reads M), 20 on the
# heaviest joint as the paper's second joint, floor 2 for the light wrist joints. The
# adaptation gains, leakages, initial-estimate ranges and projection bounds are the
# paper's (w_max = 100 N m is about 3x the largest gravity torque, 30 N m on the UR5's
# shoulder at q0).
#
# Subtask: joint-limit avoidance psi in [0, 1], c_s = 1; k_s = 10 by the rule of the planar
# redundant scenario: the null-space velocity |N g| ~ 0.1 rad/s at q(0) (k_s = 10 gives
# 0.077 rad/s there; a kinematic estimate before any closed-loop run). k_s = 0 is the
# comparison run without the subtask.
name: panda-redundant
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
# Trajectory: a circle of radius 5 cm at 0.5 rad/s in the world y-z plane about x(q0) (x(q0) = (0.3069, 0.0, 0.5903) m),
# starting at c + R u, 5 cm from the hand (+y); entered through a 1 s smooth start from the
# arm's actual x(q0) (quintic C2 blend, no torque spike).
trajectory:
  kind: circle
  center: [0.3069, 0.0, 0.5903]
  axis_u: [0.0, 1.0, 0.0]
  axis_v: [0.0, 0.0, 1.0]
  radius: 0.05
  rate: 0.5
  phase: 0.0
  smooth_start_s: 1.0
gains:
  K_r: [7.62, 20.0, 13.12, 12.77, 2.0, 2.0, 2.0]
  alpha: [8.0, 8.0, 8.0]
  Gamma_w: 1.0
  Gamma_delta: 0.02
  Gamma_p: 0.07
  k_w: 0.002
  k_delta: 0.8
  k_p: 0.5
  rules_per_input: [3, 3, 3]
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
# Integrator: error-controlled RK3 at accuracy 1e-2, max step 0.5 s, picked from
# benchmarks/spatial_integrators.py (benchmarks/README.md, "Spatial arms"): the fewest
# derivative evaluations of the settings measured on the four spatial scenarios (145-173
# per simulated second), int_e2 and int_tau2 within 0.01 % of a tight RK5 run (the bound
# is 1 %); Radau3 (a finite-difference Jacobian of ~1 000 states) ran at 0.16-1x real time.
simulator:
  integration_scheme: runge_kutta3
  accuracy: 0.01
  max_step_size: 0.5
  use_error_control: true
max_task_error_m: 0.5

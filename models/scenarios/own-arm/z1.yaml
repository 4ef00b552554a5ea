# Your own arm from its URDF: the Unitree Z1 of example-robot-data (6 joints), as shipped (no
# rotor inertia, gripper welded). Only the file and the end-effector link are given; q0 (its SRDF
# states are folded, near-singular poses, so the middle of the joint limits), the gains
# (models/robots/gain_rules.py), the rules and the circle's centre (the hand at q0) are derived
# from the loaded plant and written into the run's frozen scenario.
#   safl simulate --config models/scenarios/own-arm/z1.yaml --duration 20 --json
name: z1-circle
law: !Redundant  # n = 6 > m = 3
  subtask: {k_s: 10.0, c_s: 1.0, objective: joint_limits}
duration_s: 20.0
robot:
  urdf: package://example-robot-data/robots/z1_description/urdf/z1.urdf
  end_effector_frame: link06
  time_step: 0.001     # discrete plant at 1 ms, as a real arm's 1 kHz loop
sim_to_real:
  period_s: 0.001      # the controller sampled at 1 kHz
trajectory:
  kind: circle
  axis_u: [0.0, 1.0, 0.0]
  axis_v: [0.0, 0.0, 1.0]
  radius: 0.05
  rate: 0.5
  smooth_start_s: 1.0
log_period_s: 0.01

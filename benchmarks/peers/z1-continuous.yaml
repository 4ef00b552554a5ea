# The own-arm example models/scenarios/own-arm/z1.yaml (Unitree Z1 from its URDF, 6 joints, the
# redundant law on the 3-D position) on the continuous plant with the continuous controller, as
# the peers study needs (the payload pick-up is exact on a continuous plant only):
#   safl study peers --scenario known-jacobian --config benchmarks/peers/z1-continuous.yaml ...
name: z1-circle
law: !Redundant  # n = 6 > m = 3
  subtask: {k_s: 10.0, c_s: 1.0, objective: joint_limits}
duration_s: 20.0
robot:
  urdf: package://example-robot-data/robots/z1_description/urdf/z1.urdf
  end_effector_frame: link06
  time_step: 0.0
trajectory:
  kind: circle
  axis_u: [0.0, 1.0, 0.0]
  axis_v: [0.0, 0.0, 1.0]
  radius: 0.05
  rate: 0.5
  smooth_start_s: 1.0
simulator:
  integration_scheme: runge_kutta3
  accuracy: 0.01
  max_step_size: 0.5
  use_error_control: true
log_period_s: 0.01
sim_to_real:
  period_s: 0.0  # the continuous controller (an own arm's default is the 1 kHz sampled one)

"""Tasks: the end effector's kinematics taken from the plant, the serial-chain regressor of (36),
the pose task (orientation error, geometric Jacobian), and the desired trajectories as Drake
source systems.
"""

"""The robot interface: Drake's LCM Panda messages and the transports, the drive's per-status
loop with its safety layer (it receives a built controller), the ``robot_interface`` config,
and the simulated station (a Panda behind the same messages).
"""

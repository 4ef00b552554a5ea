"""The LeafSystems of safl and their math.

- ``control/``: the controller and its math (network, projection, laws, compensators, the
  continuous and sampled controller, the baselines, the factory, the compiled kernels);
- ``tasks/``: kinematics from the plant, the serial-chain regressor, the pose, trajectories;
- ``sim_to_real/``: sensors, sampling, actuator limits and faults, with their configs;
- ``monitors/``: the divergence guard and the effort meter;
- ``robot_interface/``: LCM messages and transports, the drive's per-status step with its
  safety layer, the simulated station;
- ``engines/``: MuJoCo as a second physics engine;
- ``closed_loop.py``: wiring a controller (and its sensors) to a plant in a diagram;
- ``checks.py``: the field checks, one error type.
"""

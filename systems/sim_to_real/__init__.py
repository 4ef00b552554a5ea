"""Sim-to-real and faults: sampling, encoders, velocity estimation, torque limits and the external
task sensor as Drake systems; model-mismatch faults applied to the plant; their configs.
"""

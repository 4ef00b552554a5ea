"""Robots: the registry, the paper's planar arms (URDFs here), the example-robot-data arms, a
user's arm from its URDF, the gain rules derived from the loaded plant.
"""

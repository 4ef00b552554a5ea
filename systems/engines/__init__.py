"""A second physics engine: a Drake system that steps MuJoCo, and the MuJoCo model built from a
finalized Drake plant.
"""

#: the physics engines of a scenario's ``engine`` field
ENGINES = ("drake", "mujoco")

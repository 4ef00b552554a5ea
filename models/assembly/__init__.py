"""The one builder that turns a scenario into a run, in two halves.

- :mod:`~safl.models.assembly.controller_side`: what the controller knows -- its nominal
  plant and kinematics, the controller (continuous or sampled), the desired trajectory, the
  initial state and the guard's limit; everything ``safl drive`` needs, no faults.
- :mod:`~safl.models.assembly.plant_side`: what the world is -- the true plant (with the
  scenario's faults) or the MuJoCo engine.
- :mod:`~safl.models.assembly.closed_loop`: the two joined in one diagram with the
  sim-to-real systems, the loggers and the figures' integrals (``safl simulate``,
  ``safl montecarlo``).
"""

"""Runs, metrics, bounds, studies and views.

- ``runs/``: simulating a scenario, the figures of merit, the run's files, Monte Carlo, the
  drive's metrics;
- ``bounds/``: the Lyapunov checks, the model facts, the UUB constants, the tight bound and the
  certificate;
- ``studies/``: the paper reproduction, effort matching, linearization, the named studies;
- ``views/``: figures and Meshcat.
"""

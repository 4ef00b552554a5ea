"""Runs: simulating a scenario, the figures of merit (the one metrics path), the run's files,
Monte Carlo, and the drive's metrics from its logged messages.
"""

"""Metrics, Lyapunov and bound checks, and plots."""

"""Monitors inside a diagram: the divergence guard (stops a run with one line) and the effort meter."""

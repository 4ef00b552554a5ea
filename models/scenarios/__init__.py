"""Scenarios: the typed schema, the field checks (one error type), validation, YAML input and
output, cost estimates, the engine rule, and the committed YAML files (``*.yaml``, own-arm
examples in ``own_arm/``).
"""

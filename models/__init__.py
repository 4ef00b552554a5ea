"""Robots, scenarios and the builder of a run.

- ``robots/``: the registry, the planar arms (URDFs), the example-robot-data arms, a user's URDF
  arm, the gain rules;
- ``scenarios/``: the schema, validation, YAML input and output, own arms, the committed YAML;
- ``assembly/``: the one builder, in two halves (controller side, plant side) and the whole loop.
"""

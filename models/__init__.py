"""Robot models (URDF), committed YAML scenarios and their typed loaders."""

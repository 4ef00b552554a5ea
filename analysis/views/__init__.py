"""Views: every figure (matplotlib) and the Meshcat views (live and an HTML replay)."""

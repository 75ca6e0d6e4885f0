"""SITL-compatible mock autopilot and its pytest fixture (issue 5)."""

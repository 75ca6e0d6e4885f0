"""Plan coverage trajectories for fleets of car-like farm robots and turn them into ArduPilot missions."""
__version__ = "0.1.0"

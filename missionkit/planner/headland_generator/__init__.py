"""The headland: how many rounds the turns need, the mainland inside them, and each round's ring."""
from missionkit.planner.headland_generator.rounds import Headland, Sweeps, headland_for, ring_regions, sweeps

__all__ = ["Headland", "Sweeps", "headland_for", "ring_regions", "sweeps"]

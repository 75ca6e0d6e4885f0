"""The headland: how many rounds the turns need, the mainland inside them, and each round's ring."""
from missionkit.planner.headland_generator.rounds import Headland, headland_for, ring_regions

__all__ = ["Headland", "headland_for", "ring_regions"]

"""Splitting a field that pass lines cross more than once (concave, with obstacles) into cells they cross once."""
from missionkit.planner.decomposition.cells import cut_at_steps, decompose, merge_cells, monotone_cells, shared_length

__all__ = ["cut_at_steps", "decompose", "merge_cells", "monotone_cells", "shared_length"]

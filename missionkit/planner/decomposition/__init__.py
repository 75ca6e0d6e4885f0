"""Splitting a field that pass lines cross more than once (concave, with obstacles) into cells they cross once."""
from missionkit.planner.decomposition.cells import decompose, merge_cells, monotone_cells, shared_length

__all__ = ["decompose", "merge_cells", "monotone_cells", "shared_length"]

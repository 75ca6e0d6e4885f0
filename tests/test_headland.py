"""Headland rounds: how many the passes need, and the same answer whichever sweeps were known ahead."""
from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from missionkit.planner.headland_generator import headland_for, sweeps


def _rectangle_case(width: float, depth_rounds: int):
    field = shapely.box(0.0, 0.0, 100.0, 60.0)
    depth = depth_rounds * width
    swaths = shapely.box(depth, depth, 100.0 - depth, 60.0 - depth)
    ends = np.array([[depth, depth], [100.0 - depth, 60.0 - depth]])
    return field, swaths, ends


@pytest.mark.parametrize("depth_rounds", [1, 2, 3])
def test_passes_ending_k_rounds_deep_get_k_rounds(depth_rounds):
    """Passes that work a rectangle's mainland k working widths in leave a band k widths deep: k
    rounds fill it exactly, fewer leave ground unworked and more work nothing new."""
    field, swaths, ends = _rectangle_case(6.0, depth_rounds)
    headland = headland_for(field, 6.0, ends, swaths)
    assert headland.rounds == depth_rounds
    assert headland.mainland.equals(field.buffer(-6.0 * depth_rounds, join_style="mitre"))


@settings(max_examples=25, deadline=None)
@given(width=st.floats(3.0, 9.0), depth_rounds=st.integers(1, 3), known=st.integers(0, 12),
       radius=st.sampled_from([0.0, 2.5, 6.0]))
def test_sweeps_known_ahead_change_nothing(width, depth_rounds, known, radius):
    """headland_for with the field's sweeps worked out beforehand (too few, enough, too many) gives
    the rounds and mainland it finds on its own; sweeps extended from a shorter known set equal
    those made at once."""
    field, swaths, ends = _rectangle_case(width, depth_rounds)
    cold = headland_for(field, width, ends, swaths, radius)
    ahead = sweeps(field, width, radius, known) if known else None
    warm = headland_for(field, width, ends, swaths, radius, ahead)
    assert warm.rounds == cold.rounds
    assert warm.mainland.equals_exact(cold.mainland, 0.0)
    whole, grown = sweeps(field, width, radius, known + 2), sweeps(field, width, radius, known + 2, ahead)
    assert len(grown.swept) == len(whole.swept) == known + 2
    for a, b in zip(whole.swept + whole.mainland, grown.swept + grown.mainland):
        assert a.equals_exact(b, 0.0)


def test_sweeps_of_another_width_are_refused():
    field = shapely.box(0.0, 0.0, 100.0, 60.0)
    with pytest.raises(ValueError):
        sweeps(field, 6.0, 0.0, 4, sweeps(field, 5.0, 0.0, 2))

"""Cutting a field along its passes where its boundary steps: known cells and properties."""
from __future__ import annotations

import numpy as np
import pytest
import shapely
import shapely.affinity
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPoint, Polygon, box

from conftest import MONTOLDRE_L93
from missionkit.planner.decomposition import cut_at_steps
from missionkit.planner.decomposition.steps import step_cuts
from missionkit.planner.direction import Direction

X0, Y0 = MONTOLDRE_L93
SPACING = 4.0


def cuts(poly: Polygon, rotation: float = 0.0, step: float = 2 * SPACING) -> tuple[Polygon, ...]:
    return step_cuts(poly, rotation, MONTOLDRE_L93, step, SPACING)


def assert_partition(area: Polygon, cells) -> None:
    assert all(isinstance(c, Polygon) and c.is_valid and not c.interiors for c in cells)
    assert shapely.union_all(list(cells)).symmetric_difference(area).area < 1e-6 * area.area
    assert sum(c.area for c in cells) == pytest.approx(area.area, rel=1e-9)


def same(a: Polygon, b: Polygon) -> bool:
    return a.symmetric_difference(b).area < 1e-6 * b.area


def l_shape() -> Polygon:
    """A 100 m x 400 m bar along the passes standing on a 300 m x 100 m foot."""
    return box(X0, Y0, X0 + 100, Y0 + 400).union(box(X0, Y0, X0 + 300, Y0 + 100))


def u_shape(notch_depth: float = 140.0) -> Polygon:
    """200 m x 240 m with a 60 m wide slot from the top between x = 70 and 130 m: arms along the passes."""
    return box(X0, Y0, X0 + 200, Y0 + 240).difference(box(X0 + 70, Y0 + 240 - notch_depth, X0 + 130, Y0 + 241))


def test_an_l_is_cut_where_the_bar_meets_the_foot():
    cells = cuts(l_shape())
    assert_partition(l_shape(), cells)
    assert len(cells) == 2
    assert same(cells[0], box(X0, Y0, X0 + 100, Y0 + 400)), "the bar, down to the field's edge"
    assert same(cells[1], box(X0 + 100, Y0, X0 + 300, Y0 + 100))


def test_a_u_is_its_two_arms_and_the_base_between_them():
    cells = cuts(u_shape())
    assert_partition(u_shape(), cells)
    assert [round(c.area) for c in cells] == [70 * 240, 60 * 100, 70 * 240]
    assert same(cells[1], box(X0 + 70, Y0, X0 + 130, Y0 + 100))


def test_a_step_shorter_than_the_threshold_is_kept():
    assert len(cuts(u_shape(notch_depth=7.0))) == 1, "a 7 m notch is under the 8 m threshold"
    assert len(cuts(u_shape(notch_depth=9.0))) == 3


def test_passes_across_the_arms_cut_at_the_slot_bottom():
    """Passes along x: the slot's bottom runs along them, and the arms above it are cut off the base."""
    cells = cuts(u_shape(), rotation=90.0)
    assert_partition(u_shape(), cells)
    assert sorted(round(c.area) for c in cells) == [70 * 140, 70 * 140, 200 * 100]
    assert any(same(c, box(X0, Y0, X0 + 200, Y0 + 100)) for c in cells)


@settings(max_examples=40, deadline=None)
@given(angle=st.floats(0, 360), w=st.floats(60, 300), h=st.floats(60, 300), notch=st.floats(0.2, 0.7),
       across=st.floats(0.25, 0.7), skew=st.floats(-15, 15))
def test_a_rotated_l_is_cut_once_along_the_passes(angle, w, h, notch, across, skew):
    """An L drawn in the passes' frame, its inner side tilted up to 15 deg, then rotated by `angle`:
    cut from the inner corner along the passes, into a bar and a foot whose areas follow."""
    xc, yc = across * w, notch * h
    top = xc + (h - yc) * np.tan(np.radians(skew))
    local = Polygon([(0, 0), (w, 0), (w, yc), (xc, yc), (top, h), (0, h)])
    assert local.is_valid
    poly = shapely.affinity.translate(shapely.affinity.rotate(local, angle, origin=(0, 0)), X0, Y0)
    cells = cuts(poly, rotation=-angle)
    assert_partition(poly, cells)
    assert len(cells) == 2
    foot = (w - xc) * yc
    assert sorted(c.area for c in cells) == pytest.approx(sorted([local.area - foot, foot]), rel=1e-6)
    for c in cells:
        assert len(cuts(c, rotation=-angle)) == 1, "no step left in a cell"


@settings(max_examples=40, deadline=None)
@given(pts=st.lists(st.tuples(st.floats(-200, 200), st.floats(-200, 200)), min_size=3, max_size=12),
       rotation=st.floats(0, 360))
def test_a_convex_field_is_never_cut(pts, rotation):
    hull = MultiPoint([(X0 + x, Y0 + y) for x, y in pts]).convex_hull
    if not isinstance(hull, Polygon) or hull.area < 100:
        return
    assert cuts(hull, rotation) == (hull,)


def test_cells_keep_their_direction():
    d = Direction(0.0, 0.0, MONTOLDRE_L93, 0.0, True, 0, 0.0, 1)
    out = cut_at_steps(((u_shape(), d), (box(X0 + 300, Y0, X0 + 400, Y0 + 100), d)), SPACING)
    assert len(out) == 4 and all(dc is d for _, dc in out)

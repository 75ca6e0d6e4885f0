"""Boustrophedon decomposition of a field into cells that pass lines cross once: known answers and properties."""
from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon, box

from conftest import MONTOLDRE_L93, rectangle
from missionkit.planner.decomposition import decompose, merge_cells, monotone_cells
from missionkit.planner.direction import Direction, score_rotations, search_direction
from missionkit.planner.scanlines import intervals, ring_edges, rotate

X0, Y0 = MONTOLDRE_L93
SPACING = 4.0
HEADLAND = 3.0


def search(poly: Polygon) -> Direction:
    return search_direction(poly, poly.buffer(-HEADLAND), SPACING)


def along(rotation_deg: float, origin=MONTOLDRE_L93):
    """A search that only looks along one direction: continuous when no pass line meets a polygon twice."""

    def one(poly: Polygon) -> Direction:
        sc = score_rotations(poly, poly, SPACING, 1e-6, np.array([rotation_deg]), origin)
        n = int(sc.discontinuous_passes[0])
        return Direction(rotation_deg=rotation_deg, grid_azimuth_deg=rotation_deg % 180, origin=origin,
                         rect_area_m2=float(sc.rect_area_m2[0]), continuous=n == 0, discontinuous_passes=n,
                         lost_length_m=float(sc.lost_length_m[0]), qualifying_rotations=int(n == 0))

    return one


def rotated(poly: Polygon, rotation_deg: float, origin=MONTOLDRE_L93) -> Polygon:
    o = np.asarray(origin)
    return shapely.transform(poly, lambda xy: rotate(xy - o, np.array([np.radians(rotation_deg)]))[0])


def chords(poly_r: Polygon, xs: np.ndarray) -> list[np.ndarray]:
    """Lengths of the intervals in which each vertical line x = xs[i] meets a rotated polygon."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        starts, ends = intervals(ring_edges(poly_r)[None], xs[None])
    lengths = np.nan_to_num(ends[0] - starts[0], nan=0.0)
    return [row[row > 1e-6] for row in lengths]


def slab_lines(poly_r: Polygon) -> tuple[np.ndarray, np.ndarray]:
    """x's of the cell's vertices and the x's halfway between them (where the interval count is constant)."""
    vx = np.sort(ring_edges(poly_r)[:, 0, 0])
    vx = vx[np.concatenate([[True], np.diff(vx) > 1e-6])]
    return vx, (vx[1:] + vx[:-1]) / 2


def assert_partition(area: Polygon, cells) -> None:
    assert all(isinstance(c, Polygon) and c.is_valid and not c.interiors for c in cells)
    union = shapely.union_all(list(cells))
    assert union.symmetric_difference(area).area < 1e-6 * area.area
    assert sum(c.area for c in cells) == pytest.approx(area.area, rel=1e-6)


def assert_monotone(cell: Polygon, rotation_deg: float, origin=MONTOLDRE_L93) -> None:
    """Every vertical line of the rotated frame meets the cell in at most one interval."""
    cell_r = rotated(cell, rotation_deg, origin)
    _, mids = slab_lines(cell_r)
    assert max(len(c) for c in chords(cell_r, mids)) == 1


def assert_monotone_within(cell: Polygon, rotation_deg: float, tol: float, origin=MONTOLDRE_L93) -> None:
    """Lines meeting the cell in two intervals of at least `tol` only within x-bands narrower than tol."""
    cell_r = rotated(cell, rotation_deg, origin)
    vx, mids = slab_lines(cell_r)
    bad = np.array([np.sum(c >= tol) > 1 for c in chords(cell_r, mids)])
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(int), [0]])))
    for start, stop in zip(edges[0::2], edges[1::2]):
        assert vx[stop] - vx[start] < tol + 1e-6, f"band {vx[start]:.2f}..{vx[stop]:.2f} crossed twice"


def thickness(cell: Polygon, rotation_deg: float, origin=MONTOLDRE_L93) -> tuple[float, float]:
    """Extent of the cell across x and its longest vertical chord, in the rotated frame."""
    cell_r = rotated(cell, rotation_deg, origin)
    vx, _ = slab_lines(cell_r)
    d = 1e-7 * max(1.0, np.abs(vx).max())
    xs = np.concatenate([vx[:-1] + d, vx[1:] - d])
    return float(vx[-1] - vx[0]), float(max(c.max(initial=0.0) for c in chords(cell_r, xs)))


def l_shape() -> Polygon:
    """A 100 m x 400 m bar standing on a 300 m x 100 m foot: arms along +y and +x."""
    return box(X0, Y0, X0 + 100, Y0 + 400).union(box(X0, Y0, X0 + 300, Y0 + 100))


def u_sideways() -> Polygon:
    """300 m x 300 m opened to +x by a 200 m deep, 100 m wide slot: arms along x."""
    return box(X0, Y0, X0 + 300, Y0 + 300).difference(box(X0 + 100, Y0 + 100, X0 + 300, Y0 + 200))


def with_hole(hole: Polygon, outer: Polygon | None = None) -> Polygon:
    outer = box(X0, Y0, X0 + 300, Y0 + 200) if outer is None else outer
    return Polygon(outer.exterior.coords, [hole.exterior.coords])


@pytest.mark.parametrize("rotation", [0.0, 17.0, 45.0, 90.0, 123.0])
def test_rectangle_is_one_cell(rotation):
    field = rectangle(400, 150, 30)
    (cell,) = monotone_cells(field, rotation, MONTOLDRE_L93, SPACING)
    assert cell.symmetric_difference(field).area < 1e-6 * field.area
    ((whole, d),) = decompose(field, SPACING, search, SPACING)
    assert whole.equals(field) and d.continuous


def test_l_shape_crossed_by_both_arms_is_split_at_its_inner_corner():
    field = l_shape()
    assert len(monotone_cells(field, 0.0, MONTOLDRE_L93, SPACING)) == 1, "passes along the bar cross it once"
    cells = monotone_cells(field, 135.0, MONTOLDRE_L93, SPACING)
    assert len(cells) == 3, "the corner and the two arms"
    assert_partition(field, cells)
    for c in cells:
        assert_monotone(c, 135.0)
    kept = merge_cells(cells, SPACING, along(135.0))
    assert len(kept) == 2, "the corner joins one arm; the other arm would cross the passes twice"
    assert_partition(field, [c for c, _ in kept])
    for c, d in kept:
        assert d.continuous and d.rotation_deg == 135.0
        assert_monotone(c, 135.0)


def test_l_shape_decomposes_into_itself():
    ((cell, d),) = decompose(l_shape(), SPACING, search, SPACING)
    assert d.continuous and cell.equals(l_shape())


def test_u_opened_sideways_is_its_base_and_two_arms():
    field = u_sideways()
    cells = monotone_cells(field, 0.0, MONTOLDRE_L93, SPACING)
    assert len(cells) == 3
    assert_partition(field, cells)
    assert cells[0].equals(box(X0, Y0, X0 + 100, Y0 + 300))
    assert {tuple(np.round(c.bounds, 6)) for c in cells[1:]} == {
        (X0 + 100, Y0, X0 + 300, Y0 + 100), (X0 + 100, Y0 + 200, X0 + 300, Y0 + 300)}


def test_wide_u_cells_are_each_crossed_once_by_their_passes():
    # 400 m wide, 120 m tall, a 200 m x 80 m slot from the top: the long side is across the prongs
    field = box(X0, Y0, X0 + 400, Y0 + 120).difference(box(X0 + 100, Y0 + 40, X0 + 300, Y0 + 120))
    assert not search(field).continuous
    cells = decompose(field, SPACING, search, SPACING)
    assert len(cells) >= 2
    assert_partition(field, [c for c, _ in cells])
    for c, d in cells:
        assert d.continuous
        assert_monotone(c, d.rotation_deg, d.origin)


def test_rectangle_with_a_hole_is_cut_around_it():
    hole = box(X0 + 120, Y0 + 80, X0 + 180, Y0 + 120)
    field = with_hole(hole)
    cells = monotone_cells(field, 0.0, MONTOLDRE_L93, SPACING)
    assert len(cells) == 4, "before, below, above and after the hole"
    assert_partition(field, cells)
    for c in cells:
        assert c.intersection(hole).area < 1e-6
        assert not c.contains(hole.centroid)
        assert_monotone(c, 0.0)
    merged = decompose(field, SPACING, search, SPACING)
    assert 1 < len(merged) <= 4
    assert_partition(field, [c for c, _ in merged])
    for c, d in merged:
        assert d.continuous and c.intersection(hole).area < 1e-6


def test_merging_takes_the_longest_shared_boundary_first():
    # the hole near the bottom: the strip below it shares 30 m with each side, the part above 140 m
    hole = box(X0 + 120, Y0 + 30, X0 + 180, Y0 + 60)
    field = with_hole(hole)
    cells = monotone_cells(field, 0.0, MONTOLDRE_L93, SPACING)
    merged = merge_cells(cells, SPACING, along(0.0))
    assert len(merged) == 2
    below = box(X0 + 120, Y0, X0 + 180, Y0 + 30)
    areas = sorted(c.area for c, _ in merged)
    assert areas == pytest.approx([below.area, field.area - below.area])
    assert any(c.equals(below) for c, _ in merged)


def test_merging_needs_more_shared_boundary_than_the_spacing():
    cells = monotone_cells(u_sideways(), 0.0, MONTOLDRE_L93, SPACING)
    assert len(merge_cells(cells, 150.0, along(0.0))) == 3
    assert len(merge_cells(cells, 50.0, along(0.0))) == 2


def test_tiny_hole_does_not_split_the_field_four_ways():
    # a 2 m pylon: the strips beside it are narrower than the tolerance and fold into a neighbour
    hole = box(X0 + 149, Y0 + 99, X0 + 151, Y0 + 101)
    field = with_hole(hole)
    assert len(monotone_cells(field, 0.0, MONTOLDRE_L93, 0.0)) == 4
    cells = monotone_cells(field, 0.0, MONTOLDRE_L93, SPACING)
    assert len(cells) == 2
    assert_partition(field, cells)


def sawtooth_rectangle(depth: float) -> Polygon:
    """120 m x 400 m, the long sides carrying `depth` m sawtooth kinks every 25 m."""
    ys = np.arange(0, 401, 12.5)
    right = [(X0 + 120 + (depth if i % 2 else 0), Y0 + y) for i, y in enumerate(ys)]
    left = [(X0 - (depth if i % 2 else 0), Y0 + y) for i, y in reversed(list(enumerate(ys)))]
    return Polygon(right + left)


def test_sawtooth_kinks_along_the_passes_stay_one_cell():
    field = sawtooth_rectangle(2.0)
    assert len(monotone_cells(field, 0.0, MONTOLDRE_L93, 0.0)) > 10, "the raw events"
    (cell,) = monotone_cells(field, 0.0, MONTOLDRE_L93, SPACING)
    assert cell.symmetric_difference(field).area < 1e-6 * field.area
    assert_monotone_within(cell, 0.0, SPACING)


def test_teeth_deeper_than_the_tolerance_are_cells():
    assert len(monotone_cells(sawtooth_rectangle(6.0), 0.0, MONTOLDRE_L93, SPACING)) > 10


def kinked(centre, a: float, b: float, step: float, amp: float, rng: np.random.Generator) -> Polygon:
    """An ellipse of semi-axes a, b with a vertex every `step` m, each pushed up to `amp` m in or out."""
    n = int(np.pi * (a + b) / step)
    t = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = 1 + rng.uniform(-amp, amp, n) / np.hypot(a * np.cos(t), b * np.sin(t))
    return Polygon(np.c_[centre[0] + a * r * np.cos(t), centre[1] + b * r * np.sin(t)])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rotation=st.sampled_from([0.0, 45.0, 90.0, 135.0]) | st.floats(0, 180),
       amp=st.floats(0.2, 1.5), step=st.floats(3.0, 8.0))
def test_convex_field_with_small_kinks_stays_one_cell(seed, rotation, amp, step):
    field = kinked(MONTOLDRE_L93, 180.0, 90.0, step, amp, np.random.default_rng(seed)).buffer(0)
    assert field.is_valid and isinstance(field, Polygon)
    cells = monotone_cells(field, rotation, MONTOLDRE_L93, SPACING)
    assert len(cells) == 1
    assert_partition(field, cells)


@st.composite
def star_fields(draw) -> Polygon:
    """A star-shaped outline of 5..12 vertices around the centre, with up to 2 rectangular holes."""
    n = draw(st.integers(5, 12))
    gaps = np.array(draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n)))
    t = np.cumsum(gaps) / gaps.sum() * 2 * np.pi
    r = np.array(draw(st.lists(st.floats(40.0, 200.0), min_size=n, max_size=n)))
    outer = Polygon(np.c_[X0 + r * np.cos(t), Y0 + r * np.sin(t)])
    holes: list[Polygon] = []
    for _ in range(draw(st.integers(0, 2))):
        cx, cy = draw(st.floats(-80, 80)), draw(st.floats(-80, 80))
        w, h = draw(st.floats(2.0, 40.0)), draw(st.floats(2.0, 40.0))
        hole = box(X0 + cx, Y0 + cy, X0 + cx + w, Y0 + cy + h)
        if outer.buffer(-1.0).contains(hole) and all(hole.distance(o) > 1.0 for o in holes):
            holes.append(hole)
    return Polygon(outer.exterior.coords, [h.exterior.coords for h in holes])


@st.composite
def orthogonal_fields(draw) -> Polygon:
    """A union of 2..5 boxes on a 20 m grid (its largest part), with up to 2 holes."""
    boxes = []
    for _ in range(draw(st.integers(2, 5))):
        i, j = draw(st.integers(0, 8)), draw(st.integers(0, 8))
        w, h = draw(st.integers(1, 6)), draw(st.integers(1, 6))
        boxes.append(box(X0 + 20 * i, Y0 + 20 * j, X0 + 20 * (i + w), Y0 + 20 * (j + h)))
    u = shapely.union_all(boxes)
    u = max(getattr(u, "geoms", [u]), key=lambda g: g.area)
    holes = [r.coords for r in u.interiors][:2]
    if draw(st.booleans()) and len(holes) < 2:
        i, j = draw(st.integers(0, 14)), draw(st.integers(0, 14))
        hole = box(X0 + 10 * i + 2, Y0 + 10 * j + 2, X0 + 10 * i + 8, Y0 + 10 * j + 8)
        if Polygon(u.exterior).buffer(-1.0).contains(hole) and all(Polygon(h).distance(hole) > 1 for h in holes):
            holes.append(hole.exterior.coords)
    return Polygon(u.exterior.coords, holes)


@settings(max_examples=150, deadline=None)
@given(field=star_fields() | orthogonal_fields(),
       rotation=st.sampled_from([0.0, 90.0, 180.0, 270.0]) | st.floats(0, 360),
       tol=st.sampled_from([0.0, 2.0, 4.0, 8.0]))
def test_cells_partition_the_area_and_are_monotone(field, rotation, tol):
    assert field.is_valid
    cells = monotone_cells(field, rotation, MONTOLDRE_L93, tol)
    assert_partition(field, cells)
    for c in cells:
        if tol == 0:
            assert_monotone(c, rotation)
        else:
            assert_monotone_within(c, rotation, tol)
    if tol > 0 and len(cells) > 1:
        for c in cells:
            width, height = thickness(c, rotation)
            assert width >= tol - 1e-6 and height >= tol - 1e-6, (width, height)


@settings(max_examples=12, deadline=None)
@given(field=star_fields())
def test_decompose_partitions_the_field_into_cells_with_their_own_direction(field):
    cells = decompose(field, SPACING, search, SPACING)
    assert_partition(field, [c for c, _ in cells])
    for c, d in cells:
        assert d == search(c)
    if search(field).continuous and not field.interiors:
        assert len(cells) == 1

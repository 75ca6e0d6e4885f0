"""What a fleet works: side-by-side passes tile the field exactly, however many there are (the
union of many runs is taken in two halves at once) and in whatever order the robots drive them."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box
import shapely.affinity

from missionkit.planner.coverage import OVERLAP_M, SPLIT_RUNS, coverage
from missionkit.planner.trajectory import SEGMENT_KINDS, polyline


@settings(max_examples=15, deadline=None)
@given(n=st.integers(2, 2 * SPLIT_RUNS), length=st.floats(5.0, 300.0), d=st.floats(0.5, 4.0),
       angle=st.floats(0.0, 180.0), seed=st.integers(0, 2**16), mixed=st.booleans())
def test_side_by_side_passes_tile_the_field_exactly(n, length, d, angle, seed, mixed):
    """n runs d apart from one base line (of differing lengths; all passes, or passes and headland
    runs taking turns), each worked d wide, in a field that holds them all: the covered area is each
    run's d·L (each swath reaching OVERLAP_M past its edges) less the slivers where neighbours
    overlap, which are what is worked twice, and each kind's area is its runs', whether the union is
    taken whole, by kind or in halves (n of SPLIT_RUNS or more) and in whatever order the runs come."""
    order = np.random.default_rng(seed).permutation(n)
    a = math.radians(angle)
    u, v = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    runs = length * (0.5 + (np.arange(n) % 7) / 7)
    headland = mixed & (np.arange(n) % 2 == 1)
    kinds = np.where(headland, SEGMENT_KINDS.index("headland"), SEGMENT_KINDS.index("pass"))
    trajs = []
    for k in order:
        start = (k + 0.5) * d * v
        pts = np.array([start + s * u for s in np.linspace(0.0, runs[k], 5)])
        trajs.append(polyline(f"r{k}", pts, np.full(len(pts), kinds[k]), 1.0))
    field = shapely.affinity.rotate(box(-1.0, -1.0, 1.5 * length + 1.0, n * d + 1.0), angle, origin=(0, 0))
    cov = coverage(field, trajs, d, apart=False)
    twice = float(np.minimum(runs[1:], runs[:-1]).sum()) * 2 * OVERLAP_M
    each = runs * (d + 2 * OVERLAP_M)
    assert math.isclose(cov.worked_m2, each.sum() - twice, rel_tol=1e-9)
    assert math.isclose(cov.overlap_m2, twice, rel_tol=1e-3, abs_tol=1e-7)
    assert math.isclose(cov.by_kind_m2["pass"], each[~headland].sum(), rel_tol=1e-9)
    assert math.isclose(cov.by_kind_m2.get("headland", 0.0), each[headland].sum(), rel_tol=1e-9)
    assert math.isclose(cov.field, cov.worked_m2 / field.area, rel_tol=1e-12)

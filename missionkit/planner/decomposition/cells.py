"""Boustrophedon decomposition of a field into cells that every pass line crosses in one interval.

In the frame where the passes run along +y, the field is cut into trapezoids between consecutive vertex x's;
trapezoids chain into a cell while each touches exactly one on the other side (Choset's split and merge
events end cells). Events caused by slivers (kinks of a surveyed outline, thin spurs) are folded away.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass
from typing import Callable

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from missionkit.planner.decomposition.steps import step_cuts
from missionkit.planner.direction import Direction
from missionkit.planner.scanlines import ring_edges, rotate, unrotate

_EPS_REL = 1e-9
STEP_SHARE = 2.0  # a boundary stretch along the passes this many pass spacings long is a step to cut at

Search = Callable[[Polygon], Direction]


@dataclass(frozen=True)
class Trapezoids:
    """The area cut at every critical x of the rotated frame: piece i spans xs[slab[i]]..xs[slab[i] + 1].

    left/right: (P, 2) bottom and top y of each piece at its left and right x; adjacency: (A, 2) pairs
    (piece on the left, piece on the right) sharing a vertical segment of length `shared` (A,);
    touches: (T, 2) pairs of pieces meeting at the single point `touch_xy` (T, 2).
    """

    xs: np.ndarray
    slab: np.ndarray
    left: np.ndarray
    right: np.ndarray
    adjacency: np.ndarray
    shared: np.ndarray
    touches: np.ndarray
    touch_xy: np.ndarray

    @property
    def heights(self) -> np.ndarray:
        """Largest vertical extent of each piece (reached at one of its ends)."""
        return np.maximum(self.left[:, 1] - self.left[:, 0], self.right[:, 1] - self.right[:, 0])

    @property
    def areas(self) -> np.ndarray:
        width = self.xs[self.slab + 1] - self.xs[self.slab]
        return width * (self.left[:, 1] - self.left[:, 0] + self.right[:, 1] - self.right[:, 0]) / 2


def _eps(points: np.ndarray) -> float:
    """Length below which two coordinates of the rotated frame count as equal."""
    return _EPS_REL * max(1.0, float(np.abs(points).max(initial=0.0)))


def trapezoids(edges: np.ndarray) -> Trapezoids:
    """Cut the polygon whose rotated edges are `edges` (E, 2, 2) at every vertex x.

    Vertex x's closer than a relative 1e-9 are one critical x; y's at a critical x are computed once per
    edge, so neighbouring pieces share their corners exactly.
    """
    eps = _eps(edges)
    n_e = len(edges)
    x1, y1, x2, y2 = edges[:, 0, 0], edges[:, 0, 1], edges[:, 1, 0], edges[:, 1, 1]
    allx = np.concatenate([x1, x2])
    order = np.argsort(allx, kind="stable")
    sx = allx[order]
    new = np.concatenate([[True], np.diff(sx) > eps]) if len(sx) else np.zeros(0, bool)
    cluster = np.empty(len(allx), dtype=int)
    cluster[order] = np.cumsum(new) - 1
    xs = sx[new]
    i1, i2 = cluster[:n_e], cluster[n_e:]
    lo, hi = np.minimum(i1, i2), np.maximum(i1, i2)
    span = hi - lo
    e = np.repeat(np.arange(n_e), span)
    k = lo[e] + np.arange(int(span.sum())) - np.repeat(np.cumsum(span) - span, span)

    def y_at(j: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            y = y1[e] + (xs[j] - x1[e]) * (y2[e] - y1[e]) / (x2[e] - x1[e])
        return np.where(j == i1[e], y1[e], np.where(j == i2[e], y2[e], y))

    yl, yr = y_at(k), y_at(k + 1)
    n_slabs = max(len(xs) - 1, 0)
    srt = np.lexsort((yr - yl, yl + yr, k))
    counts = np.bincount(k, minlength=n_slabs)
    if np.any(counts % 2):
        raise ValueError("not a valid polygon: a vertical line crosses its outline an odd number of times")
    bottom, top = srt[0::2], srt[1::2]
    slab = k[bottom]
    left = np.stack([yl[bottom], yl[top]], axis=1)
    right = np.stack([yr[bottom], yr[top]], axis=1)

    per = counts // 2
    first = np.cumsum(per) - per
    n_left, n_right = per[:-1], per[1:]
    pairs = n_left * n_right
    b = np.repeat(np.arange(max(n_slabs - 1, 0)), pairs)
    local = np.arange(int(pairs.sum())) - np.repeat(np.cumsum(pairs) - pairs, pairs)
    p = first[b] + local // np.maximum(n_right[b], 1)
    q = first[b + 1] + local % np.maximum(n_right[b], 1)
    overlap = np.minimum(right[p, 1], left[q, 1]) - np.maximum(right[p, 0], left[q, 0])
    keep = overlap > eps
    point = np.abs(overlap) <= eps
    across = (np.stack([p[point], q[point]], axis=1),
              np.column_stack([xs[slab[q[point]]], np.maximum(right[p[point], 0], left[q[point], 0])]))
    i = np.flatnonzero(slab[1:] == slab[:-1])
    at_left = np.abs(left[i, 1] - left[i + 1, 0]) <= eps
    at_right = np.abs(right[i, 1] - right[i + 1, 0]) <= eps
    same = (np.stack([np.r_[i[at_left], i[at_right]], np.r_[i[at_left], i[at_right]] + 1], axis=1),
            np.column_stack([np.r_[xs[slab[i[at_left]]], xs[slab[i[at_right]] + 1]],
                             np.r_[left[i[at_left], 1], right[i[at_right], 1]]]))
    return Trapezoids(xs, slab, left, right, np.stack([p[keep], q[keep]], axis=1), overlap[keep],
                      np.concatenate([across[0], same[0]]), np.concatenate([across[1], same[1]]))


def _chains(tz: Trapezoids) -> np.ndarray:
    """Label of each piece: pieces joined while a piece touches exactly one on its right and that one
    exactly one on its left (no split or merge event between them)."""
    n = len(tz.slab)
    p, q = tz.adjacency[:, 0], tz.adjacency[:, 1]
    one = (np.bincount(p, minlength=n)[p] == 1) & (np.bincount(q, minlength=n)[q] == 1)
    graph = coo_matrix((np.ones(int(one.sum())), (p[one], q[one])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


class _Groups:
    """Cells under construction: groups of pieces, their extents, who touches whom on which side, and where.

    Two groups (each simply connected) are joined only when everything they share is one connected run of a
    single vertical line: then their union is simply connected too and never encloses a hole.
    """

    def __init__(self, tz: Trapezoids, label: np.ndarray, tolerance: float, eps: float):
        self.tol = tolerance
        self.eps = eps
        n = int(label.max(initial=-1)) + 1
        self.label = label
        self.parent = np.arange(n)
        xmin, xmax = np.full(n, np.inf), np.full(n, -np.inf)
        np.minimum.at(xmin, label, tz.xs[tz.slab])
        np.maximum.at(xmax, label, tz.xs[tz.slab + 1])
        thick = np.zeros(n)
        np.maximum.at(thick, label, tz.heights)
        self.xmin, self.xmax = xmin.tolist(), xmax.tolist()
        self.cmin, self.cmax = xmin.tolist(), xmax.tolist()
        self.thick = thick.tolist()
        self.area = np.bincount(label, weights=tz.areas, minlength=n).tolist()
        self.alive = [True] * n
        self.right: list[dict[int, float]] = [{} for _ in range(n)]
        self.left: list[dict[int, float]] = [{} for _ in range(n)]
        self.touch: list[dict[int, list[tuple[float, float, float]]]] = [{} for _ in range(n)]
        p, q = tz.adjacency[:, 0], tz.adjacency[:, 1]
        y0 = np.maximum(tz.right[p, 0], tz.left[q, 0])
        x = tz.xs[tz.slab[q]]
        for a, b, length, xx, yy in zip(label[p].tolist(), label[q].tolist(), tz.shared.tolist(),
                                        x.tolist(), y0.tolist()):
            if a != b:
                self.right[a][b] = self.right[a].get(b, 0.0) + length
                self.left[b][a] = self.left[b].get(a, 0.0) + length
                self._contact(a, b, (xx, yy, yy + length))
        for (a, b), (xx, yy) in zip(label[tz.touches].tolist(), tz.touch_xy.tolist()):
            if a != b:
                self._contact(a, b, (xx, yy, yy))

    def _contact(self, a: int, b: int, where: tuple[float, float, float]) -> None:
        self.touch[a].setdefault(b, []).append(where)
        self.touch[b].setdefault(a, []).append(where)

    def sliver(self, g: int) -> bool:
        return self.xmax[g] - self.xmin[g] < self.tol or self.thick[g] < self.tol

    def shared(self, a: int, b: int) -> float:
        return self.right[a].get(b, 0.0) + self.left[a].get(b, 0.0)

    def joinable(self, a: int, b: int) -> bool:
        """True when all that a and b share is one connected run of one vertical line."""
        runs = sorted(self.touch[a].get(b, []), key=lambda t: (t[1], t[2]))
        if not runs or max(t[0] for t in runs) - min(t[0] for t in runs) > self.eps:
            return False
        top = runs[0][2]
        for _, lo, hi in runs[1:]:
            if lo > top + self.eps:
                return False
            top = max(top, hi)
        return True

    def merge(self, a: int, b: int, core: bool) -> None:
        """Fold group b into a; `core` widens a's core x-range by b's (a chain), else keeps it (a sliver)."""
        for side, other in ((self.right, self.left), (self.left, self.right)):
            for g, length in side[b].items():
                if g != a:
                    side[a][g] = side[a].get(g, 0.0) + length
                    other[g][a] = other[g].get(a, 0.0) + other[g].pop(b)
            side[a].pop(b, None)
            side[b] = {}
        for g, runs in self.touch[b].items():
            if g != a:
                self.touch[a].setdefault(g, []).extend(runs)
                self.touch[g].setdefault(a, []).extend(self.touch[g].pop(b))
        self.touch[a].pop(b, None)
        self.touch[b] = {}
        self.parent[b] = a
        if core:
            self.cmin[a], self.cmax[a] = min(self.cmin[a], self.cmin[b]), max(self.cmax[a], self.cmax[b])
        self.xmin[a], self.xmax[a] = min(self.xmin[a], self.xmin[b]), max(self.xmax[a], self.xmax[b])
        self.thick[a] = max(self.thick[a], self.thick[b])
        self.area[a] += self.area[b]
        self.alive[b] = False

    def _chain_from(self, a: int) -> bool:
        """Join a with the group on its right while they touch one-to-one without overlapping along x."""
        merged = False
        while len(self.right[a]) == 1:
            (b,) = self.right[a]
            if len(self.left[b]) != 1 or not self.joinable(a, b):
                break
            if self.cmax[a] > self.cmin[b] + max(self.tol, self.eps):
                break
            self.merge(a, b, core=True)
            merged = True
        return merged

    def _fold(self, s: int) -> int:
        """Fold sliver s into the neighbour it shares most boundary with (if joinable); that one, or -1."""
        best, best_len = -1, -1.0
        for n in sorted(set(self.right[s]) | set(self.left[s])):
            length = self.shared(s, n)
            if length > best_len and self.joinable(s, n):
                best, best_len = n, length
        if best >= 0:
            if self.sliver(best):
                self.cmin[best] = min(self.cmin[best], self.cmin[s])
                self.cmax[best] = max(self.cmax[best], self.cmax[s])
            self.merge(best, s, core=False)
        return best

    def run(self) -> np.ndarray:
        """Chain groups to a standstill, fold the smallest foldable sliver, repeat; the final label per piece."""
        n = len(self.alive)
        dirty = set(range(n))
        heap = [(self.area[g], g) for g in range(n) if self.sliver(g)] if self.tol > 0 else []
        heapq.heapify(heap)

        def touched(g: int) -> None:
            around = {g} | set(self.right[g]) | set(self.left[g])
            dirty.update(around)
            if self.tol > 0:
                for h in around:
                    if self.sliver(h):
                        heapq.heappush(heap, (self.area[h], h))

        while True:
            while dirty:
                a = dirty.pop()
                if self.alive[a] and self._chain_from(a):
                    touched(a)
            folded = False
            while heap and not folded:
                area, s = heapq.heappop(heap)
                if not self.alive[s] or area != self.area[s] or not self.sliver(s):
                    continue
                target = self._fold(s)
                if target >= 0:
                    touched(target)
                    folded = True
            if not folded:
                break
        root = self.parent
        while True:
            up = root[root]
            if np.array_equal(up, root):
                break
            root = up
        return root[self.label]


def _piece_polygons(tz: Trapezoids) -> np.ndarray:
    """Each piece as a shapely polygon whose vertical sides also carry the corners of the pieces they touch,
    so that all pieces form a conforming coverage (no T-junctions)."""
    n = len(tz.slab)
    x0, x1 = tz.xs[tz.slab], tz.xs[tz.slab + 1]
    idx = np.arange(n)
    corners = [
        (idx, 0, x0, tz.left[:, 0], 0.0),
        (idx, 1, x1, tz.right[:, 0], 0.0),
        (idx, 3, x1, tz.right[:, 1], 0.0),
        (idx, 4, x0, tz.left[:, 1], 0.0),
    ]
    p, q = tz.adjacency[:, 0], tz.adjacency[:, 1]
    for end in (0, 1):
        yq = tz.left[q, end]
        inside = (yq > tz.right[p, 0]) & (yq < tz.right[p, 1])
        corners.append((p[inside], 2, x1[p[inside]], yq[inside], yq[inside]))
        yp = tz.right[p, end]
        inside = (yp > tz.left[q, 0]) & (yp < tz.left[q, 1])
        corners.append((q[inside], 5, x0[q[inside]], yp[inside], -yp[inside]))
    piece = np.concatenate([c[0] for c in corners])
    rank = np.concatenate([np.full(len(c[0]), c[1]) for c in corners])
    xy = np.column_stack([np.concatenate([c[2] for c in corners]), np.concatenate([c[3] for c in corners])])
    key = np.concatenate([np.broadcast_to(c[4], len(c[0])) for c in corners])
    order = np.lexsort((key, rank, piece))
    piece, xy = piece[order], xy[order]
    same = np.concatenate([[False], (piece[1:] == piece[:-1]) & np.all(xy[1:] == xy[:-1], axis=1)])
    piece, xy = piece[~same], xy[~same]
    rings = shapely.linearrings(xy, indices=piece)
    return shapely.polygons(rings)


def _drop_collinear(ring: np.ndarray) -> np.ndarray:
    """Remove ring vertices lying inside a straight non-vertical stretch (left by cuts along an edge)."""
    pts = ring[:-1]
    prev, nxt = pts - np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0) - pts
    cross = prev[:, 0] * nxt[:, 1] - prev[:, 1] * nxt[:, 0]
    scale = np.hypot(*prev.T) * np.hypot(*nxt.T)
    flat = (np.abs(cross) <= _EPS_REL * scale) & (np.einsum("ij,ij->i", prev, nxt) > 0)
    drop = flat & (prev[:, 0] != 0) & (nxt[:, 0] != 0)
    kept = pts[~drop] if (~drop).sum() >= 3 else pts
    return np.vstack([kept, kept[:1]])


def _cell_polygon(pieces: np.ndarray) -> Polygon:
    """The union of one cell's pieces (rotated frame) as a polygon without redundant vertices."""
    u = shapely.coverage_union_all(pieces) if len(pieces) > 1 else pieces[0]
    if not isinstance(u, Polygon) or not u.is_valid:
        u = shapely.union_all(pieces)
    if not isinstance(u, Polygon):
        raise ValueError(f"a cell came out as a {u.geom_type}, not one polygon")
    shell = _drop_collinear(np.asarray(u.exterior.coords))
    return Polygon(shell, [_drop_collinear(np.asarray(r.coords)) for r in u.interiors])


def monotone_cells(
    area: Polygon | MultiPolygon, rotation_deg: float, origin: tuple[float, float], tolerance_m: float
) -> tuple[Polygon, ...]:
    """Boustrophedon cells of `area` (holes allowed) along the direction that `rotation_deg` about `origin`
    turns onto +y: each cell is met by every pass line in one interval, up to slivers under `tolerance_m`.

    A split or merge event whose extra branch is narrower than tolerance_m across x or thinner than it
    across y does not start a cell: the branch is folded into the neighbour it shares most boundary with.
    Cells come back in world coordinates, without holes, ordered along the rotated x then y.
    """
    if area.is_empty:
        return ()
    if not area.is_valid:
        raise ValueError(f"monotone_cells needs a valid polygon: {shapely.is_valid_reason(area)}")
    theta = np.radians(rotation_deg)
    o = np.asarray(origin, dtype=float)
    edges = rotate(ring_edges(area) - o, np.array([theta]))[0]
    edges = edges[np.any(edges[:, 0] != edges[:, 1], axis=1)]
    tz = trapezoids(edges)
    if len(tz.slab) == 0:
        return ()
    label = _Groups(tz, _chains(tz), float(tolerance_m), _eps(edges)).run()
    polys = _piece_polygons(tz)
    order = np.argsort(label, kind="stable")
    bounds = np.flatnonzero(np.diff(label[order])) + 1
    cells = []
    for members in np.split(order, bounds):
        cell = _cell_polygon(polys[members])
        cells.append((cell.bounds[0], cell.bounds[1], cell))
    cells.sort(key=lambda c: (c[0], c[1]))
    back = lambda xy: unrotate(xy, theta) + o  # noqa: E731
    return tuple(shapely.transform(c, back) for _, _, c in cells)


def shared_length(a: BaseGeometry, b: BaseGeometry) -> float:
    """Length of the boundary two polygons share."""
    return float(shapely.intersection(a.boundary, b.boundary).length)


def _simple_union(a: Polygon, b: Polygon) -> Polygon | None:
    """a ∪ b when it is one valid polygon without holes, else None."""
    u = shapely.union(a, b)
    if isinstance(u, Polygon) and u.is_valid and not u.interiors:
        return u
    return None


def merge_cells(
    cells: tuple[Polygon, ...] | list[Polygon], spacing_m: float, search: Search
) -> tuple[tuple[Polygon, Direction], ...]:
    """Greedily merge neighbouring cells (sharing more than `spacing_m` of boundary) whose union still has
    a continuous driving direction by `search`, the longest shared boundary first; each final cell comes
    with the direction `search` finds for it."""
    live: dict[int, Polygon] = dict(enumerate(cells))
    members: dict[int, frozenset[int]] = {i: frozenset([i]) for i in live}
    found: dict[frozenset[int], Direction] = {}
    failed: set[frozenset[int]] = set()

    def direction(key: frozenset[int], poly: Polygon) -> Direction:
        if key not in found:
            found[key] = search(poly)
        return found[key]

    shared: dict[tuple[int, int], float] = {}
    ids = list(live)
    if len(ids) > 1:
        tree = shapely.STRtree([live[i] for i in ids])
        left, right = tree.query([live[i] for i in ids], predicate="intersects")
        for i, j in zip(left.tolist(), right.tolist()):
            if i < j:
                shared[(ids[i], ids[j])] = shared_length(live[ids[i]], live[ids[j]])
    nxt = len(cells)
    while True:
        order = sorted(((v, k) for k, v in shared.items() if v > spacing_m), key=lambda t: (-t[0], t[1]))
        done = False
        for _, (i, j) in order:
            key = members[i] | members[j]
            if key in failed:
                continue
            union = _simple_union(live[i], live[j])
            if union is None or not direction(key, union).continuous:
                failed.add(key)
                continue
            new = nxt
            nxt += 1
            live[new], members[new] = union, key
            for k in (i, j):
                del live[k]
            for a, b in list(shared):
                if a in (i, j) or b in (i, j):
                    other = b if a in (i, j) else a
                    length = shared.pop((a, b))
                    if other not in (i, j):
                        pair = (min(other, new), max(other, new))
                        shared[pair] = shared.get(pair, 0.0) + length
            done = True
            break
        if not done:
            break
    return tuple((live[k], direction(members[k], live[k])) for k in sorted(live))


def decompose(
    field_polygon: Polygon, spacing_m: float, search: Search, tolerance_m: float
) -> tuple[tuple[Polygon, Direction], ...]:
    """Cells of a field, each with its driving direction: the whole field when `search` finds it continuous
    and it has no holes, else its boustrophedon cells along that direction, merged where still continuous."""
    d = search(field_polygon)
    if d.continuous and not field_polygon.interiors:
        return ((field_polygon, d),)
    cells = monotone_cells(field_polygon, d.rotation_deg, d.origin, tolerance_m)
    if len(cells) == 1 and not field_polygon.interiors:
        return ((field_polygon, d),)
    return merge_cells(cells, spacing_m, search)


def cut_at_steps(cells: tuple[tuple[Polygon, Direction], ...],
                 spacing_m: float) -> tuple[tuple[Polygon, Direction], ...]:
    """Each cell cut along its passes at its steps (stretches of its boundary along the passes longer
    than STEP_SHARE pass spacings: the field's, or where a neighbouring cell ends), the pieces keeping
    the cell's direction."""
    return tuple((c, d) for cell, d in cells
                 for c in step_cuts(cell, d.rotation_deg, d.origin, STEP_SHARE * spacing_m, spacing_m))

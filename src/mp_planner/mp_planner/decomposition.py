"""Vertical trapezoidal (sweep-line) cell decomposition of the free space, and its graph.

The free space and the C-targets inside it form a planar arrangement (their boundaries,
noded where they cross). One left-to-right sweep over its vertices cuts every face of the
arrangement by vertical segments through each vertex, up and down to the nearest edges
(Latombe, *Robot Motion Planning*, section 5.1): each cell is a trapezoid (or triangle)
bounded by one edge below, one edge above and two vertical sides, so convex; nu vertices give
O(nu) cells in O(nu log nu) time. A cell is labelled with the C-targets (tracks) containing
it: the empty label is a void cell, ``{j}`` an observation cell of track j.

The connectivity graph joins two cells when they share a boundary piece of positive length:
a vertical side (cells closed and opened at the same sweep position) or an edge of the
arrangement with cells on both sides (the boundary of a C-target inside the free space).
Links carry the shared ``segment``, its ``length`` and ``midpoint``, and the ``distance``
between the two centroids.
"""

from dataclasses import dataclass, field
from typing import Optional, Sequence

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient
from shapely.ops import polygonize

from mp_planner.cspace import polygons


@dataclass
class Cell:
    """A convex cell: x range, the edges below and above it, and its label."""

    index: int
    label: frozenset
    polygon: Polygon
    centroid: tuple[float, float]


@dataclass
class Decomposition:
    """Cells of the free space and the graph joining those that share a boundary piece."""

    cells: list[Cell]
    graph: nx.Graph
    free: BaseGeometry
    _tree: Optional[shapely.STRtree] = field(default=None, repr=False)

    def locate(self, x: float, y: float, tolerance: float = 1e-6) -> Optional[int]:
        """Return the cell containing (x, y) (or nearest within ``tolerance``), else None."""
        if self._tree is None:
            self._tree = shapely.STRtree([c.polygon for c in self.cells])
        p = Point(x, y)
        hits = self._tree.query(p, predicate='intersects')
        if len(hits):
            return int(min(hits))
        near = self._tree.query_nearest(p, max_distance=tolerance)
        return int(near[0]) if len(near) else None


class _Edges:
    """Non-vertical edges of the arrangement: endpoints (x1 < x2) and the faces around."""

    def __init__(self):
        self.index: dict = {}
        self.x1: list[float] = []
        self.y1: list[float] = []
        self.x2: list[float] = []
        self.y2: list[float] = []
        self.above: list[int] = []
        self.below: list[int] = []

    def add(self, p: tuple, q: tuple, face: int) -> None:
        left, right = (p, q) if p[0] < q[0] else (q, p)
        key = (left, right)
        e = self.index.get(key)
        if e is None:
            e = self.index[key] = len(self.x1)
            self.x1.append(left[0])
            self.y1.append(left[1])
            self.x2.append(right[0])
            self.y2.append(right[1])
            self.above.append(-1)
            self.below.append(-1)
        # Rings are oriented with the face on their left: rightward means face above.
        if q[0] > p[0]:
            self.above[e] = face
        else:
            self.below[e] = face

    def y_at(self, e: int, x: float) -> float:
        if x == self.x1[e]:
            return self.y1[e]
        if x == self.x2[e]:
            return self.y2[e]
        return self.y1[e] + (self.y2[e] - self.y1[e]) * (x - self.x1[e]) / (
            self.x2[e] - self.x1[e])

    def slope(self, e: int) -> float:
        return (self.y2[e] - self.y1[e]) / (self.x2[e] - self.x1[e])


def grid_size(geom: BaseGeometry) -> float:
    """Return the precision grid of the arrangement: 1e-10 of the extent (1 nm at 10 m)."""
    minx, miny, maxx, maxy = geom.bounds if not geom.is_empty else (0.0, 0.0, 1.0, 1.0)
    return 1e-10 * max(1.0, maxx - minx, maxy - miny)


def _faces(free: BaseGeometry, regions: Sequence[BaseGeometry],
           grid: float) -> list[tuple[Polygon, frozenset]]:
    """Return the faces of the arrangement of ``free`` and ``regions``, with their labels.

    Boundaries that run along each other (a C-target clipped to the free space follows the
    C-obstacles) are nearly, not exactly, equal in floating point; snap rounding on
    ``grid`` nodes them consistently, so no sliver face appears between them.
    """
    regions = [r for r in regions if not r.is_empty]
    if not regions:
        return [(p, frozenset()) for p in polygons(free)]
    lines = shapely.union_all([free.boundary, *[r.boundary for r in regions]],
                              grid_size=grid)
    out = []
    prepared = [shapely.prepared.prep(r) for r in regions]
    free_p = shapely.prepared.prep(free)
    slivers = []
    for face in polygonize(lines):
        if face.area <= 0.0:
            continue
        if face.area < SLIVER_WIDTH * grid * face.length:
            slivers.append(face)
            continue
        inside = face.representative_point()
        if not free_p.contains(inside):
            continue
        out.append((face, frozenset(j for j, r in enumerate(prepared) if r.contains(inside))))
    return _merge_slivers(out, slivers, grid)


SLIVER_WIDTH = 10.0
"""Faces thinner on average than this many grid steps are merged into a neighbour."""


def _merge_slivers(faces: list, slivers: list, grid: float) -> list:
    """Merge each sliver face into the face it shares the most boundary with.

    Near-coincident boundaries can leave faces a few grid steps wide even after snap
    rounding; as cells they would be needles. A sliver next to no kept face (between an
    obstacle and the outside) is dropped. Either way the region changes by less than
    ``SLIVER_WIDTH * grid`` times the sliver's length.
    """
    if not slivers:
        return faces
    tree = shapely.STRtree([f for f, _ in faces])
    faces = list(faces)
    for sliver in slivers:
        reach = sliver.buffer(SLIVER_WIDTH * grid)
        best, best_len = None, 0.0
        for j in tree.query(reach):
            shared = reach.intersection(faces[j][0].boundary).length
            if shared > best_len:
                best, best_len = j, shared
        if best is not None:
            merged = shapely.union(faces[best][0], sliver, grid_size=grid)
            faces[best] = (max(polygons(merged), key=lambda p: p.area), faces[best][1])
    return faces


def decompose(free: BaseGeometry, regions: Sequence[BaseGeometry] = ()) -> Decomposition:
    """Decompose ``free`` into convex cells, cut also along the boundaries of ``regions``.

    ``regions`` are the C-targets, unclipped (the arrangement clips them to ``free``); a
    cell's label is the set of indices of the regions that contain it. Coordinates are first
    snapped to :func:`grid_size` and sliver faces merged (see ``_merge_slivers``), so the cells
    partition ``free`` up to ``SLIVER_WIDTH`` grid steps along its boundaries;
    ``Decomposition.free`` is the region they partition exactly.
    """
    grid = grid_size(free)
    free = shapely.set_precision(free, grid)
    regions = [shapely.set_precision(r, grid) for r in regions]
    faces = _faces(free, regions, grid)
    edges = _Edges()
    starts: dict[float, list[int]] = {}
    ends: dict[float, list[int]] = {}
    vertex_ys: dict[float, set] = {}
    for f, (face, _) in enumerate(faces):
        face = orient(face, 1.0)
        for ring in [face.exterior, *face.interiors]:
            pts = [tuple(map(float, c)) for c in ring.coords]
            for p, q in zip(pts, pts[1:]):
                vertex_ys.setdefault(p[0], set()).add(p[1])
                if p[0] != q[0]:
                    edges.add(p, q, f)
    for e in range(len(edges.x1)):
        starts.setdefault(edges.x1[e], []).append(e)
        ends.setdefault(edges.x2[e], []).append(e)
    minx, miny, maxx, maxy = free.bounds if not free.is_empty else (0, 0, 1, 1)
    eps = 1e-9 * max(1.0, maxx - minx, maxy - miny)

    active: list[int] = []
    # Bottom edge -> (top edge, x_left, vertical sides shared with cells closed before).
    open_cells: dict[int, tuple[int, float, list]] = {}
    rings: list[list[tuple[float, float]]] = []
    bounds: list[tuple[int, int, float, float]] = []  # (bottom, top, x_left, x_right)
    graph = nx.Graph()

    def span(x: float, y: float) -> range:
        """Return the intervals (k: between active[k] and active[k+1]) that touch y at x."""
        lo, hi = 0, len(active)
        while lo < hi:  # first k with y_at(active[k]) >= y - eps
            mid = (lo + hi) // 2
            if edges.y_at(active[mid], x) < y - eps:
                lo = mid + 1
            else:
                hi = mid
        first = lo
        hi = len(active)
        while lo < hi:  # first k with y_at(active[k]) > y + eps
            mid = (lo + hi) // 2
            if edges.y_at(active[mid], x) <= y + eps:
                lo = mid + 1
            else:
                hi = mid
        return range(max(first - 1, 0), min(lo, len(active) - 1))

    for x in sorted(vertex_ys):
        ys = sorted(vertex_ys[x])
        touched = sorted({k for y in ys for k in span(x, y)})
        closed = []
        for k in touched:
            b = active[k]
            if b in open_cells:
                t, x_left, sides = open_cells.pop(b)
                cid = _emit(rings, bounds, edges, b, t, x_left, x)
                if cid is not None:
                    closed.append((edges.y_at(b, x), edges.y_at(t, x), cid))
                    for other, p, q in sides:
                        _add_link(graph, cid, other, p, q)
        for e in ends.get(x, ()):
            k = _find(active, edges, e, x, eps)
            del active[k]
        for e in sorted(starts.get(x, ()), key=lambda e: (edges.y1[e], edges.slope(e))):
            key = (edges.y1[e], edges.slope(e))
            lo, hi = 0, len(active)
            while lo < hi:
                mid = (lo + hi) // 2
                m = active[mid]
                if (edges.y_at(m, x), edges.slope(m)) < key:
                    lo = mid + 1
                else:
                    hi = mid
            active.insert(lo, e)
        for k in sorted({k for y in ys for k in span(x, y)}):
            b, t = active[k], active[k + 1]
            if edges.above[b] < 0 or b in open_cells:
                continue
            # A cell opened here shares a vertical side with each cell just closed whose
            # y range overlaps its own (both lists are short: the cells around the vertices).
            y0, y1 = edges.y_at(b, x), edges.y_at(t, x)
            sides = [(cid, (x, max(y0, c0)), (x, min(y1, c1))) for c0, c1, cid in closed
                     if min(y1, c1) - max(y0, c0) > eps]
            open_cells[b] = (t, x, sides)
    # Shapely objects in bulk: one call for all cells, not one per cell.
    sizes = [len(r) for r in rings]
    polys = shapely.polygons(shapely.linearrings(
        np.array([p for r in rings for p in r]).reshape(-1, 2),
        indices=np.repeat(np.arange(len(rings)), sizes))) if rings else []
    cents = shapely.get_coordinates(shapely.centroid(polys)) if rings else []
    cells = []
    for cid, ((b, _, _, _), poly, c) in enumerate(zip(bounds, polys, cents)):
        label = faces[edges.above[b]][1]
        cells.append(Cell(cid, label, poly, (float(c[0]), float(c[1]))))
        graph.add_node(cid, centroid=(float(c[0]), float(c[1])), label=label)
    _link_across_edges(graph, bounds, edges, eps)
    for a, b, data in graph.edges(data=True):  # the rewards' d(l, r), computed once
        (xa, ya), (xb, yb) = cells[a].centroid, cells[b].centroid
        data['distance'] = float(np.hypot(xb - xa, yb - ya))
    region = shapely.union_all([f for f, _ in faces]) if faces else free
    return Decomposition(cells, graph, region)


def _find(active: list[int], edges: _Edges, e: int, x: float, eps: float) -> int:
    """Return the position of edge ``e`` in the active list (it ends at x)."""
    y = edges.y2[e]
    lo, hi = 0, len(active)
    while lo < hi:
        mid = (lo + hi) // 2
        if edges.y_at(active[mid], x) < y - eps:
            lo = mid + 1
        else:
            hi = mid
    for k in range(max(lo - 2, 0), len(active)):
        if active[k] == e:
            return k
    raise RuntimeError(f'sweep lost edge {e}')  # would be a bug in the arrangement


def _emit(rings, bounds, edges, b, t, x_left, x_right) -> Optional[int]:
    """Record the trapezoid between edges b and t over [x_left, x_right]; return its index."""
    if x_right <= x_left:
        return None
    yb0, yb1 = edges.y_at(b, x_left), edges.y_at(b, x_right)
    yt0, yt1 = edges.y_at(t, x_left), edges.y_at(t, x_right)
    if yt0 - yb0 + yt1 - yb1 <= 0.0:
        return None  # a sliver between edges that meet at both ends: no area
    pts = [(x_left, yb0), (x_right, yb1), (x_right, yt1), (x_left, yt0)]
    rings.append([p for i, p in enumerate(pts) if p != pts[i - 1]])
    bounds.append((b, t, x_left, x_right))
    return len(rings) - 1


def _link_across_edges(graph: nx.Graph, bounds: list, edges: _Edges, eps: float) -> None:
    """Join cells above and below an arrangement edge where their x ranges overlap."""
    above: dict[int, list] = {}
    below: dict[int, list] = {}
    for cid, (b, t, xl, xr) in enumerate(bounds):
        above.setdefault(b, []).append((xl, xr, cid))  # the cell lies above its bottom edge
        below.setdefault(t, []).append((xl, xr, cid))
    for e, ups in above.items():
        downs = below.get(e)
        if not downs:
            continue
        ups.sort()
        downs.sort()
        i = j = 0
        while i < len(ups) and j < len(downs):
            x0 = max(ups[i][0], downs[j][0])
            x1 = min(ups[i][1], downs[j][1])
            # Compare the piece's length, not its x extent: a steep edge shares much
            # boundary over a tiny x range.
            if x1 > x0:
                p, q = (x0, edges.y_at(e, x0)), (x1, edges.y_at(e, x1))
                if np.hypot(q[0] - p[0], q[1] - p[1]) > eps:
                    _add_link(graph, ups[i][2], downs[j][2], p, q)
            if ups[i][1] < downs[j][1]:
                i += 1
            else:
                j += 1


def _add_link(graph: nx.Graph, a: int, b: int, p: tuple, q: tuple) -> None:
    length = float(np.hypot(q[0] - p[0], q[1] - p[1]))
    graph.add_edge(a, b, segment=(p, q), length=length,
                   midpoint=(0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])))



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

from bisect import bisect_left, bisect_right
from dataclasses import dataclass, field
import threading
from typing import Iterable, Iterator, Optional, Sequence, TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import polygonize

from mp_planner.cspace import polygons

if TYPE_CHECKING:
    import networkx as nx


@dataclass
class Cell:
    """A convex cell: x range, the edges below and above it, and its label."""

    index: int
    label: frozenset
    polygon: Polygon
    centroid: tuple[float, float]


class CellLinks:
    """The cell graph as plain dicts: what the planner reads, without networkx.

    ``nodes[c]`` are cell c's attributes (``centroid``, ``label``), ``adj[c][n]`` the link's
    (``segment``, ``length``, ``midpoint``, ``distance``: one dict, shared by both ends) and
    ``edges[a, b]`` the same. Built by the steps of networkx's ``add_edges_from`` and
    ``add_nodes_from``, so its orders (of the cells, of each cell's neighbours: the channel
    search's tie-breaks) are those of :attr:`Decomposition.graph`, which replays them into a
    ``networkx.Graph`` when first asked for (networkx takes some 0.1 s to import).
    """

    def __init__(self) -> None:
        self.nodes: dict[int, dict] = {}
        self.adj: dict[int, dict[int, dict]] = {}
        self.edges = _LinkView(self.adj)
        self._steps: list[tuple[str, list]] = []
        self._graph: Optional['nx.Graph'] = None

    @classmethod
    def from_networkx(cls, graph: 'nx.Graph') -> 'CellLinks':
        """Return the links of a networkx graph (its orders, its attribute dicts)."""
        links = cls()
        links.nodes.update(graph.nodes.items())
        links.adj.update((n, dict(nbrs)) for n, nbrs in graph.adj.items())
        links._graph = graph
        return links

    def add_edges_from(self, edges: Iterable[tuple[int, int, dict]]) -> None:
        """Add links ``(a, b, attributes)`` as networkx's ``add_edges_from`` adds such triples.

        A link added again updates its attributes; a cell is added at its first link.
        """
        edges = list(edges)
        self._steps.append(('edges', edges))
        for a, b, attributes in edges:
            for n in (a, b):
                if n not in self.nodes:
                    self.adj[n] = {}
                    self.nodes[n] = {}
            data = self.adj[a].get(b, {})
            data.update(attributes)
            self.adj[a][b] = data
            self.adj[b][a] = data

    def add_nodes_from(self, nodes: Iterable[tuple[int, dict]]) -> None:
        """Add cells ``(c, attributes)`` as networkx's ``add_nodes_from`` adds such pairs.

        A cell added again (or first added by a link) updates its attributes.
        """
        nodes = list(nodes)
        self._steps.append(('nodes', nodes))
        for n, attributes in nodes:
            if n not in self.nodes:
                self.adj[n] = {}
                self.nodes[n] = {}
            self.nodes[n].update(attributes)

    def number_of_edges(self) -> int:
        """Return the number of links."""
        return sum(len(nbrs) + (n in nbrs) for n, nbrs in self.adj.items()) // 2

    def edges_data(self) -> Iterator[tuple[int, int, dict]]:
        """Yield each link once, ``(a, b, attributes)``, in networkx's ``edges()`` order."""
        seen: set[int] = set()
        for n, nbrs in self.adj.items():
            for nbr, data in nbrs.items():
                if nbr not in seen:
                    yield n, nbr, data
            seen.add(n)

    def to_networkx(self) -> 'nx.Graph':
        """Return the links as a networkx Graph (the same one each time).

        It is made from the steps that built the links, once: a snapshot, with attribute
        dicts of its own (a change to it is not seen in the links, nor the other way).
        """
        if self._graph is None:
            import networkx as nx
            graph = nx.Graph()
            for kind, items in self._steps:
                (graph.add_edges_from if kind == 'edges' else graph.add_nodes_from)(items)
            self._graph, self._steps = graph, []
        return self._graph


class _LinkView:
    """``edges[a, b]``: the link's attributes, as networkx's edge view gives them."""

    def __init__(self, adj: dict[int, dict[int, dict]]):
        self._adj = adj

    def __getitem__(self, pair: tuple[int, int]) -> dict:
        a, b = pair
        return self._adj[a][b]


@dataclass
class Decomposition:
    """Cells of the free space and the graph joining those that share a boundary piece."""

    cells: list[Cell]
    links: CellLinks
    free: BaseGeometry
    _tree: Optional[shapely.STRtree] = field(default=None, repr=False)

    @property
    def graph(self) -> 'nx.Graph':
        """The cell graph as a ``networkx.Graph`` (nodes: cells; edges: their links)."""
        return self.links.to_networkx()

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


def grid_size(geom: BaseGeometry) -> float:
    """Return the precision grid of the arrangement: 1e-10 of the extent (1 nm at 10 m)."""
    minx, miny, maxx, maxy = geom.bounds if not geom.is_empty else (0.0, 0.0, 1.0, 1.0)
    return 1e-10 * max(1.0, maxx - minx, maxy - miny)


def _faces(free: BaseGeometry, regions: Sequence[BaseGeometry], grid: float,
           free_boundary: BaseGeometry) -> list[tuple[Polygon, frozenset]]:
    """Return the faces of the arrangement of ``free`` and ``regions``, with their labels.

    Boundaries that run along each other (a C-target clipped to the free space follows the
    C-obstacles) are nearly, not exactly, equal in floating point; snap rounding on
    ``grid`` nodes them consistently, so no sliver face appears between them.
    """
    regions = [r for r in regions if not r.is_empty]
    if not regions:
        return [(p, frozenset()) for p in polygons(free)]
    shapes = _array(regions)
    lines = shapely.union_all([free_boundary, *shapely.boundary(shapes)], grid_size=grid)
    found = list(polygonize(lines))
    if not found:
        return _merge_slivers([], [], grid)
    every = _array(found)
    areas = shapely.area(every).tolist()
    lengths = shapely.length(every).tolist()
    slivers, kept = [], []
    for i, (area, length) in enumerate(zip(areas, lengths)):
        if area <= 0.0:
            continue
        if area < SLIVER_WIDTH * grid * length:
            slivers.append(found[i])
        else:
            kept.append(i)
    # One vectorised point-on-surface and one containment matrix instead of a prepared
    # predicate per face and region: the same GEOS calls, without a Python round trip each.
    inside = shapely.point_on_surface(every[kept])
    shapely.prepare(free)
    shapely.prepare(shapes)
    in_free = shapely.contains(free, inside).tolist()
    within = shapely.contains(shapes[:, None], inside[None, :]).T.tolist()
    out = [(found[i], frozenset(j for j, hit in enumerate(row) if hit))
           for i, ok, row in zip(kept, in_free, within) if ok]
    return _merge_slivers(out, slivers, grid)


def _array(geoms: Sequence[BaseGeometry]) -> np.ndarray:
    """Return ``geoms`` as a 1-d object array (numpy would look inside some geometries)."""
    out = np.empty(len(geoms), dtype=object)
    out[:] = list(geoms)
    return out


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


_SNAPPED: dict = {}
"""Recent inputs ``free`` (by identity, the object kept so its id is not reused) -> the
snapped free space and what depends on it alone; the planner decomposes one free space
for every radius and hypothesis set, and shapely geometries are immutable."""
_SNAPPED_SIZE = 4
_SNAPPED_LOCK = threading.Lock()


def _snapped(free: BaseGeometry) -> tuple:
    """Return ``(grid, snapped free, its boundary, eps)`` of ``free``, cached."""
    hit = _SNAPPED.get(id(free))
    if hit is not None and hit[0] is free:
        return hit[1]
    grid = grid_size(free)
    snapped = shapely.set_precision(free, grid)
    minx, miny, maxx, maxy = snapped.bounds if not snapped.is_empty else (0, 0, 1, 1)
    eps = 1e-9 * max(1.0, maxx - minx, maxy - miny)
    value = (grid, snapped, snapped.boundary, eps)
    with _SNAPPED_LOCK:
        while len(_SNAPPED) >= _SNAPPED_SIZE:
            del _SNAPPED[next(iter(_SNAPPED))]
        _SNAPPED[id(free)] = (free, value)
    return value


def decompose(free: BaseGeometry, regions: Sequence[BaseGeometry] = ()) -> Decomposition:
    """Decompose ``free`` into convex cells, cut also along the boundaries of ``regions``.

    ``regions`` are the C-targets, unclipped (the arrangement clips them to ``free``); a
    cell's label is the set of indices of the regions that contain it. Coordinates are first
    snapped to :func:`grid_size` and sliver faces merged (see ``_merge_slivers``), so the cells
    partition ``free`` up to ``SLIVER_WIDTH`` grid steps along its boundaries;
    ``Decomposition.free`` is the region they partition exactly.
    """
    grid, free, free_boundary, eps = _snapped(free)
    regions = list(regions)
    regions = list(shapely.set_precision(_array(regions), grid)) if regions else []
    faces = _faces(free, regions, grid, free_boundary)
    # Edges of the arrangement (non-vertical), numbered in the order the faces' rings first
    # meet them: endpoints (x1 < x2), slope and the faces above and below, as plain lists.
    index: dict = {}
    x1s: list = []
    y1s: list = []
    x2s: list = []
    y2s: list = []
    above: list = []
    below: list = []
    vertex_ys: dict[float, set] = {}
    if faces:
        oriented = shapely.orient_polygons(_array([f for f, _ in faces]), exterior_cw=False)
        rings, ring_face = shapely.get_rings(oriented, return_index=True)
        xy, ring_of = shapely.get_coordinates(rings, return_index=True)
        cx, cy = xy[:, 0].tolist(), xy[:, 1].tolist()
        face_of = ring_face[ring_of].tolist()
        same_ring = (ring_of[1:] == ring_of[:-1]).tolist()
        for i, linked in enumerate(same_ring):
            if not linked:
                continue
            px, py, qx, qy = cx[i], cy[i], cx[i + 1], cy[i + 1]
            vertex_ys.setdefault(px, set()).add(py)
            if px == qx:
                continue
            if px < qx:
                key = ((px, py), (qx, qy))
            else:
                key = ((qx, qy), (px, py))
            e = index.get(key)
            if e is None:
                e = index[key] = len(x1s)
                (lx, ly), (rx, ry) = key
                x1s.append(lx)
                y1s.append(ly)
                x2s.append(rx)
                y2s.append(ry)
                above.append(-1)
                below.append(-1)
            # Rings are oriented with the face on their left: rightward means face above.
            if qx > px:
                above[e] = face_of[i]
            else:
                below[e] = face_of[i]
    dys = [b - a for a, b in zip(y1s, y2s)]
    dxs = [b - a for a, b in zip(x1s, x2s)]
    slopes = [dy / dx for dy, dx in zip(dys, dxs)]
    starts: dict[float, list[int]] = {}
    ends: dict[float, list[int]] = {}
    for e in range(len(x1s)):
        starts.setdefault(x1s[e], []).append(e)
        ends.setdefault(x2s[e], []).append(e)

    def y_at(e: int, x: float) -> float:
        if x == x1s[e]:
            return y1s[e]
        if x == x2s[e]:
            return y2s[e]
        return y1s[e] + dys[e] * (x - x1s[e]) / dxs[e]

    active: list[int] = []
    # Bottom edge -> (top edge, x_left, y of the bottom and top there, vertical sides shared
    # with cells closed before).
    open_cells: dict[int, tuple] = {}
    flat: list[float] = []  # the cells' ring coordinates, x and y in turn
    sizes: list[int] = []
    bounds: list[tuple[int, int, float, float]] = []  # (bottom, top, x_left, x_right)
    links: list[tuple] = []  # (cell, cell, p, q) in the order the graph takes them

    def touched(ya: list, ys: list) -> list:
        """Return the intervals (k: between active[k] and active[k+1]) that touch ys at x.

        ``ya`` is the active edges' y at x (computed once per x: a probe is a list lookup,
        not a y_at call). bisect probes in the order of the plain loop on ``(lo + hi) // 2``, so
        a list out of order by rounding still gives the same intervals.
        """
        top = len(ya) - 1
        if len(ys) == 1:  # the common case: one range, already sorted
            y = ys[0]
            first = bisect_left(ya, y - eps)
            last = bisect_right(ya, y + eps, first)
            return range(first - 1 if first > 0 else 0, last if last < top else top)
        out = set()
        for y in ys:
            first = bisect_left(ya, y - eps)
            last = bisect_right(ya, y + eps, first)
            out.update(range(max(first - 1, 0), min(last, top)))
        return sorted(out)

    for x in sorted(vertex_ys):
        ys = sorted(vertex_ys[x])
        ya = [y1s[e] if x == x1s[e] else y2s[e] if x == x2s[e] else
              y1s[e] + dys[e] * (x - x1s[e]) / dxs[e] for e in active]
        closed = []
        for k in touched(ya, ys):
            b = active[k]
            if b in open_cells:
                t, x_left, yb0, yt0, sides = open_cells.pop(b)
                if x <= x_left:
                    continue
                yb1, yt1 = ya[k], y_at(t, x)
                if yt0 - yb0 + yt1 - yb1 <= 0.0:
                    continue  # a sliver between edges that meet at both ends: no area
                cid = len(bounds)
                # The trapezoid, without repeated corners (x_left < x, so only the
                # vertical sides can close up).
                if yb0 != yt0:
                    flat += (x_left, yb0, x, yb1)
                else:
                    flat += (x, yb1)
                if yt1 != yb1:
                    flat += (x, yt1, x_left, yt0)
                else:
                    flat += (x_left, yt0)
                sizes.append(2 + (yb0 != yt0) + (yt1 != yb1))
                bounds.append((b, t, x_left, x))
                closed.append((yb1, yt1, cid))
                for other, p, q in sides:
                    links.append((cid, other, p, q))
        for e in ends.get(x, ()):
            near = bisect_left(ya, y2s[e] - eps)
            for k in range(max(near - 2, 0), len(active)):
                if active[k] == e:
                    break
            else:
                raise RuntimeError(f'sweep lost edge {e}')  # a bug in the arrangement
            del active[k]
            del ya[k]
        new = starts.get(x)
        if new:
            for e in sorted(new, key=lambda e: (y1s[e], slopes[e])):
                key = (y1s[e], slopes[e])
                lo, hi = 0, len(active)
                while lo < hi:
                    mid = (lo + hi) // 2
                    if (ya[mid], slopes[active[mid]]) < key:
                        lo = mid + 1
                    else:
                        hi = mid
                active.insert(lo, e)
                ya.insert(lo, y1s[e])
        for k in touched(ya, ys):
            b = active[k]
            if above[b] < 0 or b in open_cells:
                continue
            t = active[k + 1]
            # A cell opened here shares a vertical side with each cell just closed whose
            # y range overlaps its own (both lists are short: the cells around the vertices).
            y0, y1 = ya[k], ya[k + 1]
            # (Conditional expressions pick as max() and min() do, ties included.)
            sides = [(cid, (x, c0 if c0 > y0 else y0), (x, c1 if c1 < y1 else y1))
                     for c0, c1, cid in closed
                     if (c1 if c1 < y1 else y1) - (c0 if c0 > y0 else y0) > eps]
            open_cells[b] = (t, x, y0, y1, sides)
    # Shapely objects in bulk: one call for all cells, not one per cell.
    if bounds:
        polys = shapely.polygons(shapely.linearrings(
            np.array(flat).reshape(-1, 2), indices=np.repeat(np.arange(len(sizes)), sizes)))
        cxy = shapely.get_coordinates(shapely.centroid(polys))
        cents = cxy.tolist()
    else:
        polys, cents = [], []
    cells = []
    nodes = []
    for cid, ((b, _, _, _), poly, c) in enumerate(zip(bounds, polys, cents)):
        label = faces[above[b]][1]
        centroid = (c[0], c[1])
        cells.append(Cell(cid, label, poly, centroid))
        nodes.append((cid, {'centroid': centroid, 'label': label}))
    swept = len(links)
    links += _across_edges(bounds, y_at)
    cell_links = CellLinks()
    if links:
        # Lengths (and the across-edge pieces' test) and the rewards' d(l, r) of every link
        # in one np.hypot over arrays, not one scalar call each (np.hypot, not math.hypot:
        # the latter rounds differently).
        a_s, b_s, p_s, q_s = zip(*links)
        p_xy, q_xy = np.array(p_s), np.array(q_s)
        d_xy = q_xy - p_xy
        lengths = np.hypot(d_xy[:, 0], d_xy[:, 1])
        keep = (lengths[swept:] > eps).tolist()
        mids = map(tuple, (0.5 * (p_xy + q_xy)).tolist())
        ca, cb = cxy[list(a_s)], cxy[list(b_s)]
        dists = np.hypot(cb[:, 0] - ca[:, 0], cb[:, 1] - ca[:, 1]).tolist()
        data = [(a, b, {'segment': pq, 'length': length, 'midpoint': mid, 'distance': d})
                for a, b, pq, length, mid, d in zip(a_s, b_s, zip(p_s, q_s), lengths.tolist(),
                                                     mids, dists)]
        # The sweep's links make the graph's first nodes (in the order they meet them), the
        # cells the rest, then the links across edges: the order it was always built in.
        cell_links.add_edges_from(data[:swept])
        cell_links.add_nodes_from(nodes)
        cell_links.add_edges_from(link for link, ok in zip(data[swept:], keep) if ok)
    else:
        cell_links.add_nodes_from(nodes)
    region = shapely.union_all([f for f, _ in faces]) if faces else free
    return Decomposition(cells, cell_links, region)


def _across_edges(bounds: list, y_at) -> list:
    """Return the pieces (cell, cell, p, q) where cells above and below an edge overlap in x.

    Some are points to rounding: the caller drops those not longer than eps (the piece's
    length, not its x extent: a steep edge shares much boundary over a tiny x range).
    """
    above: dict[int, list] = {}
    below: dict[int, list] = {}
    for cid, (b, t, xl, xr) in enumerate(bounds):
        above.setdefault(b, []).append((xl, xr, cid))  # the cell lies above its bottom edge
        below.setdefault(t, []).append((xl, xr, cid))
    found = []
    for e, ups in above.items():
        downs = below.get(e)
        if not downs:
            continue
        ups.sort()
        downs.sort()
        i = j = 0
        while i < len(ups) and j < len(downs):
            ul, ur, uc = ups[i]
            dl, dr, dc = downs[j]
            x0 = dl if dl > ul else ul
            x1 = dr if dr < ur else ur
            if x1 > x0:
                found.append((uc, dc, (x0, y_at(e, x0)), (x1, y_at(e, x1))))
            if ur < dr:
                i += 1
            else:
                j += 1
    return found

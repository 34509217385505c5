"""The decomposition's fast path against the plain sweep it replaced: bit-identical output.

``reference_decompose`` below is the code before the speed work (one shapely predicate per
face and region, per-vertex Python loops, a y_at call per probe of the sweep's bisections,
graph links and their np.hypot one at a time). Every input must give the same cells in the
same order (polygons' WKB, labels, centroids), the same graph (nodes, edges and their order,
every attribute) and the same free space, compared by repr and WKB so that even the sign of
a zero counts.
"""

import subprocess
import sys
from typing import Optional

from hypothesis import given, HealthCheck, settings, strategies as st
import networkx as nx
import numpy as np
import pytest
import shapely
from shapely.geometry import box, Point, Polygon
from shapely.geometry.polygon import orient
from shapely.ops import polygonize, unary_union

from mp_msgs_py.scenario import load_scenario
from mp_planner import decomposition
from mp_planner.cspace import (
    c_target,
    free_space,
    hypothesis_c_target,
    hypothesis_region,
    planning_free_space,
    polygons,
)
from mp_planner.decomposition import (
    _merge_slivers,
    Cell,
    CellLinks,
    decompose,
    Decomposition,
    grid_size,
    SLIVER_WIDTH,
)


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


def _reference_faces(free, regions, grid):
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


def reference_decompose(free, regions=()) -> Decomposition:
    """Decompose as the code before the speed work did, step by step (see the module doc)."""
    grid = grid_size(free)
    free = shapely.set_precision(free, grid)
    regions = [shapely.set_precision(r, grid) for r in regions]
    faces = _reference_faces(free, regions, grid)
    edges = _Edges()
    starts: dict = {}
    ends: dict = {}
    vertex_ys: dict = {}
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
    active: list = []
    open_cells: dict = {}
    rings: list = []
    bounds: list = []
    graph = nx.Graph()

    def span(x, y):
        lo, hi = 0, len(active)
        while lo < hi:
            mid = (lo + hi) // 2
            if edges.y_at(active[mid], x) < y - eps:
                lo = mid + 1
            else:
                hi = mid
        first = lo
        hi = len(active)
        while lo < hi:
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
            y0, y1 = edges.y_at(b, x), edges.y_at(t, x)
            sides = [(cid, (x, max(y0, c0)), (x, min(y1, c1))) for c0, c1, cid in closed
                     if min(y1, c1) - max(y0, c0) > eps]
            open_cells[b] = (t, x, sides)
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
    for a, b, data in graph.edges(data=True):
        (xa, ya), (xb, yb) = cells[a].centroid, cells[b].centroid
        data['distance'] = float(np.hypot(xb - xa, yb - ya))
    region = shapely.union_all([f for f, _ in faces]) if faces else free
    return Decomposition(cells, CellLinks.from_networkx(graph), region)


def _find(active, edges, e, x, eps) -> int:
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
    raise RuntimeError(f'sweep lost edge {e}')


def _emit(rings, bounds, edges, b, t, x_left, x_right) -> Optional[int]:
    if x_right <= x_left:
        return None
    yb0, yb1 = edges.y_at(b, x_left), edges.y_at(b, x_right)
    yt0, yt1 = edges.y_at(t, x_left), edges.y_at(t, x_right)
    if yt0 - yb0 + yt1 - yb1 <= 0.0:
        return None
    pts = [(x_left, yb0), (x_right, yb1), (x_right, yt1), (x_left, yt0)]
    rings.append([p for i, p in enumerate(pts) if p != pts[i - 1]])
    bounds.append((b, t, x_left, x_right))
    return len(rings) - 1


def _link_across_edges(graph, bounds, edges, eps) -> None:
    above: dict = {}
    below: dict = {}
    for cid, (b, t, xl, xr) in enumerate(bounds):
        above.setdefault(b, []).append((xl, xr, cid))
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
            if x1 > x0:
                p, q = (x0, edges.y_at(e, x0)), (x1, edges.y_at(e, x1))
                if np.hypot(q[0] - p[0], q[1] - p[1]) > eps:
                    _add_link(graph, ups[i][2], downs[j][2], p, q)
            if ups[i][1] < downs[j][1]:
                i += 1
            else:
                j += 1


def _add_link(graph, a, b, p, q) -> None:
    length = float(np.hypot(q[0] - p[0], q[1] - p[1]))
    graph.add_edge(a, b, segment=(p, q), length=length,
                   midpoint=(0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])))


def signature(d: Decomposition) -> tuple:
    """Everything a decomposition holds, as bytes and reprs (exact, signed zeros too)."""
    cells = [(c.index, repr(sorted(c.label)), type(c.label).__name__,
              type(c.polygon).__name__, shapely.to_wkb(c.polygon), repr(c.centroid))
             for c in d.cells]
    graph = (repr(list(d.graph.nodes(data=True))), repr(list(d.graph.edges(data=True))),
             repr([(n, list(d.graph.adj[n])) for n in d.graph.nodes]))
    return cells, graph, d.free.geom_type, shapely.to_wkb(d.free)


def graph_orders(nodes, adj, edges: int) -> tuple:
    """Return a cell graph's cells with their attributes and each one's links, in order."""
    return repr(list(nodes.items())), repr([(n, list(adj[n].items())) for n in nodes]), edges


def assert_same(free, regions=()) -> Decomposition:
    """Assert the fast path equals the reference, cold and with ``free`` seen before."""
    reference = reference_decompose(free, list(regions))
    want = signature(reference)
    fresh = shapely.from_wkb(shapely.to_wkb(free))  # an object the cache has not seen
    first = decompose(fresh, list(regions))
    # What the planner reads (the plain links, networkx not imported) is networkx's graph.
    g = reference.graph
    assert graph_orders(first.links.nodes, first.links.adj, first.links.number_of_edges()) \
        == graph_orders(g.nodes, g.adj, g.number_of_edges())
    assert signature(first) == want
    assert signature(decompose(fresh, tuple(regions))) == want  # the cached snapped free
    return first


SQUARE = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]


def _shipped():
    for name in ('paper', 'paper_open'):
        sc = load_scenario(name)
        rho = sc.pursuers[0].platform_radius
        yield name, planning_free_space(sc.boundary, sc.obstacles, rho), \
            sorted({p.sensor_radius for p in sc.pursuers})
        yield f'{name}-controller', free_space(sc.boundary, sc.obstacles, rho), [1.0]


SHIPPED = {name: (free, radii) for name, free, radii in _shipped()}
BANDS = [
    [],
    [((0.0, 3.0), (10.0, 6.0))],
    [((0.0, 3.0), (10.0, 6.0)), ((10.0, 8.6), (0.0, 2.6))],
    [((0.5, 0.5), (9.5, 9.5)), ((0.5, 9.5), (9.5, 0.5)), ((5.0, 0.0), (5.0, 10.0))],
    [((2.0, 5.0), (8.0, 5.0), (8.0, 9.0)), ((3.0, 3.0),)],  # a bend and a point
    [((-5.0, 2.0), (-1.0, 2.0))],  # outside S: no face of its own
]


@pytest.mark.parametrize('name', sorted(SHIPPED))
@pytest.mark.parametrize('bands', range(len(BANDS)))
def test_shipped_scenarios(name, bands):
    free, radii = SHIPPED[name]
    for r in radii:
        for half_width in (0.0, 0.1, 0.35):
            regions = [hypothesis_c_target(pts, half_width, r) for pts in BANDS[bands]]
            assert_same(free, regions)


@pytest.mark.parametrize('obstacles', [
    [box(2, 2, 4, 4), box(2, 6, 4, 8), box(6, 2, 8, 4)],  # many vertices with equal x
    [box(2, 2, 4, 4), box(4, 2, 6, 4)],  # touching obstacles
    [box(0, 4, 3, 5)],  # an obstacle on the boundary
    [Polygon([(5, 1), (6, 5), (5, 9), (4, 5)])],  # vertical diagonal: top and bottom on x = 5
    [box(1, 1, 9, 9).difference(box(1.5, 1.5, 8.5, 8.5))],  # a ring: the free space splits
    [],
])
@pytest.mark.parametrize('with_regions', [False, True])
def test_degenerate_inputs(obstacles, with_regions):
    free = box(0, 0, 10, 10).difference(unary_union(obstacles)) if obstacles else box(0, 0, 10,
                                                                                        10)
    regions = [c_target(hypothesis_region([(0, 3), (10, 6)], 0.1), 1.5),
               box(3, 0, 5, 10), Polygon(),  # an empty region: labels count the others
               box(4, 4, 6, 6)] if with_regions else []
    assert_same(free, regions)


@pytest.mark.parametrize('origin', [0.0, -5.0, -1e-12, 1e-11])
def test_around_zero(origin):
    """Coordinates that snap to zero (of either sign) and free spaces across the axes."""
    square = [(origin, origin), (origin + 10, origin), (origin + 10, origin + 10),
              (origin, origin + 10)]
    for free in (Polygon(square), free_space(square, [[(origin + 2, origin + 2), (
            origin + 4, origin + 2), (origin + 3, origin + 5)]], 0.125)):
        centre = (origin + 5, origin + 5)
        regions = [hypothesis_c_target((centre, (0.0, 0.0)), 0.1, 1.0),
                   Point(0.0, 0.0).buffer(1e-11 * 3), box(-2e-11, -1.0, 2e-11, 1.0)]
        assert_same(free, regions)


def test_empty_and_convex_regions():
    assert_same(box(0, 0, 10, 10))
    assert_same(Polygon())
    assert_same(Polygon(), [box(0, 0, 1, 1)])
    assert_same(box(0, 0, 10, 10), [box(20, 20, 21, 21)])


@st.composite
def obstacle_fields(draw, side: float = 10.0):
    """Random rectangles (vertices with equal x) and convex polygons, possibly overlapping."""
    obs = []
    for _ in range(draw(st.integers(0, 7))):
        cx, cy = draw(st.floats(0.05 * side, 0.95 * side)), draw(st.floats(0.05 * side,
                                                                           0.95 * side))
        if draw(st.booleans()):
            w, h = draw(st.floats(0.1, 2.0)), draw(st.floats(0.1, 2.0))
            obs.append([(cx - w, cy - h), (cx + w, cy - h), (cx + w, cy + h), (cx - w, cy + h)])
        else:
            k = draw(st.integers(3, 7))
            r = draw(st.floats(0.2, 1.2))
            a0 = draw(st.floats(0, 6.3))
            obs.append([(cx + r * np.cos(a0 + 2 * np.pi * i / k),
                         cy + r * np.sin(a0 + 2 * np.pi * i / k)) for i in range(k)])
    return obs


coordinate = st.floats(-1.0, 11.0)
band = st.lists(st.tuples(coordinate, coordinate), min_size=1, max_size=3)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(obstacle_fields(), st.lists(band, max_size=5), st.floats(0.0, 0.4),
       st.sampled_from([0.5, 1.0, 1.25, 1.5, 2.5]), st.floats(0.05, 0.3), st.booleans())
def test_random_free_spaces_and_bands(obstacles, bands, half_width, radius, platform,
                                      planning):
    make = planning_free_space if planning else free_space
    free = make(SQUARE, obstacles, platform)
    regions = [hypothesis_c_target(pts, half_width, radius) for pts in bands]
    assert_same(free, regions)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(0.5, 9.5), st.floats(0.5, 9.5), st.floats(0.2, 3.0),
                          st.floats(0.2, 3.0)), min_size=1, max_size=6),
       obstacle_fields())
def test_random_rectangle_regions(rects, obstacles):
    """Axis-aligned regions: their vertical sides stack vertices on few sweep positions."""
    free = free_space(SQUARE, obstacles, 0.125)
    regions = [box(x, y, x + w, y + h) for x, y, w, h in rects]
    assert_same(free, regions)


def test_cache_keeps_the_last_free_spaces():
    frees = [box(0, 0, 10 + i, 10) for i in range(decomposition._SNAPPED_SIZE + 3)]
    for free in frees:
        decompose(free)
    assert len(decomposition._SNAPPED) <= decomposition._SNAPPED_SIZE
    # Entries evicted or not, every free space still decomposes as the reference does.
    for free in frees:
        assert signature(decompose(free)) == signature(reference_decompose(free))


def test_a_run_in_process_imports_no_networkx():
    """Only who asks a decomposition for its graph imports networkx (some 0.1 s)."""
    code = ('import sys\n'
            'from dataclasses import replace\n'
            'from mp_bringup.runner import run_in_process\n'
            'from mp_msgs_py.scenario import load_scenario\n'
            "run = run_in_process(replace(load_scenario('paper'), duration=12.0))\n"
            "print(len(run.detections) > 0, 'networkx' in sys.modules)")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    assert out.split() == ['True', 'False']  # it planned (detected), without networkx

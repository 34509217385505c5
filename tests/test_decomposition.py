"""The sweep-line decomposition against independent geometry (shapely), on random inputs."""

import math

from hypothesis import assume, given, HealthCheck, settings, strategies as st
import networkx as nx
import numpy as np
import pytest
import shapely
from shapely.geometry import box, LineString, MultiPoint, Point, Polygon
from shapely.ops import unary_union

from mp_msgs_py.scenario import load_scenario
from mp_planner.cspace import (
    c_obstacles,
    c_target,
    free_space,
    hypothesis_region,
    inner_arc_error,
    outer_arc_error,
    polygons,
)
from mp_planner.decomposition import decompose, grid_size, SLIVER_WIDTH

SQUARE = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]


def vertex_count(free, regions=()) -> int:
    """Return nu: the distinct vertices of the arrangement, crossings included."""
    lines = shapely.union_all([free.boundary, *[r.boundary for r in regions]])
    return len({tuple(c) for c in shapely.get_coordinates(lines)})


def shared_length(a: Polygon, b: Polygon, tol: float = 1e-11) -> float:
    """Return the length of boundary two polygons share: overlaps of collinear sides.

    ``tol`` (perpendicular, against the longer side) is far below the 1e-10 m width of the
    thinnest cells that vertices one grid step apart in x make.
    """
    def sides(p):
        xy = np.asarray(p.exterior.coords)
        return [(u, v) for u, v in zip(xy[:-1], xy[1:]) if np.hypot(*(v - u)) > 0]
    total = 0.0
    for sa in sides(a):
        for sb in sides(b):
            (s0, s1), (t0, t1) = sorted((sa, sb), key=lambda s: -np.hypot(*(s[1] - s[0])))
            d = s1 - s0
            n = np.hypot(*d)
            if max(abs(d[0] * (t - s0)[1] - d[1] * (t - s0)[0]) / n for t in (t0, t1)) > tol:
                continue
            u0, u1 = sorted(((t0 - s0) @ d / n ** 2, (t1 - s0) @ d / n ** 2))
            total += max(0.0, min(1.0, u1) - max(0.0, u0)) * n
    return total


def check(decomp, free, regions=()):
    """Every property the decomposition promises, each against shapely."""
    cells = decomp.cells
    snapped = decomp.free
    # The region decomposed is the input up to the grid (and merged slivers) on boundaries.
    boundaries = free.length + sum(r.intersection(free).length for r in regions)
    assert abs(snapped.area - free.area) <= SLIVER_WIDTH * grid_size(free) * boundaries
    # A partition: areas add up, the union is the region, interiors are disjoint.
    total = sum(c.polygon.area for c in cells)
    assert total == pytest.approx(snapped.area, abs=1e-9)
    assert unary_union([c.polygon for c in cells]).symmetric_difference(snapped).area < 1e-9
    tree = shapely.STRtree([c.polygon for c in cells])
    for c in cells:
        for j in tree.query(c.polygon):
            if j > c.index:
                assert c.polygon.intersection(cells[j].polygon).area < 1e-12
        # Convex (to rounding), with two vertical sides.
        assert c.polygon.convex_hull.area - c.polygon.area < 1e-9
        assert snapped.buffer(1e-9).contains(c.polygon)
        p = c.polygon.representative_point()
        if all(r.boundary.distance(p) > 1e-8 for r in regions):  # else: within the grid
            assert c.label == frozenset(k for k, r in enumerate(regions) if r.contains(p))
    # Linear size: a trapezoidal decomposition has at most 3 nu + 1 cells.
    assert len(cells) <= 3 * vertex_count(snapped, regions) + 1
    # Graph: brute force over every pair of touching cells, with an exact shared length.
    for c in cells:
        for j in tree.query(c.polygon, predicate='intersects'):
            if j <= c.index:
                continue
            shared = shared_length(c.polygon, cells[j].polygon)
            linked = decomp.graph.has_edge(c.index, j)
            # "Positive length" is 1e-9 of the map's extent (1e-8 m here): pieces between
            # that and the 1e-10 m slivers may go either way; all others must match.
            if shared > 2e-8 or shared < 1e-10:
                assert linked == (shared > 1e-9), (c.index, j, shared)
            if linked:
                data = decomp.graph.edges[c.index, j]
                assert data['length'] == pytest.approx(shared, abs=1e-9)
                mid = LineString(data['segment']).interpolate(0.5, normalized=True)
                for cell in (c.index, j):
                    assert cells[cell].polygon.boundary.distance(mid) < 1e-9
    # The graph connects exactly the cells of each connected piece of the region.
    assert nx.number_connected_components(decomp.graph) == len(polygons(snapped))


def test_paper_map_void_cells():
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    d = decompose(free)
    check(d, free)
    assert all(c.label == frozenset() for c in d.cells)


def test_paper_map_with_two_crossing_c_targets():
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    tracks = [hypothesis_region([(0, 3), (10, 6)], 0.1),
              hypothesis_region([(10, 8.6), (0, 2.6)], 0.1)]
    regions = [c_target(t, 1.5) for t in tracks]
    d = decompose(free, regions)
    check(d, free, regions)
    labels = {c.label for c in d.cells}
    assert labels == {frozenset(), frozenset({0}), frozenset({1}), frozenset({0, 1})}
    for j, r in enumerate(regions):
        assert sum(c.polygon.area for c in d.cells if j in c.label) == pytest.approx(
            r.intersection(free).area, abs=1e-6)


@pytest.mark.parametrize('obstacles', [
    [box(2, 2, 4, 4), box(2, 6, 4, 8), box(6, 2, 8, 4)],  # many vertices with equal x
    [box(2, 2, 4, 4), box(4, 2, 6, 4)],  # touching obstacles
    [box(0, 4, 3, 5)],  # an obstacle on the boundary
    [Polygon([(5, 1), (6, 5), (5, 9), (4, 5)])],  # vertical diagonal: top and bottom on x = 5
    [box(1, 1, 9, 9).difference(box(1.5, 1.5, 8.5, 8.5))],  # a ring: the free space splits
])
def test_degenerate_inputs(obstacles):
    free = box(0, 0, 10, 10).difference(unary_union(obstacles))
    check(decompose(free), free)


def test_empty_and_convex_regions():
    free = box(0, 0, 10, 10)
    d = decompose(free)
    assert len(d.cells) == 1 and d.graph.number_of_nodes() == 1
    assert decompose(Polygon()).cells == []


@st.composite
def obstacle_fields(draw):
    n = draw(st.integers(1, 8))
    obs = []
    for _ in range(n):
        cx, cy = draw(st.floats(1, 9)), draw(st.floats(1, 9))
        k = draw(st.integers(3, 7))
        r = draw(st.floats(0.2, 1.2))
        start = draw(st.floats(0, 2 * math.pi))
        obs.append(Polygon([(cx + r * math.cos(start + 2 * math.pi * i / k),
                             cy + r * math.sin(start + 2 * math.pi * i / k)) for i in range(k)]))
    return obs


@given(obstacle_fields(), st.floats(0.05, 0.3))
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_random_obstacle_fields(obstacles, platform):
    free = free_space(SQUARE, [list(o.exterior.coords)[:-1] for o in obstacles], platform)
    check(decompose(free), free)


@given(obstacle_fields(), st.lists(st.tuples(st.floats(0, 10), st.floats(0, 10),
                                             st.floats(0, 10), st.floats(0, 10)),
                                   min_size=1, max_size=3), st.floats(0.5, 2.0))
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_random_c_targets(obstacles, lines, radius):
    free = free_space(SQUARE, [list(o.exterior.coords)[:-1] for o in obstacles], 0.18)
    regions = [c_target(hypothesis_region([(a, b), (c, d)], 0.05), radius)
               for a, b, c, d in lines]
    check(decompose(free, regions), free, regions)


def test_locate():
    free = box(0, 0, 10, 10).difference(box(4, 4, 6, 6))
    d = decompose(free)
    i = d.locate(1.0, 5.0)
    assert d.cells[i].polygon.contains(Point(1.0, 5.0))
    assert d.locate(5.0, 5.0) is None


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=3, max_size=7),
       st.sampled_from([2, 4, 8]), st.floats(0.05, 0.5))
def test_c_obstacles_contain_the_true_one_at_any_corner(points, quad_segs, rho):
    """C-obstacles contain the true one at any corner angle, not only at 90 degrees.

    Shapely rounds the number of segments of an arc, so a segment may span up to 1.5 quanta
    (the C-obstacle fell 2.3 % short of rho at a 61 degree corner with the plain quantum).
    """
    hull = MultiPoint(points).convex_hull
    assume(hull.geom_type == 'Polygon' and hull.area > 0.01)
    obstacle = list(hull.exterior.coords)[:-1]
    grown = c_obstacles([obstacle], rho, quad_segs)[0]
    # The distance from the obstacle to the polygon's edges (their nearest points): >= rho.
    ring = list(grown.exterior.coords)
    nearest = min(Polygon(obstacle).distance(LineString([a, b])) for a, b in zip(ring, ring[1:]))
    assert nearest >= rho * (1 - 1e-9)
    # The reference's own arcs (inscribed, 256 segments) are up to 2.4e-6 rho inside.
    assert grown.hausdorff_distance(Polygon(obstacle).buffer(rho, quad_segs=256)) <= \
        outer_arc_error(rho, quad_segs) + 1e-5 * rho


@pytest.mark.parametrize('quad_segs', [2, 4, 8, 16])
def test_arc_error_bounds(quad_segs):
    # C-obstacle polygons contain the true grown obstacle, and exceed it by <= the bound.
    square = [(0, 0), (1, 0), (1, 1), (0, 1)]
    rho = 0.3
    grown = c_obstacles([square], rho, quad_segs)[0]
    exact = Polygon(square).buffer(rho, quad_segs=256)
    assert grown.buffer(1e-9).contains(exact)
    assert grown.hausdorff_distance(exact) <= outer_arc_error(rho, quad_segs) + 1e-4
    # C-targets lie inside the true one and miss at most the bound.
    track = hypothesis_region([(0, 0), (3, 0)])
    ct = c_target(track, 1.0, box(-5, -5, 8, 5), quad_segs=quad_segs)
    true_ct = track.buffer(1.0, quad_segs=256)
    assert true_ct.buffer(1e-9).contains(ct)
    assert ct.hausdorff_distance(true_ct) <= inner_arc_error(1.0, quad_segs) + 1e-4
    assert np.isclose(outer_arc_error(rho, quad_segs), rho * (1 / math.cos(
        3 * math.pi / (8 * quad_segs)) - 1))

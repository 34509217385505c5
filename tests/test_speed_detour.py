"""The detour planner's fast paths (issue 15) against GEOS and the plain formula they replace."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import shapely

from mp_msgs_py.scenario import load_scenario
from mp_msgs_py.workspace import free_space
from mp_pursuit.detour import _clear, _clear_rows, DetourPlanner, shared_planner, shortest_path


def _free_spaces():
    paper = load_scenario('paper')
    square = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
    yield 'paper', free_space(paper.boundary, paper.obstacles, 0.125)
    yield 'paper_open', free_space(square, [], 0.125)
    # A wall across S: two parts (a multipolygon).
    yield 'split', free_space(square, [[(-1.0, 4.5), (11.0, 4.5), (11.0, 5.5), (-1.0, 5.5)]],
                              0.125)
    # Obstacles that merge and touch S's shrunk edge.
    yield 'merged', free_space(square, [[(2.0, 2.0), (4.0, 2.0), (4.0, 4.0), (2.0, 4.0)],
                                        [(3.9, 3.0), (6.0, 3.0), (6.0, 5.0)],
                                        [(8.0, 0.0), (10.0, 0.0), (9.0, 2.0)]], 0.25)


FREE = dict(_free_spaces())
PLANNERS = {name: DetourPlanner(free) for name, free in FREE.items()}


def _probes(free, rng) -> np.ndarray:
    """Points anywhere, on vertices, on edges' midpoints and just off them."""
    xy = shapely.get_coordinates(free.boundary)
    mid = 0.5 * (xy[:-1] + xy[1:])
    return np.concatenate([rng.uniform(-0.5, 10.5, (30, 2)), xy[::7], mid[::5],
                           mid[::11] + 1e-12, xy[::13] - 1e-13])


@pytest.mark.parametrize('name', sorted(FREE))
def test_covers_is_geos_covers(name):
    planner, free = PLANNERS[name], FREE[name]
    ends = planner._xy
    every = np.arange(len(ends))
    decided = []
    for k, p in enumerate(_probes(free, np.random.default_rng(1))):
        here = np.repeat([p], len(ends), axis=0)
        want = shapely.covers(free, shapely.linestrings(np.stack([here, ends], axis=1)))
        assert np.array_equal(planner._covers(here, ends), want)
        assert np.array_equal(planner._covers(here, ends, None, every), want)
        leaves, stays = planner._boundary.decide(here, ends, None, every)
        assert not (leaves & want).any() and not (stays & ~want).any()
        if k < 30:  # the points anywhere (the others are on the boundary: GEOS's)
            decided.append((leaves | stays).mean())
    assert np.mean(decided) > 0.8  # the fast path decides most segments


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(FREE)), st.floats(-0.5, 10.5), st.floats(-0.5, 10.5))
def test_segments_to_every_vertex_are_judged_as_geos_does(name, x, y):
    planner, free = PLANNERS[name], FREE[name]
    ends = planner._xy
    here = np.repeat([(x, y)], len(ends), axis=0)
    want = shapely.covers(free, shapely.linestrings(np.stack([here, ends], axis=1)))
    assert np.array_equal(planner._covers(here, ends, None, np.arange(len(ends))), want)


@pytest.mark.parametrize('name', sorted(FREE))
def test_visibility_graph_is_every_covered_vertex_pair(name):
    planner, free = PLANNERS[name], FREE[name]
    xy = planner._xy
    i, j = np.triu_indices(len(xy), k=1)
    seen = shapely.covers(free, shapely.linestrings(np.stack([xy[i], xy[j]], axis=1)))
    assert np.array_equal(planner._edges, np.stack([i[seen], j[seen]], axis=1))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.0, 11.0), st.floats(-1.0, 11.0),
                          st.floats(-0.1, 3.0)), min_size=1, max_size=6),
       st.sampled_from(sorted(FREE)))
def test_clear_is_the_plain_formula(discs, name):
    planner = PLANNERS[name]
    a, b = planner._ends
    d = np.array(discs, dtype=float)
    assert np.array_equal(_clear(a, b, d, planner._boxes), _clear_rows(a, b, d))
    assert np.array_equal(_clear(a, b, d), _clear_rows(a, b, d))


@pytest.mark.parametrize('name', sorted(FREE))
def test_route_is_a_plain_dijkstra_on_geos_visibility(name):
    """The route against one built from GEOS's covers and the plain clearance formula."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    planner, free = PLANNERS[name], FREE[name]
    xy, n = planner._xy, len(planner._xy)
    rng = np.random.default_rng(2)
    outside = 0
    for _ in range(40):
        start, goal = rng.uniform(-0.5, 10.5, 2), rng.uniform(-0.5, 10.5, 2)
        outside += not shapely.covers(free, shapely.points([start, goal])).all()
        discs = np.column_stack([rng.uniform(0.0, 10.0, (3, 2)), rng.uniform(0.1, 0.6, 3)])
        edges = planner._edges
        ok = _clear_rows(xy[edges[:, 0]], xy[edges[:, 1]], discs)
        rows, cols, weights = [edges[ok, 0]], [edges[ok, 1]], [planner._length[ok]]
        relaxed = []
        for node, p in ((n, start), (n + 1, goal)):
            own = discs.copy()
            own[:, 2] = np.minimum(discs[:, 2], np.hypot(*(discs[:, :2] - p).T) - 1e-9)
            relaxed.append(own)
            here = np.repeat([p], n, axis=0)
            seen = shapely.covers(free, shapely.linestrings(np.stack([here, xy], axis=1))) & \
                _clear_rows(here, xy, own)
            idx = np.flatnonzero(seen)
            rows.append(np.full(len(idx), node))
            cols.append(idx)
            weights.append(np.maximum(np.hypot(*(xy[idx] - p).T), 1e-12))
        graph = csr_matrix((np.concatenate(weights),
                            (np.concatenate(rows), np.concatenate(cols))), shape=(n + 2, n + 2))
        dist, pred = dijkstra(graph, directed=False, indices=n, return_predecessors=True)
        route = planner.route(start, goal, [tuple(d) for d in discs])
        both = np.minimum(*relaxed)
        if shapely.covers(free, shapely.linestrings([start, goal])) and \
                _clear_rows(start[None], goal[None], both).all():
            assert route == [tuple(goal)]
            continue
        if not np.isfinite(dist[n + 1]):
            assert route is None
            continue
        path, node = [], pred[n + 1]
        while node != n:
            path.append(planner._vertices[node])
            node = pred[node]
        assert route == path[::-1] + [tuple(goal)]
    assert outside  # the search that an end outside the free space skips was checked too


def test_pursuers_with_equal_free_spaces_share_one_planner():
    paper = load_scenario('paper')
    one, other = (free_space(paper.boundary, paper.obstacles, 0.125) for _ in range(2))
    assert one is not other
    planner = shared_planner(one)
    assert shared_planner(other) is planner
    wider = shared_planner(free_space(paper.boundary, paper.obstacles, 0.25))
    assert wider is not planner
    assert np.array_equal(wider._xy, DetourPlanner(free_space(paper.boundary, paper.obstacles,
                                                              0.25))._xy)


def _geometric_graph(rng, n, p, grid=False):
    """Points (a grid of them: many equal routes) joined at random, with their lengths."""
    if grid:
        side = int(np.ceil(np.sqrt(n)))
        xy = np.array([(i % side, i // side) for i in range(n)], dtype=float)
    else:
        xy = rng.uniform(0.0, 10.0, (n, 2))
    i, j = np.triu_indices(n, k=1)
    near = np.hypot(*(xy[i] - xy[j]).T) <= (1.0 if grid else 4.0)
    pick = near & (rng.random(len(i)) < p)
    edges = np.stack([i[pick], j[pick]], axis=1)
    return xy, edges, np.hypot(*(xy[edges[:, 0]] - xy[edges[:, 1]]).T)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 40), st.floats(0.2, 1.0), st.booleans())
def test_shortest_path_is_as_short_as_scipys_dijkstra(seed, n, p, grid):
    """A*'s route has the length of scipy's Dijkstra on the same graph, and uses its edges."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    rng = np.random.default_rng(seed)
    xy, edges, length = _geometric_graph(rng, n, p, grid)
    usable = rng.random(len(edges)) < 0.8
    start, goal = rng.uniform(-1.0, 11.0, 2), rng.uniform(-1.0, 11.0, 2)
    legs = []
    for q in (start, goal):
        seen = np.flatnonzero(rng.random(n) < 0.3)
        legs.append(dict(zip(seen.tolist(),
                             np.maximum(np.hypot(*(xy[seen] - q).T), 1e-12).tolist())))
    adjacent = [[] for _ in range(n)]
    for e, ((a, b), w) in enumerate(zip(edges.tolist(), length.tolist())):
        adjacent[a].append((b, w, e))
        adjacent[b].append((a, w, e))
    to_goal = np.hypot(*(xy - goal).T).tolist()
    path = shortest_path(adjacent, usable.tolist(), legs[0], legs[1], to_goal)

    rows = [edges[usable, 0], np.full(len(legs[0]), n), np.full(len(legs[1]), n + 1)]
    cols = [edges[usable, 1], np.array(list(legs[0]), int), np.array(list(legs[1]), int)]
    weights = [length[usable], np.array(list(legs[0].values())),
               np.array(list(legs[1].values()))]
    graph = csr_matrix((np.concatenate(weights), (np.concatenate(rows).astype(int),
                                                  np.concatenate(cols).astype(int))),
                       shape=(n + 2, n + 2))
    # The goal is an end, never a way through: as a source of no edges but its own.
    dist = dijkstra(graph, directed=False, indices=n)
    through = dijkstra(graph[:n + 1, :n + 1], directed=False, indices=n)
    want = min((through[v] + w for v, w in legs[1].items()), default=np.inf)
    assert want <= dist[n + 1] + 1e-12
    if not np.isfinite(want):
        assert path is None
        return
    assert path and path[0] in legs[0] and path[-1] in legs[1]
    lengths = {}
    for e, (a, b) in enumerate(edges.tolist()):
        if usable[e]:
            lengths[(a, b)] = lengths[(b, a)] = length[e]
    total = legs[0][path[0]] + sum(lengths[(a, b)] for a, b in zip(path, path[1:])) + \
        legs[1][path[-1]]
    assert total == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_equal_routes_around_a_symmetric_obstacle_are_chosen_the_same_way_each_time():
    """Either side of an obstacle symmetric about the line start-goal: one, always."""
    free = FREE['paper']  # obstacles 1 and 4 are symmetric about x = 5
    routes = {tuple(DetourPlanner(free).route((5.0, 1.0), (5.0, 4.5))) for _ in range(3)}
    routes |= {tuple(PLANNERS['paper'].route((5.0, 1.0), (5.0, 4.5))) for _ in range(3)}
    assert len(routes) == 1
    route = [(5.0, 1.0), *routes.pop()]
    assert route[-1] == (5.0, 4.5) and len(route) > 2  # around obstacle 1, not through it
    mirrored = [(10.0 - x, y) for x, y in route]
    length = sum(math.dist(a, b) for a, b in zip(route, route[1:]))
    # The other side, the mirror image, is as long: a tie, decided the same way each time.
    assert length == pytest.approx(sum(math.dist(a, b) for a, b in zip(mirrored, mirrored[1:])))

"""The maximum-reward channel against brute force over all simple paths."""

import math

from hypothesis import given, settings, strategies as st
import networkx as nx
import numpy as np
import pytest
from shapely.geometry import LineString, Point

from mp_msgs_py.scenario import load_scenario
from mp_planner.channel import (
    best_channel,
    channel_reward,
    channel_waypoints,
    MAX_CREDITED_TRACKS,
    smooth_waypoints,
    Weights,
)
from mp_planner.cspace import c_target, free_space, hypothesis_region
from mp_planner.decomposition import decompose


def brute_force(graph, start, start_xy, gain, observe, weights):
    """Maximum of eq. (19) summed arc by arc over every simple path from start."""
    best, best_path = channel_reward(graph, [start], start_xy, gain, observe, weights), [start]
    stack = [[start]]
    while stack:
        path = stack.pop()
        value = channel_reward(graph, path, start_xy, gain, observe, weights)
        if value > best:
            best, best_path = value, path
        for n in graph.neighbors(path[-1]):
            if n not in path:
                stack.append(path + [n])
    return best, best_path


@st.composite
def small_graphs(draw):
    n = draw(st.integers(2, 9))
    rng = np.random.default_rng(draw(st.integers(0, 10**6)))
    g = nx.connected_watts_strogatz_graph(n, min(4, n - 1), 0.5, seed=int(rng.integers(1e6))) \
        if n > 3 else nx.path_graph(n)
    for c in g.nodes:
        g.nodes[c]['centroid'] = tuple(rng.uniform(0, 5, 2))
    tracks = draw(st.integers(0, 3))
    observe = {c: frozenset(j for j in range(tracks) if rng.random() < 0.3) for c in g.nodes}
    gain = {c: float(rng.uniform(-0.2, 0.3)) for c in g.nodes}
    weights = Weights(*draw(st.tuples(st.sampled_from([0.0, 0.5, 1.0, 3.0]),
                                      st.sampled_from([0.0, 1.0, 10.0]),
                                      st.sampled_from([0.0, 0.2, 1.0]))))
    return g, observe, gain, weights, tuple(rng.uniform(0, 5, 2))


@given(small_graphs())
@settings(max_examples=300, deadline=None)
def test_channel_is_the_brute_force_maximum(case):
    g, observe, gain, weights, start_xy = case
    start = 0
    gain = dict(gain)
    gain[start] = 0.0
    expected, _ = brute_force(g, start, start_xy, gain, observe, weights)
    got = best_channel(g, start, start_xy, gain, observe, weights)
    assert got.reward == pytest.approx(expected, abs=1e-9) and got.exact
    # The channel is a simple path of the graph and its reward is what it claims.
    assert len(set(got.cells)) == len(got.cells) and got.cells[0] == start
    assert all(g.has_edge(a, b) for a, b in zip(got.cells, got.cells[1:]))
    assert channel_reward(g, got.cells, start_xy, gain, observe, weights) == pytest.approx(
        got.reward, abs=1e-9)


@given(small_graphs(), st.integers(MAX_CREDITED_TRACKS + 1, MAX_CREDITED_TRACKS + 3),
       st.integers(0, 2**32 - 1))
@settings(max_examples=60, deadline=None)
def test_past_the_credited_tracks_a_channel_still_claims_what_it_passes(case, tracks, seed):
    """More tracks than the search credits: it claims every track its cells hold.

    Its reward is the arcs' sum, and it is the best channel for the first tracks' credit.
    """
    g, _, gain, weights, start_xy = case
    rng = np.random.default_rng(seed)  # hypothesis draws it: its failures shrink and replay
    observe = {c: frozenset(j for j in range(tracks) if rng.random() < 0.4) for c in g.nodes}
    gain = dict(gain)
    gain[0] = 0.0
    got = best_channel(g, 0, start_xy, gain, observe, weights)
    passed = set().union(*(observe[c] for c in got.cells[1:]))
    assert got.credited == passed
    assert channel_reward(g, got.cells, start_xy, gain, observe, weights) == pytest.approx(
        got.reward, abs=1e-9)
    # The first by id among the tracks observed (a seed can leave an id in no cell).
    credited = set(sorted(set().union(*observe.values()))[:MAX_CREDITED_TRACKS])
    first = {c: seen & credited for c, seen in observe.items()}
    expected, _ = brute_force(g, 0, start_xy, gain, first, weights)
    assert channel_reward(g, got.cells, start_xy, gain, first, weights) == pytest.approx(
        expected, abs=1e-9)


@given(small_graphs(), st.integers(1, 4))
@settings(max_examples=300, deadline=None)
def test_a_search_cut_short_returns_a_channel_no_better_than_the_maximum(case, budget):
    """Past its expansions the search gives the best found: a true channel, its reward.

    When it says it is exact, it is the brute-force maximum (the budget did not bind).
    """
    g, observe, gain, weights, start_xy = case
    gain = dict(gain)
    gain[0] = 0.0
    expected, _ = brute_force(g, 0, start_xy, gain, observe, weights)
    got = best_channel(g, 0, start_xy, gain, observe, weights, max_expansions=budget)
    assert len(set(got.cells)) == len(got.cells) and got.cells[0] == 0
    assert all(g.has_edge(a, b) for a, b in zip(got.cells, got.cells[1:]))
    assert channel_reward(g, got.cells, start_xy, gain, observe, weights) == pytest.approx(
        got.reward, abs=1e-9)
    assert got.reward <= expected + 1e-9
    # Its first expansion scores every one-cell channel: the best of them (or staying,
    # reward 0) is a floor that a search returning too little would miss.
    floor = max([0.0, *(channel_reward(g, [0, n], start_xy, gain, observe, weights)
                        for n in g.neighbors(0))])
    assert got.reward >= floor - 1e-9
    if got.exact:
        assert got.reward == pytest.approx(expected, abs=1e-9)


def test_a_search_past_its_expansions_says_so():
    """A ladder of cells holding one track each: many simple paths tie on the bound."""
    g = nx.grid_2d_graph(4, 6)
    g = nx.convert_node_labels_to_integers(g, ordering='sorted')
    rng = np.random.default_rng(3)
    for c in g.nodes:
        g.nodes[c]['centroid'] = (c // 6 + rng.uniform(-0.1, 0.1), c % 6 + rng.uniform(-0.1, 0.1))
    observe = {c: frozenset([c % 8]) if c % 3 == 2 else frozenset() for c in g.nodes}
    gain = dict.fromkeys(g.nodes, 0.0)
    weights = Weights(1.0, 0.0, 0.05)
    full = best_channel(g, 0, (0.0, 0.0), gain, observe, weights)
    cut = best_channel(g, 0, (0.0, 0.0), gain, observe, weights, max_expansions=5)
    assert full.exact and not cut.exact
    assert cut.reward <= full.reward
    assert channel_reward(g, cut.cells, (0.0, 0.0), gain, observe, weights) == pytest.approx(
        cut.reward, abs=1e-9)


def test_nine_tracks_in_one_cell_are_all_credited():
    g = nx.Graph([(0, 1)])
    g.nodes[0]['centroid'], g.nodes[1]['centroid'] = (0.0, 0.0), (1.0, 0.0)
    observe = {0: frozenset(), 1: frozenset(range(9))}
    got = best_channel(g, 0, (0.0, 0.0), {0: 0.0, 1: 0.0}, observe, Weights(1.0, 1.0, 1.0))
    assert got.cells == (0, 1) and got.credited == frozenset(range(9))
    assert got.reward == pytest.approx(9.0 - 1.0)


def test_dead_end_observation_cell_needs_a_simple_path():
    # 0 - 1 - 2, and 3 hangs off 1: observing 3 and going on to 2 would revisit 1.
    g = nx.Graph([(0, 1), (1, 2), (1, 3)])
    for c, xy in {0: (0, 0), 1: (1, 0), 2: (2, 0), 3: (1, 1)}.items():
        g.nodes[c]['centroid'] = xy
    observe = {3: frozenset({7})}
    gain = {0: 0.0, 1: 0.0, 2: 5.0, 3: 0.0}
    w = Weights(3.0, 1.0, 1.0)
    got = best_channel(g, 0, (0, 0), gain, observe, w)
    expected, path = brute_force(g, 0, (0, 0), gain, observe, w)
    assert got.reward == pytest.approx(expected)
    # 0-1-2 earns 5 - 2 = 3 and 0-1-3 earns 3 - 2 = 1; the walk 0-1-3-1-2 would earn 4,
    # so the relaxation's bound is not reachable and the search must fall back to 3.
    assert got.cells == (0, 1, 2)


def test_waypoints_stay_in_the_free_space():
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    regions = [c_target(hypothesis_region([(0, 3), (10, 6)], 0.1), 1.5)]
    d = decompose(free, regions)
    rng = np.random.default_rng(5)
    for _ in range(20):
        a, b = rng.choice(len(d.cells), 2, replace=False)
        cells = nx.shortest_path(d.graph, int(a), int(b))
        start_xy = d.cells[int(a)].polygon.representative_point().coords[0]
        pts = [start_xy, *channel_waypoints(d.graph, cells)]
        for p, q in zip(pts, pts[1:]):
            seg = LineString([p, q]) if p != q else Point(p)
            assert d.free.buffer(1e-7).contains(seg)


def test_channel_prefers_observation_when_worth_it():
    sc = load_scenario('paper_open')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    regions = [c_target(hypothesis_region([(0, 8), (10, 8)], 0.1), 1.0)]
    d = decompose(free, regions)
    start = d.locate(5.0, 2.0)
    observe = {c.index: c.label for c in d.cells}
    gain = {c.index: 0.0 for c in d.cells}
    near = best_channel(d.graph, start, (5.0, 2.0), gain, observe, Weights(10.0, 1.0, 1.0))
    far = best_channel(d.graph, start, (5.0, 2.0), gain, observe, Weights(1.0, 1.0, 1.0))
    assert near.credited == frozenset({0})
    end = d.cells[near.cells[-1]].centroid
    assert abs(end[1] - 8.0) <= 1.0 + 1e-9  # it ends where the sensor sees the track
    assert far.cells == (start,) and far.reward == 0.0  # 1 observation < 5 m of travel
    assert math.isclose(near.reward, 10.0 - near.length)


def test_smoothed_waypoints_stay_free_and_are_not_longer():
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    d = decompose(free)
    rng = np.random.default_rng(8)
    for _ in range(30):
        a, b = (int(v) for v in rng.choice(len(d.cells), 2, replace=False))
        cells = nx.shortest_path(d.graph, a, b)
        start = d.cells[a].polygon.representative_point().coords[0]
        raw = channel_waypoints(d.graph, cells)
        smooth = smooth_waypoints(d.free, start, raw)
        assert (not raw and not smooth) or smooth[-1] == raw[-1]
        pts = [start, *smooth]
        for p, q in zip(pts, pts[1:]):
            assert d.free.buffer(1e-9).covers(LineString([p, q]))

        def length(ws, start=start):
            path = [start, *ws]
            return sum(math.dist(p, q) for p, q in zip(path, path[1:]))
        assert length(smooth) <= length(raw) + 1e-9

"""The channel search's bounds and result against the plain Dijkstra search it replaced.

:func:`best_channel` computes its bounds by vectorised Bellman-Ford rounds; the reference
here is the search it had before (issue 15), a Dijkstra over the reversed product graph in
plain Python. The bounds must agree to the last bit on every state, and the channel (cells,
credited tracks, length, reward) must be the same, ties included (with ``w3 = 0`` every
bound ties).
"""

import heapq
import itertools

from hypothesis import given, settings, strategies as st
import networkx as nx
import numpy as np
import pytest

from mp_planner.channel import _bounds, _distance, best_channel, cell_graph, Channel, Weights


def reference_labels(cells, nbrs, mask, g, ones, w1, w2, w3):
    """Return the labels of every (cell, credited set) state by a multi-source Dijkstra."""
    full = len(ones) - 1
    labels = {c: [-(w1 * ones[m] + w2 * g[c]) for m in range(full + 1)] for c in cells}
    heap = [(labels[c][m], c, m) for c in cells for m in range(full + 1)]
    heapq.heapify(heap)
    while heap:
        lab, c2, m2 = heapq.heappop(heap)
        if lab > labels[c2][m2]:
            continue
        k2 = mask[c2]
        if m2 & k2 != k2:
            continue
        fixed, free_bits = m2 & ~k2, m2 & k2
        for c, d in nbrs[c2]:
            cost = lab + w3 * d
            into = labels[c]
            sub = free_bits
            while True:
                m = fixed | sub
                if cost < into[m]:
                    into[m] = cost
                    heapq.heappush(heap, (cost, c, m))
                if sub == 0:
                    break
                sub = (sub - 1) & free_bits
    return labels


def setup(graph, start, start_xy, gain, observe, weights):
    """Return the inputs both searches share, built as best_channel builds them."""
    tracks = sorted(set().union(*observe.values()) if observe else set())
    bit = {j: 1 << i for i, j in enumerate(tracks)}
    cells = list(nx.node_connected_component(graph, start))
    mask = {c: sum(bit[j] for j in observe.get(c, ())) for c in cells}
    xy = {c: graph.nodes[c]['centroid'] for c in cells}
    g = {c: (0.0 if c == start else gain[c]) for c in cells}
    nbrs = {}
    for c in cells:
        out = []
        for n in graph.adj[c]:
            if c == start or n == start:
                d = _distance(start_xy, xy[n if c == start else c])
            else:
                d = _distance(xy[c], xy[n])
            out.append((n, d))
        nbrs[c] = out
    ones = [bin(m).count('1') for m in range(1 << len(tracks))]
    return tracks, bit, cells, mask, g, nbrs, ones


def reference_channel(graph, start, start_xy, gain, observe, weights):
    """Return the channel of the branch-and-bound as it was, on the Dijkstra labels."""
    tracks, bit, cells, mask, g, nbrs, ones = setup(graph, start, start_xy, gain, observe,
                                                    weights)
    w1, w2, w3 = weights.w1, weights.w2, weights.w3
    labels = reference_labels(cells, nbrs, mask, g, ones, w1, w2, w3)
    best = Channel((start,), frozenset(), 0.0, w2 * g[start])
    tie = itertools.count()
    open_paths = [(labels[start][0], 0, next(tie), (start,), 0, 0.0)]
    while open_paths:
        neg_bound, _, _, path, m, length = heapq.heappop(open_paths)
        if -neg_bound <= best.reward + 1e-12:
            break
        for n, d in nbrs[path[-1]]:
            if n in path:
                continue
            m2 = m | mask[n]
            l2 = length + d
            value = w1 * ones[m2] + w2 * g[n] - w3 * l2
            if value > best.reward + 1e-12:
                best = Channel(path + (n,), frozenset(j for j in tracks if m2 & bit[j]), l2,
                               value)
            bound = -labels[n][m2] - w3 * l2
            if bound > best.reward + 1e-12:
                heapq.heappush(open_paths, (-bound, -len(path), next(tie), path + (n,), m2,
                                            l2))
    return best


@st.composite
def graphs(draw):
    weights = Weights(*draw(st.tuples(st.sampled_from([0.0, 0.5, 1.0, 5.0]),
                                      st.sampled_from([0.0, 1.0, 10.0]),
                                      st.sampled_from([0.0, 0.2, 1.0]))))
    # Without a distance cost every bound ties and the search visits every simple path
    # (both searches): small graphs only then.
    n = draw(st.integers(1, 40 if weights.w3 > 0.0 else 10))
    rng = np.random.default_rng(draw(st.integers(0, 10**6)))
    kind = draw(st.sampled_from(['grid', 'random', 'path']))
    if kind == 'grid' and n >= 4:
        side = int(np.sqrt(n))
        g = nx.convert_node_labels_to_integers(nx.grid_2d_graph(side, max(1, n // side)),
                                               label_attribute='ij')
        xy = {c: tuple(map(float, g.nodes[c]['ij'])) for c in g.nodes}  # equal distances
    elif kind == 'random' and n > 3:
        g = nx.connected_watts_strogatz_graph(n, min(4, n - 1), 0.5,
                                              seed=int(rng.integers(1e6)))
        xy = {c: tuple(rng.uniform(0, 8, 2)) for c in g.nodes}
    else:
        g = nx.path_graph(n)
        xy = {c: (float(c), 0.0) for c in g.nodes}
    for c in g.nodes:
        g.nodes[c]['centroid'] = xy[c]
    reachable = len(g)
    if draw(st.booleans()) and len(g) > 2:  # a second component, never reached
        extra = len(g)
        g.add_node(extra, centroid=(20.0, 20.0))
    tracks = draw(st.integers(0, 4))
    p = draw(st.sampled_from([0.1, 0.3, 0.8]))
    observe = {c: frozenset(j for j in range(tracks) if rng.random() < p) for c in g.nodes}
    rounded = draw(st.booleans())  # gains of few values: equal rewards are common
    gain = {c: float(np.round(rng.uniform(-0.2, 0.4), 1) if rounded else
                     rng.uniform(-0.2, 0.4)) for c in g.nodes}
    start = int(rng.integers(reachable))
    start_xy = xy[start] if draw(st.booleans()) else tuple(rng.uniform(0, 8, 2))
    return g, start, start_xy, gain, observe, weights


@given(graphs())
@settings(max_examples=300, deadline=None)
def test_bounds_are_the_dijkstra_labels_to_the_bit(case):
    # Every state the search reads: those holding their cell's tracks, and the start's.
    graph, start, start_xy, gain, observe, weights = case
    _, _, cells, mask, g, nbrs, ones = setup(*case)
    w1, w2, w3 = weights.w1, weights.w2, weights.w3
    expected = reference_labels(cells, nbrs, mask, g, ones, w1, w2, w3)
    got = dict(zip(cells, _bounds(cells, nbrs, mask, g, ones, w1, w2, w3, start)))
    assert got[start] == expected[start]
    for c in cells:
        read = [m for m in range(len(ones)) if m & mask[c] == mask[c]]
        assert [got[c][m] for m in read] == [expected[c][m] for m in read]


@given(graphs(), st.booleans())
@settings(max_examples=300, deadline=None)
def test_channel_is_the_one_the_dijkstra_search_found(case, prepare):
    graph, start, start_xy, gain, observe, weights = case
    # A prepared graph is searched from other starts first: its kept components must hold.
    prepared = cell_graph(graph) if prepare else None
    if prepare:
        for other in list(graph.nodes)[:3]:
            got = best_channel(graph, other, start_xy, gain, observe, weights, prepared)
            expected = reference_channel(graph, other, start_xy, gain, observe, weights)
            assert got == expected
    got = best_channel(*case, prepared)
    expected = reference_channel(*case)
    assert (got.cells, got.credited, got.length, got.reward) == (
        expected.cells, expected.credited, expected.length, expected.reward)


def test_negative_distance_weight_is_refused():
    g = nx.path_graph(2)
    for c in g.nodes:
        g.nodes[c]['centroid'] = (float(c), 0.0)
    with pytest.raises(ValueError):
        best_channel(g, 0, (0.0, 0.0), {0: 0.0, 1: 1.0}, {}, Weights(1.0, 1.0, -1.0))

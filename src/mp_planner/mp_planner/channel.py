"""Rewards on the cell graph and the channel that maximises their sum (notes, section 5).

The reward of entering cell r from cell l is ``R = w1 P_R(r) + w2 dP(l, r) - w3 d(l, r)``:
``P_R`` credits an observation cell of a partially observed track, once per track and
channel (the first of its cells entered: how many cells a C-target is cut into depends on the
decomposition, not on the target); ``dP`` is the change of track coverage when this pursuer's
sensor moves from l's centroid to r's; ``d`` is the distance between the centroids (the
pursuer's own position stands for the start cell's). Along a channel the ``dP`` terms
telescope, so its reward is ``w1 |credited tracks| + w2 gain(last cell) - w3 length``.

:func:`best_channel` returns the simple path of maximum reward. It is a best-first
branch-and-bound over simple paths (A* with an admissible heuristic): the bound of a partial
path is the exact optimum of the relaxation in which cells may be revisited, computed once
for every (cell, credited set) state as a shortest path over the reversed product graph
(edge costs ``w3 d >= 0``; :func:`_bounds`: numpy rounds over all states, the values of a
multi-source Dijkstra to the bit). The search stops when no open path's bound exceeds the
best reward found, which is then the maximum.
"""

from dataclasses import dataclass
import heapq
import itertools
import math
from typing import Mapping, Sequence

import networkx as nx
import numpy as np
from shapely.geometry import LineString
from shapely.geometry.base import BaseGeometry
from shapely.prepared import prep

MAX_CREDITED_TRACKS = 8
"""Tracks beyond this many are not credited (the product graph has 2^m layers)."""


@dataclass(frozen=True)
class Weights:
    """The reward weights w1 (observation), w2 (coverage gain), w3 (distance)."""

    w1: float = 1.0
    w2: float = 1.0
    w3: float = 1.0


@dataclass(frozen=True)
class Channel:
    """A channel: the cells in order, the tracks it credits, its length and reward."""

    cells: tuple[int, ...]
    credited: frozenset
    length: float
    reward: float


def _distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def channel_reward(graph: nx.Graph, cells: Sequence[int], start_xy: Sequence[float],
                   gain: Mapping[int, float], observe: Mapping[int, frozenset],
                   weights: Weights) -> float:
    """Return the reward of a channel as the sum of its arcs' rewards (eq. 19, no shortcut).

    ``gain[c]`` is P_S^k with this sensor at c's centroid minus P_S^k now (the start cell's
    gain is 0: the sensor is where it is); ``observe[c]`` the partially observed tracks whose
    C-target contains c.
    """
    total, seen = 0.0, set()
    prev_xy, prev_gain = start_xy, 0.0
    for c in cells[1:]:
        xy = graph.nodes[c]['centroid']
        new = set(observe.get(c, frozenset())) - seen
        seen |= new
        total += weights.w1 * len(new) + weights.w2 * (gain[c] - prev_gain) \
            - weights.w3 * _distance(prev_xy, xy)
        prev_xy, prev_gain = xy, gain[c]
    return total


def _bounds(cells: list, nbrs: Mapping[int, list], mask: Mapping[int, int],
            g: Mapping[int, float], ones: list[int], w1: float, w2: float,
            w3: float) -> list[list[float]]:
    """Return, per cell of ``cells``, the label of every credited set m (a list indexed by m).

    The label of (c, m) is minus the bound: the minimum over walks from (c, m) to a state
    (t, M) of ``-(w1 |M| + w2 g[t]) + w3 dist``, entering a cell adding its tracks. It is
    the least solution of ``label(c, m) = min(terminal, label(n, m | mask[n]) + w3 d)``,
    found by Bellman-Ford rounds over all states at once (numpy), each round relaxing only
    the arcs out of cells whose labels changed in the previous one. Every value is a sum
    along one walk, added in the same order as a Dijkstra search would (from the walk's end,
    ``label + w3 d``): the least solution is unique, so the labels are those of that search
    to the last bit, for every state, even those no walk reaches (which never propagate).
    """
    n, layers = len(cells), len(ones)
    at = {c: i for i, c in enumerate(cells)}
    gains = np.array([g[c] for c in cells], dtype=float)
    label = -(w1 * np.array(ones, dtype=float)[None, :] + w2 * gains[:, None])
    src, dst, step = [], [], []
    for c2 in cells:
        i2 = at[c2]
        for c, d in nbrs[c2]:
            src.append(i2)
            dst.append(at[c])
            step.append(w3 * d)
    if not src:
        return label.tolist()
    dst_a = np.array(dst)
    order = np.argsort(dst_a, kind='stable')  # grouped by the cell relaxed: one reduceat
    src_a, dst_a, step_a = np.array(src)[order], dst_a[order], np.array(step)[order]
    cell_mask = np.array([mask[c] for c in cells], dtype=np.int64)
    # The state an arc into (src, m | mask[src]) comes from, for every m: the only valid one.
    read = np.arange(layers)[None, :] | cell_mask[src_a][:, None]
    changed = np.ones(n, bool)
    while True:
        arcs = np.flatnonzero(changed[src_a])
        if not len(arcs):
            break
        cost = label[src_a[arcs][:, None], read[arcs]] + step_a[arcs][:, None]
        into = dst_a[arcs]
        first = np.flatnonzero(np.concatenate([[True], into[1:] != into[:-1]]))
        best = np.minimum.reduceat(cost, first, axis=0)
        targets = into[first]
        lower = best < label[targets]
        changed = np.zeros(n, bool)
        changed[targets[lower.any(axis=1)]] = True
        label[targets] = np.where(lower, best, label[targets])
    return label.tolist()


def best_channel(graph: nx.Graph, start: int, start_xy: Sequence[float],
                 gain: Mapping[int, float], observe: Mapping[int, frozenset],
                 weights: Weights) -> Channel:
    """Return the simple path from ``start`` of maximum reward (see the module doc)."""
    if weights.w3 < 0.0:
        raise ValueError(f'w3 must be >= 0 (the bounds need arc costs >= 0), got {weights.w3}')
    tracks = sorted(set().union(*observe.values()) if observe else set())[:MAX_CREDITED_TRACKS]
    bit = {j: 1 << i for i, j in enumerate(tracks)}
    component = list(nx.node_connected_component(graph, start))
    mask = {c: sum(bit[j] for j in observe.get(c, ()) if j in bit) for c in component}
    xy = {c: graph.nodes[c]['centroid'] for c in component}
    xy_start = tuple(start_xy)
    w1, w2, w3 = weights.w1, weights.w2, weights.w3
    g = {c: (0.0 if c == start else gain[c]) for c in component}

    # Plain lists of (neighbour, arc length): the searches below visit them many times.
    # From the start cell an arc is measured from the pursuer, not the centroid.
    nbrs: dict[int, list[tuple[int, float]]] = {}
    for c in component:
        out = []
        for n, data in graph.adj[c].items():
            if c == start or n == start:
                d = _distance(xy_start, xy[n if c == start else c])
            else:
                d = data['distance'] if 'distance' in data else _distance(xy[c], xy[n])
            out.append((n, d))
        nbrs[c] = out

    full = (1 << len(tracks)) - 1
    ones = [bin(m).count('1') for m in range(full + 1)]
    rows = _bounds(component, nbrs, mask, g, ones, w1, w2, w3)
    row = dict(zip(component, rows))

    def terminal(c: int, m: int) -> float:
        return w1 * ones[m] + w2 * g[c]

    best = Channel((start,), frozenset(), 0.0, w2 * g[start])
    tie = itertools.count()
    open_paths = [(row[start][0], 0, next(tie), (start,), 0, 0.0)]
    while open_paths:
        neg_bound, _, _, path, m, length = heapq.heappop(open_paths)
        if -neg_bound <= best.reward + 1e-12:
            break
        last = path[-1]
        for n, d in nbrs[last]:
            if n in path:
                continue
            m2 = m | mask[n]
            l2 = length + d
            value = terminal(n, m2) - w3 * l2
            if value > best.reward + 1e-12:
                best = Channel(path + (n,), frozenset(j for j in tracks if m2 & bit[j]), l2,
                               value)
            bound = -row[n][m2] - w3 * l2
            if bound > best.reward + 1e-12:
                # Deeper paths first among equal bounds: with w3 = 0 all bounds tie.
                heapq.heappush(open_paths, (-bound, -len(path), next(tie), path + (n,), m2,
                                            l2))
    return best


def channel_waypoints(graph: nx.Graph, cells: Sequence[int]) -> list[tuple[float, float]]:
    """Return the waypoints of a channel: each shared edge's midpoint, then the last centroid.

    Consecutive waypoints lie on the boundary of one convex cell (or at its centroid), so
    the segments between them never leave the cells, that is the free space.
    """
    out = [tuple(graph.edges[a, b]['midpoint']) for a, b in zip(cells, cells[1:])]
    if len(cells) > 1:
        out.append(tuple(graph.nodes[cells[-1]]['centroid']))
    return out


def smooth_waypoints(free: BaseGeometry, start_xy: Sequence[float],
                     waypoints: Sequence[Sequence[float]]) -> list[tuple[float, float]]:
    """Return the waypoints with every corner cut that stays inside ``free``.

    Greedy line of sight: from each point, jump to the farthest later waypoint whose segment
    lies in the free space. Midpoints of tall trapezoids' sides make long zig-zags; this
    keeps the same channel (and its last point) and is collision-free by construction.
    """
    pts = [tuple(start_xy), *[tuple(p) for p in waypoints]]
    if len(pts) <= 2:
        return [tuple(p) for p in waypoints]
    region = prep(free)
    out, i = [], 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not region.covers(LineString([pts[i], pts[j]])):
            j -= 1
        out.append(pts[j])
        i = j
    return out

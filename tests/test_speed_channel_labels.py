"""The channel search's labels with kept relaxations against the rounds they replaced.

:func:`_labels` now keeps its relaxations per cell mask with the component (the pursuers
planned on one decomposition share them; only the start cell's own states are added per
call), its first round relaxes every arc without selecting them, and each later round only
the arcs that read a state lowered in the round before (not every arc out of a cell with any
state lowered). The reference is the code it had before (issue 15): the labels must be
the same to the last bit for every start and in any order of calls on one kept cache (ties,
zero gains, ``w3 = 0`` and zero-length arcs included).
"""

from hypothesis import given, settings, strategies as st
import numpy as np

from mp_planner.channel import _labels


def reference_labels(src, dst, step, cell_mask, gains, ones, w1, w2, start=None):
    """Return the labels as :func:`_labels` computed them before."""
    layers = len(ones)
    label = -(w1 * np.array(ones, dtype=float)[None, :] + w2 * gains[:, None])
    if not len(src):
        return label
    wanted = (np.arange(layers)[None, :] & cell_mask[:, None]) == cell_mask[:, None]
    if start is not None:
        wanted[start] = True
    arc, layer = np.nonzero(wanted[dst])
    into = dst[arc] * layers + layer
    order = np.argsort(into, kind='stable')
    arc, layer, into = arc[order], layer[order], into[order]
    read_cell = src[arc]
    read = read_cell * layers + (layer | cell_mask[read_cell])
    cost_step = step[arc]
    flat = label.reshape(-1)
    changed = np.ones(len(gains), bool)
    while True:
        act = np.flatnonzero(changed[read_cell])
        if not len(act):
            return label
        cost = flat.take(read[act]) + cost_step[act]
        targets = into[act]
        first = np.flatnonzero(np.concatenate([[True], targets[1:] != targets[:-1]]))
        best = np.minimum.reduceat(cost, first)
        targets = targets[first]
        lower = best < flat.take(targets)
        hit = targets[lower]
        flat[hit] = best[lower]
        changed = np.zeros(len(gains), bool)
        changed[hit // layers] = True


def random_component(rng, cells, degree, tracks, zero_w3):
    """Return arcs (src, dst grouped by dst), their costs, cell masks and gains."""
    pairs = set()
    for c in range(1, cells):  # connected: a random tree, then more edges
        pairs.add((c, int(rng.integers(c))))
    for _ in range(int(degree * cells)):
        a, b = rng.integers(cells, size=2)
        if a != b:
            pairs.add((int(a), int(b)))
    src, dst = [], []
    for a, b in pairs:
        src += [a, b]
        dst += [b, a]
    order = np.argsort(np.array(dst), kind='stable')
    src, dst = np.array(src, dtype=np.intp)[order], np.array(dst, dtype=np.intp)[order]
    length = np.round(rng.uniform(0.0, 3.0, len(src)), 1)  # ties, some zero
    step = 0.0 * length if zero_w3 else 1.0 * length
    full = (1 << tracks) - 1
    mask = np.where(rng.random(cells) < 0.4, rng.integers(0, full + 1, cells), 0).astype(np.int64)
    gains = np.where(rng.random(cells) < 0.3, 0.0, np.round(rng.uniform(-0.2, 0.3, cells), 2))
    ones = [bin(m).count('1') for m in range(full + 1)]
    return src, dst, step, mask, gains, ones


@given(st.integers(1, 40), st.floats(0.0, 3.0), st.integers(0, 4), st.booleans(),
       st.integers(0, 2**32 - 1))
@settings(max_examples=150, deadline=None)
def test_labels_with_a_kept_cache_are_the_references_to_the_bit(cells, degree, tracks, zero_w3,
                                                               seed):
    rng = np.random.default_rng(seed)
    src, dst, step, mask, gains, ones = random_component(rng, cells, degree, tracks, zero_w3)
    w1, w2 = float(rng.choice([0.0, 1.0, 5.0])), float(rng.choice([0.0, 1.0, 10.0]))
    cache: dict = {}
    starts = [None] + [int(s) for s in rng.integers(cells, size=4)]
    for start in starts + starts[::-1]:  # the cache made by one start, read by the others
        # Each pursuer's own arc costs from its start (as best_channel gives them).
        own = step.copy()
        if start is not None:
            touching = (src == start) | (dst == start)
            own[touching] = np.round(rng.uniform(0.0, 2.0, int(touching.sum())), 1) * \
                (0.0 if zero_w3 else 1.0)
        g = gains.copy()
        if start is not None:
            g[start] = 0.0
        got = _labels(src, dst, own, mask, g, ones, w1, w2, start, cache)
        expected = reference_labels(src, dst, own, mask, g, ones, w1, w2, start)
        assert got.tobytes() == expected.tobytes()
        assert _labels(src, dst, own, mask, g, ones, w1, w2, start).tobytes() == \
            expected.tobytes()


def test_labels_without_arcs_are_the_terminal_values():
    empty = np.zeros(0, np.intp)
    gains = np.array([0.0])
    got = _labels(empty, empty, np.zeros(0), np.zeros(1, np.int64), gains, [0, 1], 2.0, 1.0, 0,
                  {})
    assert got.tobytes() == reference_labels(empty, empty, np.zeros(0), np.zeros(1, np.int64),
                                             gains, [0, 1], 2.0, 1.0, 0).tobytes()
